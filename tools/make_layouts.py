"""Generate the built-in lock layouts under ``nodes/hair/layouts/`` (run once; the JSON files are shipped).

This script owns how the two built-in hairstyles were styled, so they can be restyled
and regenerated: each lock is placed by angles on the head (azimuth about +y, 0 at the
face, and elevation above the ear line), its centerline combed over the scalp at a
growing clearance along a path between two directions, then let hang with a pointed,
outward-flicking tip: the spiky anime look of the paper's examples. Surface radii come
from casting rays from the head centre at the shipped head mesh, so the combed part
stays outside the head; the boundary lines taper from the root width to a point.
``--out`` writes into another folder (tests/test_generators.py checks the shipped files
are reproduced).

    .venv/bin/python tools/make_layouts.py [--out FOLDER]
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

# The shipped layouts of a checkout.
LAYOUTS = Path(__file__).resolve().parents[1] / "nodes" / "hair" / "layouts"


def _load_head(name: str) -> tuple[np.ndarray, np.ndarray]:
    from hairgraph import EvalContext
    from hairgraph_nodes.mesh.load_head import LoadHead

    head = LoadHead().compute(
        path=name, unit="m", up_axis="y", front_axis="+z", recenter=False, ctx=EvalContext("head")
    )["head"]
    return head.vertices, head.faces


def direction(theta_deg, phi_deg) -> np.ndarray:
    """Unit directions (..., 3): azimuth theta about +y (0 = +z, 90 = +x), elevation phi."""
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.stack([np.cos(p) * np.sin(t), np.sin(p), np.cos(p) * np.cos(t)], axis=-1)


def surface_radius(vertices: np.ndarray, faces: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Distance from the origin to the head surface along unit rays (N, 3) -> (N,)."""
    tri = vertices[faces]
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = dirs[:, None, :]
    h = np.cross(d, e2)
    det = (e1 * h).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = -a[None]
        u = (s * h).sum(-1) * inv
        q = np.cross(s, e1)
        v = (d * q).sum(-1) * inv
        t = (e2 * q).sum(-1) * inv
    hit = (np.abs(det) > 1e-15) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(hit, t, 0.0).max(axis=1)


class Styler:
    """Makes lock dicts for one head."""

    def __init__(self, head: str):
        self.v, self.f = _load_head(head)

    def on_surface(self, dirs: np.ndarray) -> np.ndarray:
        return dirs * surface_radius(self.v, self.f, dirs)[:, None]

    def lock(
        self,
        lock_id: str,
        group: str,
        start: tuple[float, float],
        end: tuple[float, float],
        *,
        n: int = 6,
        clearance: float = 0.010,
        flick: tuple[float, float, float] = (0.006, 0.0, 0.0),
        tail: list | None = None,
        width: float = 0.014,
        thickness: float | None = None,
    ) -> dict:
        """One lock combed from direction ``start`` to ``end`` (azimuth, elevation, degrees).

        clearance: metres above the scalp once clear of the root
        flick: the tip's extra offset (out along the radial, sideways away from the
            face's midline, down), metres
        tail: extra control points after the combed part, offsets (3,) from the previous
            point in head space, for a lock that hangs below the head
        width: half width at the root; the lock tapers to a point at the tip
        """
        t = np.linspace(0.0, 1.0, n)
        ease = t * t * (3 - 2 * t) * 0.5 + 0.5 * t  # gentle at both ends
        theta = start[0] + (end[0] - start[0]) * ease
        phi = start[1] + (end[1] - start[1]) * ease
        dirs = direction(theta, phi)
        radius = surface_radius(self.v, self.f, dirs)
        clr = clearance * np.minimum(1.0, t / 0.3) ** 0.6
        pts = dirs * (radius + clr)[:, None]
        pts[0] = dirs[0] * radius[0]
        out = dirs[-1]
        side = np.array([np.sign(pts[-1, 0]) if abs(pts[-1, 0]) > 0.01 else 0.0, 0.0, 0.0])
        pts[-1] = pts[-1] + flick[0] * out + flick[1] * side + flick[2] * np.array([0.0, -1.0, 0.0])
        if tail:
            extra = [pts[-1]]
            for off in tail:
                extra.append(extra[-1] + np.asarray(off, dtype=np.float64))
            pts = np.concatenate([pts, np.asarray(extra[1:])], axis=0)
        tt = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        tt /= tt[-1]
        tangent = np.gradient(pts, axis=0)
        radial = pts / np.linalg.norm(pts, axis=1, keepdims=True)
        across = np.cross(tangent, radial)
        across /= np.linalg.norm(across, axis=1, keepdims=True)
        w = width * (1.0 - tt) ** 0.8
        w[0] = width
        left = pts + w[:, None] * across
        right = pts - w[:, None] * across
        left[-1] = right[-1] = pts[-1]
        lock = {
            "id": lock_id,
            "group": group,
            "root": _r(pts[0]),
            "centerline": [_r(p) for p in pts],
            "left": [_r(p) for p in left],
            "right": [_r(p) for p in right],
        }
        if thickness is not None:
            lock["thickness"] = thickness
        return lock


