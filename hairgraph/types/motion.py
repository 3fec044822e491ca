"""The animator's impulse designs and the motion database (paper section 4) as wire types.

A design is one force impulse (wind, a head move, or a force on part of the strands)
with a time window; the batch simulation runs every design on every lock and cuts the
trajectories into units of F frames, the database that sketches are matched against.
"""

from __future__ import annotations

import numpy as np

from ..data import wire
from .hair import Colliders

WIND, HEAD_MOVE, FORCE = 0, 1, 2
KIND_NAMES = ("wind", "head_move", "force")
REGION_NAMES = ("uniform", "root", "middle", "tip", "explicit")


@wire
class ImpulseDesigns:
    """D force designs as a structure of arrays.

    names: D readable labels ("wind_+x_2.0_t0.2", ...)
    kind: (D,) int8, WIND / HEAD_MOVE / FORCE
    direction: (D, 3) float64, unit vector, head space (wind / force direction)
    magnitude: (D,) float64, wind: air speed m/s; force: newtons per link at weight 1;
        head move: unused (see head_rotation / head_translation)
    start: (D,) float64, seconds from the start of the simulation
    duration: (D,) float64, seconds, > 0
    region: (D,) int8, index into REGION_NAMES (which links the force acts on)
    weights: (D, W) float64, explicit weight profile sampled at W evenly spaced points
        from root (0) to tip (1); used when region is "explicit", resampled to L links
    drag: (D,) float64, wind drag coefficient, kg/s per link (force = drag * (v_air - v))
    gust_amplitude: (D,) float64, relative gust strength (0: steady wind)
    gust_frequency: (D,) float64, Hz
    seed: (D,) int64, seeds the gusts
    head_rotation: (D, 3) float64, rotation vector (rad) the head turns through over the
        window, about head_pivot; smooth in/out
    head_translation: (D, 3) float64, metres the head moves over the window
    head_pivot: (D, 3) float64, head space pivot of the head rotation (the neck)
    all_locks: (D,) bool, the design acts on every lock (its lock_mask row is unused)
    lock_mask: (D, K) bool, for designs that name their locks: which of lock_ids they
        act on (K may be 0 when no design names locks)
    lock_ids: the K lock ids lock_mask's columns refer to
    """

    names: tuple
    kind: np.ndarray
    direction: np.ndarray
    magnitude: np.ndarray
    start: np.ndarray
    duration: np.ndarray
    region: np.ndarray
    weights: np.ndarray
    drag: np.ndarray
    gust_amplitude: np.ndarray
    gust_frequency: np.ndarray
    seed: np.ndarray
    head_rotation: np.ndarray
    head_translation: np.ndarray
    head_pivot: np.ndarray
    all_locks: np.ndarray
    lock_mask: np.ndarray
    lock_ids: tuple = ()

    @property
    def n_designs(self) -> int:
        return int(self.kind.shape[0])


@wire
class MotionDB:
    """The motion database: S units of F frames, every lock in every frame.

    points: (S, F, K, L+1, 3) float32, centerline points, world space (the head at rest
        is at the world origin; head_pose gives the head per frame)
    velocities: (S, F, K, L+1, 3) float32, m/s, world space
    boundary: (S, F, K, L+1, 2, 3) float32, left/right boundary points, world space
    head_pose: (S, F, 4, 4) float32, the head's rigid transform per frame (identity when
        the design does not move the head)
    unit_design: (S,) int32, the design each unit was cut from
    unit_start_frame: (S,) int32, the unit's first frame in its design's trajectory
    lock_ids: K lock ids, in the HairModel's order
    fps: frames per second of the database (24)
    precision: "float32" or "float64", the precision the simulation ran in
    designs: the ImpulseDesigns the units were simulated from
    colliders: Colliders or None, the solids the units were simulated against (head
        space; None: the simulation had no contact)
    clearance: (K, L+1) float64 or None, metres each centerline point was kept outside
        the colliders (from the HairModel)
    """

    points: np.ndarray
    velocities: np.ndarray
    boundary: np.ndarray
    head_pose: np.ndarray
    unit_design: np.ndarray
    unit_start_frame: np.ndarray
    lock_ids: tuple
    fps: float
    precision: str
    designs: ImpulseDesigns
    colliders: Colliders | None = None
    clearance: np.ndarray | None = None

    @property
    def n_units(self) -> int:
        return int(self.points.shape[0])

    @property
    def frames_per_unit(self) -> int:
        return int(self.points.shape[1])
