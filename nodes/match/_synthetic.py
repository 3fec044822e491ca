"""Synthetic motion databases for the benchmark and the tests: K chains of L equal links
hanging from roots spread over the top of a 0.1 m head, each unit a smooth swing of
random bends over its F frames. Deterministic for a seed. Pure numpy.
"""

from __future__ import annotations

import numpy as np


def synthetic_points(S: int, F: int, K: int, L: int, seed: int = 0, link: float = 0.012) -> np.ndarray:
    """(S, F, K, L+1, 3) float32 centerlines, world space (the head at the origin)."""
    rng = np.random.default_rng(seed)
    az = np.linspace(-2.4, 2.4, K)
    roots = np.stack([0.09 * np.sin(az), 0.08 + 0.01 * np.cos(3 * az), 0.09 * np.cos(az)], axis=1)  # (K, 3)
    out = np.empty((S, F, K, L + 1, 3), np.float32)
    j = np.arange(L) / max(L - 1, 1)
    for s0 in range(0, S, 512):
        s1 = min(S, s0 + 512)
        n = s1 - s0
        # per unit: a bend amplitude per lock at the start and the end of the unit
        a0 = rng.normal(0.0, 0.5, (n, 1, K, 1)) + rng.normal(0.0, 0.15, (n, 1, K, 1)) * np.cos(az)[None, None, :, None]
        a1 = a0 + rng.normal(0.0, 0.8, (n, 1, K, 1))  # a real swing within each unit
        b0 = rng.normal(0.0, 0.4, (n, 1, K, 1))
        wave = rng.normal(0.0, 0.5, (n, 1, K, 1))  # an S-bend, so shapes differ in more than one way
        wphase = rng.uniform(0.0, 2.0 * np.pi, (n, 1, K, 1))
        tt = np.linspace(0.0, 1.0, F)[None, :, None, None]
        amp = (1 - tt) * a0 + tt * a1  # (n, F, K, 1)
        side = b0 * (1 - 0.5 * tt)
        jj = j[None, None, None, :]
        theta = amp * jj + wave * np.sin(2.0 * np.pi * jj + wphase + 2.0 * tt)  # sideways sweep and S-bend
        phi = side * j[None, None, None, :] + 0.3  # forward/back lean
        out_dir = np.stack([np.sin(az), np.zeros(K), np.cos(az)], axis=1)  # (K, 3) outward
        tang = np.stack([np.cos(az), np.zeros(K), -np.sin(az)], axis=1)  # around the head
        down = np.array([0.0, -1.0, 0.0])
        d = (
            np.cos(theta)[..., None]
            * (np.cos(phi)[..., None] * down + np.sin(phi)[..., None] * out_dir[None, None, :, None])
            + np.sin(theta)[..., None] * tang[None, None, :, None]
        )
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        pts = np.concatenate([np.zeros((n, F, K, 1, 3)), np.cumsum(d * link, axis=3)], axis=3)
        out[s0:s1] = pts + roots[None, None, :, None, :]
    return out


def synthetic_db(S: int, F: int, K: int, L: int, seed: int = 0):
    """A small MotionDB over ``synthetic_points`` (tests): boundary lines 3 mm either side
    in x, zero velocities, the head at rest, one placeholder design."""
    from hairgraph.types import ImpulseDesigns, MotionDB

    pts = synthetic_points(S, F, K, L, seed)
    off = np.array([0.003, 0.0, 0.0], np.float32)
    boundary = np.stack([pts - off, pts + off], axis=-2)
    z = np.zeros
    designs = ImpulseDesigns(
        names=("synthetic",),
        kind=z(1, np.int8),
        direction=np.array([[1.0, 0.0, 0.0]]),
        magnitude=np.ones(1),
        start=z(1),
        duration=np.ones(1),
        region=z(1, np.int8),
        weights=np.ones((1, 2)),
        drag=z(1),
        gust_amplitude=z(1),
        gust_frequency=z(1),
        seed=z(1, np.int64),
        head_rotation=z((1, 3)),
        head_translation=z((1, 3)),
        head_pivot=z((1, 3)),
        all_locks=np.ones(1, bool),
        lock_mask=z((1, 0), bool),
    )
    return MotionDB(
        points=pts,
        velocities=np.zeros_like(pts),
        boundary=boundary,
        head_pose=np.tile(np.eye(4, dtype=np.float32), (S, F, 1, 1)),
        unit_design=z(S, np.int32),
        unit_start_frame=(np.arange(S, dtype=np.int32) * F),
        lock_ids=tuple(f"lock_{k:02d}" for k in range(K)),
        fps=24.0,
        precision="float32",
        designs=designs,
    )