def _r(p) -> list:
    return [round(float(x), 5) for x in p]


def default_layout() -> dict:
    """builtin:default on builtin:head: spiky anime hair, 31 locks."""
    s = Styler("builtin:head")
    locks = []
    # Bangs: fanned across the forehead, alternately long and short, tips flicking out.
    bang_theta = np.linspace(-56, 56, 9)
    for i, th in enumerate(bang_theta):
        long_ = i % 2 == 0
        end_phi = (2.0 if long_ else 12.0) + 0.06 * abs(th)
        name = "bang_c" if i == 4 else (f"bang_l{4 - i}" if i < 4 else f"bang_r{i - 4}")
        locks.append(
            s.lock(
                name,
                "bangs",
                (th * 0.7, 58.0),
                (th * 1.12, end_phi),
                n=6,
                clearance=0.008,
                flick=(0.004, 0.008 * abs(th) / 56, 0.002),
                width=0.016,
            )
        )
    # Side locks: framing the face in front of the ears, hanging to the jaw.
    for side, sgn in (("l", -1.0), ("r", 1.0)):
        for k, (th0, th1, phi1, drop) in enumerate(
            ((72, 62, -38, 0.035), (90, 86, -30, 0.030), (112, 112, -34, 0.025))
        ):
            locks.append(
                s.lock(
                    f"side_{side}{k + 1}",
                    "side",
                    (sgn * th0 * 0.8, 50.0),
                    (sgn * th1, phi1),
                    n=6,
                    clearance=0.013,
                    flick=(0.004, 0.0, 0.0),
                    tail=[[sgn * 0.004, -drop * 0.6, 0.006], [sgn * 0.010, -drop * 0.4, 0.008]],
                    width=0.018,
                )
            )
    # Back locks: from the crown down the back of the head, hanging below the nape
    # and fanning out into points.
    back_theta = np.linspace(128, 232, 9)
    for i, th in enumerate(back_theta):
        spread = (th - 180.0) / 52.0  # -1 .. 1 from the left to the right
        drop = 0.055 if i % 2 == 0 else 0.040
        outward = direction(th, 0.0)
        locks.append(
            s.lock(
                f"back_{i + 1:02d}",
                "back",
                (180 + (th - 180) * 0.55, 80.0),
                (th, -42.0),
                n=7,
                clearance=0.014,
                flick=(0.004, 0.0, 0.0),
                tail=[
                    (0.006 * outward + np.array([0.003 * spread, -drop * 0.5, 0.0])).tolist(),
                    (0.016 * outward + np.array([0.010 * spread, -drop * 0.5, 0.0])).tolist(),
                ],
                width=0.022,
            )
        )
    # Temple locks: over the sides of the head, between the side and the back locks.
    for side, sgn in (("l", -1.0), ("r", 1.0)):
        locks.append(
            s.lock(
                f"temple_{side}",
                "side",
                (sgn * 70.0, 72.0),
                (sgn * 128.0, -8.0),
                n=6,
                clearance=0.014,
                flick=(0.006, 0.004, 0.0),
                tail=[[sgn * 0.003, -0.02, -0.004]],
                width=0.022,
            )
        )
    # Crown: over the top, from the parting towards the back and sides, covering the scalp.
    for i, (th0, th1, phi1) in enumerate(((-40, -95, 20), (40, 95, 20), (-150, -140, 5), (150, 140, 5))):
        locks.append(
            s.lock(
                f"crown_{i + 1}",
                "crown",
                (th0 * 0.3, 84.0),
                (th1, phi1),
                n=6,
                clearance=0.015,
                flick=(0.010, 0.004, 0.0),
                width=0.022,
            )
        )
    # The ahoge: one antenna lock springing up from the crown and curling forward.
    top = s.on_surface(direction(np.array([0.0]), np.array([80.0])))[0]
    pts = [top, top + [0, 0.022, 0.004], top + [0, 0.042, 0.020], top + [0, 0.046, 0.040], top + [0, 0.036, 0.055]]
    across = np.array([1.0, 0.0, 0.0])
    w = [0.005, 0.004, 0.003, 0.0015, 1e-4]
    locks.append(
        {
            "id": "ahoge",
            "group": "ahoge",
            "root": _r(top),
            "centerline": [_r(p) for p in pts],
            "left": [_r(p + wi * across) for p, wi in zip(pts, w)],
            "right": [_r(p - wi * across) for p, wi in zip(pts, w)],
            "thickness": 0.002,
        }
    )
    return {"format": "hglayout", "version": 1, "head": "builtin:head", "thickness": 0.004, "locks": locks}


