"""From a hair model and impulse designs to the motion database: the batch's set-up and cut.

This module owns the bookkeeping around the dynamics: tiling every (design, lock) pair
into one ``ChainBatch`` whose springs' rest poses hold the animator's style as the
static equilibrium under gravity (and carry the model's colliders and clearances when
the batch collides), turning each design into its chains' ``ChainDrive``
(forces, wind with seeded gusts, head moves), estimating the memory a batch needs
before it starts, and cutting the simulated trajectories into the database's units of
F frames.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hairgraph.errors import NodeInputError
from hairgraph.types import HairModel, ImpulseDesigns, MotionDB
from hairgraph.types.motion import FORCE, HEAD_MOVE, REGION_NAMES, WIND

from ._chain_model import (
    CONTACT_DAMPING,
    CONTACT_STIFFNESS,
    ChainBatch,
    ChainDrive,
    State,
    equilibrium_rest_rotations,
    styled_state,
)

GRAVITY = np.array([0.0, -9.81, 0.0])


def link_positions(n_links: int) -> np.ndarray:
    """(L,) float64: each link's centre as a fraction of the strand, root 0 to tip 1."""
    return (np.arange(n_links) + 0.5) / n_links


def batch_model(
    hair: HairModel,
    n_designs: int,
    gravity=GRAVITY,
    *,
    contact: bool = True,
    contact_stiffness: float = CONTACT_STIFFNESS,
    contact_damping: float = CONTACT_DAMPING,
) -> tuple[ChainBatch, State]:
    """The (design, lock) chains, design-major: chain b = d * K + k.

    contact: collide with ``hair.colliders`` (when the model has any) at each point's
    ``hair.clearance`` (zeros when the model has none), with the given stiffness (1/s^2)
    and damping (1/s) per unit link mass; False: no contact, whatever the model carries.
    returns: the ChainBatch, and the styled start State at rest (q (D*K, L, 4) float64, omega zeros)
    """
    K, L = hair.n_locks, hair.n_links

    def tile(a):
        return np.tile(np.asarray(a, dtype=np.float64), (n_designs,) + (1,) * (np.ndim(a) - 1))

    # Equilibrium is solved once per lock, not per chain: it depends on the lock only.
    base = ChainBatch(
        link_lengths=hair.link_lengths,
        masses=hair.masses,
        inertias=hair.inertias,
        stiffness=hair.stiffness,
        damping=hair.damping,
        rest_rotations=np.tile([0.0, 0.0, 0.0, 1.0], (K, L, 1)),
        root_positions=hair.rest_points[:, 0],
        gravity=np.asarray(gravity, dtype=np.float64),
        boundary_offsets=hair.boundary_offsets,
        boundary_stiffness=float(hair.boundary_stiffness),
        boundary_damping=float(hair.boundary_damping),
    )
    q_style = styled_state(base, hair.link_rotations)
    try:
        rest = equilibrium_rest_rotations(base, q_style)
    except ValueError as e:
        raise NodeInputError(f"the hair style cannot hold under gravity: {e}") from None
    model = ChainBatch(
        link_lengths=tile(hair.link_lengths),
        masses=tile(hair.masses),
        inertias=tile(hair.inertias),
        stiffness=tile(hair.stiffness),
        damping=tile(hair.damping),
        rest_rotations=tile(rest),
        root_positions=tile(hair.rest_points[:, 0]),
        gravity=base.gravity,
        boundary_offsets=tile(hair.boundary_offsets),
        boundary_stiffness=base.boundary_stiffness,
        boundary_damping=base.boundary_damping,
        **contact_fields(hair, n_designs, contact, contact_stiffness, contact_damping),
    )
    return model, State.at_rest(tile(q_style))


def contact_fields(hair: HairModel, n_designs: int, contact: bool, stiffness: float, damping: float) -> dict:
    """The ChainBatch contact fields of the tiled (design, lock) chains: {} without contact."""
    col = getattr(hair, "colliders", None)
    if not contact or col is None or not (col.has_sdf or col.n_capsules > 0):
        return {}
    clear = getattr(hair, "clearance", None)
    if clear is None:
        clear = np.zeros((hair.n_locks, hair.n_links + 1))
    return {
        "colliders": col,
        "clearance": np.tile(np.asarray(clear, dtype=np.float64), (n_designs, 1)),
        "contact_stiffness": float(stiffness),
        "contact_damping": float(damping),
    }


def applies(designs: ImpulseDesigns, lock_ids: tuple) -> np.ndarray:
    """(D, K) bool: whether design d acts on lock k. A lock a design names that the hair
    model does not have is the user's typo: refused, not ignored."""
    K = len(lock_ids)
    out = np.repeat(designs.all_locks[:, None], K, axis=1)
    index = {lock: k for k, lock in enumerate(lock_ids)}
    for j, lock in enumerate(designs.lock_ids):
        if lock not in index:
            raise NodeInputError(f"a design names lock {lock!r}, which the hair model does not have")
        out[:, index[lock]] |= designs.lock_mask[:, j]
    return out


