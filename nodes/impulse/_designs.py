"""Impulse designs as plain data: parsing the animator's list, spanning a grid, profiles.

This module owns turning the ``impulse.design`` node's JSON parameters into the
structure-of-arrays ``ImpulseDesigns``, and the weight profiles that say which links a
force acts on (root, middle, tip, uniform, or an explicit profile), which the batch
simulation resamples to its number of links.
"""

from __future__ import annotations

import math

import numpy as np

from hairgraph.errors import NodeInputError
from hairgraph.types import ImpulseDesigns
from hairgraph.types.motion import HEAD_MOVE, KIND_NAMES, REGION_NAMES, WIND

PROFILE_POINTS = 16
DESIGN_KEYS = {
    "kind",
    "name",
    "direction",
    "magnitude",
    "start",
    "duration",
    "region",
    "weights",
    "drag",
    "gust",
    "gust_frequency",
    "seed",
    "rotation_deg",
    "translation",
    "locks",
}


def region_profile(region: str, s: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weight of each link for a force region.

    s: (L,) float64, each link's centre as a fraction of the strand from root (0) to tip (1)
    weights: (W,) float64 explicit profile sampled evenly from root to tip ("explicit")
    returns: (L,) float64 in [0, 1] (explicit: as given)
    """
    if region == "uniform":
        return np.ones_like(s)
    if region == "root":
        return np.exp(-((s / 0.3) ** 2))
    if region == "middle":
        return np.exp(-(((s - 0.5) / 0.22) ** 2))
    if region == "tip":
        return np.exp(-(((s - 1.0) / 0.3) ** 2))
    if region == "explicit":
        w = np.asarray(weights, dtype=np.float64)
        return np.interp(s, np.linspace(0.0, 1.0, len(w)), w)
    raise NodeInputError(f"unknown region {region!r}")


def _vec3(v, where: str, *, unit: bool) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise NodeInputError(f"{where}: expected 3 finite numbers, got {str(v)[:60]}")
    if unit:
        n = float(np.linalg.norm(a))
        if n < 1e-12:
            raise NodeInputError(f"{where}: a direction cannot be zero")
        a = a / n
    return a


def _num(d: dict, key: str, default: float, where: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise NodeInputError(f"{where}.{key}: expected a finite number, got {str(v)[:40]}")
    if not lo <= v <= hi:
        raise NodeInputError(f"{where}.{key}: {v} is outside [{lo}, {hi}]")
    return float(v)


class DesignTable:
    """Accumulates designs row by row, then packs them into ``ImpulseDesigns``."""

    def __init__(self):
        self.rows: list[dict] = []

    def add(self, **row) -> None:
        self.rows.append(row)

    def pack(self) -> ImpulseDesigns:
        rows = self.rows
        named = sorted({lock for r in rows for lock in (r["locks"] or ())})
        col = {lock: j for j, lock in enumerate(named)}
        mask = np.zeros((len(rows), len(named)), dtype=bool)
        for i, r in enumerate(rows):
            for lock in r["locks"] or ():
                mask[i, col[lock]] = True

        def arr(key, dtype=np.float64):
            return np.array([r[key] for r in rows], dtype=dtype).reshape(
                len(rows), *np.shape(rows[0][key]) if rows else ()
            )

        if not rows:
            raise NodeInputError("no designs: give a list of designs, a grid, or both")
        names = []
        seen: dict[str, int] = {}
        for r in rows:  # readable, unique names (the database reports them)
            n = r["name"]
            seen[n] = seen.get(n, 0) + 1
            names.append(n if seen[n] == 1 else f"{n}#{seen[n]}")
        return ImpulseDesigns(
            names=tuple(names),
            kind=arr("kind", np.int8),
            direction=arr("direction"),
            magnitude=arr("magnitude"),
            start=arr("start"),
            duration=arr("duration"),
            region=arr("region", np.int8),
            weights=arr("weights"),
            drag=arr("drag"),
            gust_amplitude=arr("gust"),
            gust_frequency=arr("gust_frequency"),
            seed=arr("seed", np.int64),
            head_rotation=arr("head_rotation"),
            head_translation=arr("head_translation"),
            head_pivot=arr("head_pivot"),
            all_locks=np.array([not r["locks"] for r in rows], dtype=bool),
            lock_mask=mask,
            lock_ids=tuple(named),
        )


def parse_design(d, i: int, *, defaults: dict) -> dict:
    """One explicit design (a JSON object) -> a table row, with clear errors."""
    where = f"designs[{i}]"
    if not isinstance(d, dict):
        raise NodeInputError(f"{where}: expected an object")
    unknown = set(d) - DESIGN_KEYS
    if unknown:
        raise NodeInputError(
            f"{where}: unknown field {sorted(unknown)[0]!r} (fields: {', '.join(sorted(DESIGN_KEYS))})"
        )
    kind = d.get("kind", "wind")
    if kind not in KIND_NAMES:
        raise NodeInputError(f"{where}.kind: expected one of {list(KIND_NAMES)}, got {str(kind)[:40]!r}")
    region = d.get("region", "uniform")
    if region not in REGION_NAMES:
        raise NodeInputError(f"{where}.region: expected one of {list(REGION_NAMES)}, got {str(region)[:40]!r}")
    weights = d.get("weights")
    if region == "explicit":
        if not isinstance(weights, list) or len(weights) < 2:
            raise NodeInputError(f"{where}.weights: an explicit region needs at least 2 weights, root to tip")
        w = np.asarray(weights, dtype=np.float64)
        if not np.all(np.isfinite(w)) or np.any(np.abs(w) > 1e3):
            raise NodeInputError(f"{where}.weights: expected finite weights in [-1000, 1000]")
        profile = np.interp(np.linspace(0, 1, PROFILE_POINTS), np.linspace(0, 1, len(w)), w)
    else:
        profile = region_profile(region, np.linspace(0, 1, PROFILE_POINTS))
    locks = d.get("locks") or ()
    if not isinstance(locks, (list, tuple)) or not all(isinstance(x, str) for x in locks):
        raise NodeInputError(f"{where}.locks: expected a list of lock ids")
    kind_i = KIND_NAMES.index(kind)
    direction = _vec3(d.get("direction", [1.0, 0.0, 0.0]), f"{where}.direction", unit=True)
    magnitude = _num(d, "magnitude", 1.0, where, 0.0, 1e3)
    start = _num(d, "start", 0.1, where, 0.0, 1e4)
    duration = _num(d, "duration", 0.5, where, 1e-3, 1e4)
    rotation = np.radians(_vec3(d.get("rotation_deg", [0.0, 0.0, 0.0]), f"{where}.rotation_deg", unit=False))
    if np.linalg.norm(rotation) > np.radians(175):
        raise NodeInputError(f"{where}.rotation_deg: a head move turns less than 175 degrees")
    translation = _vec3(d.get("translation", [0.0, 0.0, 0.0]), f"{where}.translation", unit=False)
    if np.linalg.norm(translation) > 10.0:
        raise NodeInputError(f"{where}.translation: a head move travels less than 10 m")
    return {
        "name": str(d.get("name", f"{kind}_{i}"))[:80],
        "kind": kind_i,
        "direction": direction,
        "magnitude": magnitude,
        "start": start,
        "duration": duration,
        "region": REGION_NAMES.index(region),
        "weights": profile,
        "drag": _num(d, "drag", defaults["drag"] if kind_i == WIND else 0.0, where, 0.0, 1.0),
        "gust": _num(d, "gust", defaults["gust"] if kind_i == WIND else 0.0, where, 0.0, 1.0),
        "gust_frequency": _num(d, "gust_frequency", defaults["gust_frequency"], where, 0.0, 100.0),
        "seed": int(_num(d, "seed", defaults["seed"] + i, where, 0, 2**31)),
        "head_rotation": rotation if kind_i == HEAD_MOVE else np.zeros(3),
        "head_translation": translation if kind_i == HEAD_MOVE else np.zeros(3),
        "head_pivot": np.asarray(defaults["pivot"], dtype=np.float64),
        "locks": tuple(locks),
    }


def horizontal_directions(n: int, elevations_deg: list[float]) -> list[np.ndarray]:
    """n directions evenly around the head (azimuth 0 = +x), at each elevation."""
    out = []
    for el in elevations_deg:
        e = math.radians(el)
        for k in range(n):
            a = 2 * math.pi * k / n
            out.append(np.array([math.cos(a) * math.cos(e), math.sin(e), math.sin(a) * math.cos(e)]))
    return out


def grid_rows(
    *,
    kinds: list[str],
    n_directions: int,
    elevations_deg: list[float],
    strengths: list[float],
    regions: list[str],
    starts: list[float],
    duration: float,
    wind_speed: float,
    force: float,
    head_turn_deg: float,
    defaults: dict,
) -> list[dict]:
    """The cartesian grid kinds x directions x strengths x regions x starts.

    Regions apply to forces only (wind acts on the whole strand, a head move on the
    roots); a head move's direction d tips the head toward d (axis up x d)."""
    rows = []
    dirs = horizontal_directions(n_directions, elevations_deg)
    for kind in kinds:
        if kind not in KIND_NAMES:
            raise NodeInputError(f"grid_kinds: unknown kind {kind!r}, expected {list(KIND_NAMES)}")
        kind_regions = regions if kind == "force" else ["uniform"]
        for r in kind_regions:
            if r not in REGION_NAMES or r == "explicit":
                raise NodeInputError(f"grid_regions: {r!r} is not one of root, middle, tip, uniform")
        for di, d in enumerate(dirs):
            for s in strengths:
                for r in kind_regions:
                    for t0 in starts:
                        i = len(rows)
                        row = {
                            "kind": kind,
                            "name": f"{kind}_d{di}_s{s:g}_{r}_t{t0:g}"
                            if kind == "force"
                            else f"{kind}_d{di}_s{s:g}_t{t0:g}",
                            "direction": d.tolist(),
                            "start": t0,
                            "duration": duration,
                            "region": r,
                        }
                        if kind == "wind":
                            row["magnitude"] = wind_speed * s
                        elif kind == "force":
                            row["magnitude"] = force * s
                        else:
                            axis = np.cross([0.0, 1.0, 0.0], d)
                            n = np.linalg.norm(axis)
                            axis = axis / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
                            row["rotation_deg"] = (axis * head_turn_deg * s).tolist()
                            row["magnitude"] = 0.0
                        rows.append(parse_design(row, i, defaults=defaults))
    return rows


def designs_from_params(params: dict) -> ImpulseDesigns:
    defaults = {
        "drag": params["drag"],
        "gust": params["gust"],
        "gust_frequency": params["gust_frequency"],
        "seed": params["seed"],
        "pivot": params["neck_pivot"],
    }
    table = DesignTable()
    designs = params["designs"]
    if not isinstance(designs, list):
        raise NodeInputError("designs: expected a list of design objects")
    for i, d in enumerate(designs):
        table.rows.append(parse_design(d, i, defaults=defaults))
    if params["grid_kinds"]:
        n = (
            len(params["grid_kinds"])
            * params["grid_directions"]
            * max(len(params["grid_elevations_deg"]), 1)
            * len(params["grid_strengths"])
            * len(params["grid_starts"])
            * max(len(params["grid_regions"]), 1)
        )
        if n > 1_000_000:
            raise NodeInputError(f"the grid spans about {n} designs; at most 1,000,000 are allowed")
        table.rows.extend(
            grid_rows(
                kinds=params["grid_kinds"],
                n_directions=params["grid_directions"],
                elevations_deg=params["grid_elevations_deg"],
                strengths=params["grid_strengths"],
                regions=params["grid_regions"],
                starts=params["grid_starts"],
                duration=params["grid_duration"],
                wind_speed=params["wind_speed"],
                force=params["force"],
                head_turn_deg=params["head_turn_deg"],
                defaults=defaults,
            )
        )
    return table.pack()