def second_layout() -> dict:
    """builtin:second on builtin:head2: a short spiky bob, 22 locks."""
    s = Styler("builtin:head2")
    locks = []
    for i, th in enumerate(np.linspace(-50, 50, 7)):
        locks.append(
            s.lock(
                f"bang_{i + 1}",
                "bangs",
                (th * 0.5, 64.0),
                (th * 1.1, 18.0 + 6.0 * (i % 2)),
                n=5,
                clearance=0.009,
                flick=(0.004, 0.0, 0.0),
                width=0.022,
            )
        )
    for side, sgn in (("l", -1.0), ("r", 1.0)):
        for k, (th0, th1, phi0) in enumerate(((70, 72, 58), (100, 104, 62), (128, 134, 66))):
            locks.append(
                s.lock(
                    f"side_{side}{k + 1}",
                    "side",
                    (sgn * th0 * 0.75, phi0),
                    (sgn * th1, -26.0),
                    n=6,
                    clearance=0.010,
                    # A bob: the tips curl in towards the jaw line.
                    flick=(-0.003, 0.0, 0.004),
                    width=0.024,
                )
            )
    for i, th in enumerate(np.linspace(146, 214, 6)):
        spread = (th - 180.0) / 34.0
        outward = direction(th, 0.0)
        locks.append(
            s.lock(
                f"back_{i + 1:02d}",
                "back",
                (180 + (th - 180) * 0.5, 76.0),
                (th, -28.0),
                n=6,
                clearance=0.012,
                flick=(0.004, 0.0, 0.0),
                tail=[(0.014 * outward + np.array([0.006 * spread, -0.012, 0.0])).tolist()],
                width=0.026,
            )
        )
    for i, th in enumerate((-120.0, 180.0, 120.0)):
        locks.append(s.lock(f"crown_{i + 1}", "crown", (0.0, 86.0), (th, 45.0), n=5, clearance=0.014, width=0.024))
    return {"format": "hglayout", "version": 1, "head": "builtin:head2", "thickness": 0.005, "locks": locks}


def main(out_dir: Path = LAYOUTS) -> None:
    """Write ``default.json`` and ``second.json`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, make in (("default", default_layout), ("second", second_layout)):
        doc = make()
        text = json.dumps(doc, indent=1)
        (out_dir / f"{name}.json").write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="Generate the built-in lock layouts (hglayout JSON).")
    ap.add_argument("--out", type=Path, default=LAYOUTS, help=f"folder to write into (default: {LAYOUTS})")
    main(ap.parse_args().out)