def batch_drive(designs: ImpulseDesigns, hair: HairModel) -> ChainDrive:
    """Every design's forcing program for each of its K chains. -> ChainDrive of D*K chains."""
    D, K, L = designs.n_designs, hair.n_locks, hair.n_links
    on = applies(designs, hair.lock_ids).astype(np.float64)  # (D, K)
    kind = designs.kind
    s = link_positions(L)
    prof = designs.weights  # (D, W) sampled root to tip
    grid = np.linspace(0.0, 1.0, prof.shape[1])
    weights = np.stack([np.interp(s, grid, prof[d]) for d in range(D)])  # (D, L)
    weights[kind == WIND] = 1.0
    is_force, is_wind, is_head = (kind == FORCE), (kind == WIND), (kind == HEAD_MOVE)
    force = designs.direction * (designs.magnitude * is_force)[:, None]
    wind = designs.direction * (designs.magnitude * is_wind)[:, None]
    phase = np.empty((D, K))
    for d in range(D):
        rng = np.random.default_rng(int(designs.seed[d]))
        # one phase per design plus a small spread per lock: locks in one gust move
        # together but not in lockstep
        phase[d] = rng.uniform(0.0, 2 * np.pi) + rng.uniform(-0.6, 0.6, K)

    def per_chain(a):  # (D, ...) -> (D*K, ...)
        return np.repeat(np.asarray(a, dtype=np.float64), K, axis=0)

    onb = on.reshape(-1)
    impulse_duration = np.where(is_head, 0.0, designs.duration)
    return ChainDrive(
        force=per_chain(force) * onb[:, None],
        link_weights=per_chain(weights),
        wind_velocity=per_chain(wind) * onb[:, None],
        drag=per_chain(designs.drag) * onb,
        start=per_chain(designs.start),
        duration=per_chain(impulse_duration),
        gust_amplitude=per_chain(designs.gust_amplitude),
        gust_frequency=per_chain(designs.gust_frequency),
        gust_phase=phase.reshape(-1),
        head_rotation=per_chain(designs.head_rotation * is_head[:, None]),
        head_translation=per_chain(designs.head_translation * is_head[:, None]),
        head_pivot=per_chain(designs.head_pivot),
        head_start=per_chain(designs.start),
        head_duration=per_chain(np.where(is_head, designs.duration, 1.0)),
    )


def estimate_bytes(n_chains: int, n_links: int, n_frames: int) -> int:
    """Peak memory of a batch: the per-frame results (points, velocities, boundary,
    joint states, float64) twice over (the simulation's and the database's copies)."""
    per_frame = (n_links + 1) * (3 + 3 + 6) + n_links * 7 + 16
    return int(2 * 8 * n_chains * n_frames * per_frame)


def unit_starts(n_frames: int, frames_per_unit: int, stride: int) -> np.ndarray:
    """(U,) int: first frame of each unit; units never run past the trajectory."""
    if n_frames < frames_per_unit:
        raise NodeInputError(
            f"the simulated duration gives {n_frames} frames, fewer than the {frames_per_unit} frames of one unit"
        )
    return np.arange(0, n_frames - frames_per_unit + 1, stride)


def cut_units(
    parts: list[dict],
    designs: ImpulseDesigns,
    hair: HairModel,
    *,
    frames_per_unit: int,
    stride: int,
    fps: float,
    precision: str,
    colliders=None,
    clearance: np.ndarray | None = None,
) -> MotionDB:
    """Cut each design's trajectory into units of F frames.

    parts: the simulated chunks in design order, each a dict of points, velocities
        (C, N, L+1, 3), boundary (C, N, L+1, 2, 3) and head_pose (C, N, 4, 4) for its
        C = D_c * K chains (design-major)
    colliders, clearance: the solids the chains collided with and the (K, L+1) float64
        clearances, or None (no contact), recorded in the database for the downstream nodes
    returns: MotionDB with S = D * U units, points (S, F, K, L+1, 3) float32, ...

    Each chunk is written straight into the database's float32 arrays: no concatenated
    float64 copy of the whole batch is ever made (at 10x the demo that is gigabytes).
    """
    D, K = designs.n_designs, hair.n_locks
    N = parts[0]["points"].shape[1]
    starts = unit_starts(N, frames_per_unit, stride)
    U, F = len(starts), frames_per_unit
    frame_idx = starts[:, None] + np.arange(F)[None, :]  # (U, F)
    shapes = {k: parts[0][k].shape[2:] for k in ("points", "velocities", "boundary")}
    out = {k: np.empty((D * U, F, K, *shp), np.float32) for k, shp in shapes.items()}
    head = np.empty((D * U, F, 4, 4), np.float32)
    d0 = 0
    for part in parts:
        Dc = part["points"].shape[0] // K
        rows = slice(d0 * U, (d0 + Dc) * U)
        for k in out:
            a = part[k].reshape(Dc, K, N, *shapes[k])
            # (Dc, K, U, F, ...) -> (Dc, U, F, K, ...), converted to float32 as it is copied
            win = a[:, :, : U * F].reshape(Dc, K, U, F, *shapes[k]) if stride == F else a[:, :, frame_idx]
            out[k][rows].reshape(Dc, U, F, K, *shapes[k])[...] = np.moveaxis(win, 1, 3)
        hp = part["head_pose"].reshape(Dc, K, N, 4, 4)[:, 0]  # the head is one per design
        head[rows] = hp[:, frame_idx].reshape(Dc * U, F, 4, 4)
        d0 += Dc
    if d0 != D:
        raise ValueError(f"the chunks hold {d0} designs, expected {D}")
    return MotionDB(
        points=out["points"],
        velocities=out["velocities"],
        boundary=out["boundary"],
        head_pose=head,
        unit_design=np.repeat(np.arange(D, dtype=np.int32), U),
        unit_start_frame=np.tile(starts.astype(np.int32) + 1, D),  # frame 1 ends at t = 1/fps
        lock_ids=tuple(hair.lock_ids),
        fps=float(fps),
        precision=precision,
        designs=designs,
        colliders=colliders,
        clearance=None if clearance is None else np.asarray(clearance, dtype=np.float64),
    )


def replace_db(db: MotionDB, **changes) -> MotionDB:
    return dataclasses.replace(db, **changes)


__all__ = ["REGION_NAMES", "batch_drive", "batch_model", "cut_units", "estimate_bytes", "unit_starts"]
