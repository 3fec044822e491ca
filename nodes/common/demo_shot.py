"""A synthetic demo shot for the render and export tests and the render benchmark.

This module owns a known scene that does not need the simulation, matching or
transition stages: the built-in head and default layout (31 locks of 16 links) with
every lock swaying about its root by a sine, boundaries carried along, and a front
camera. Pure compute.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from hairgraph import EvalContext
from hairgraph.types import Animation, CameraTrack, HairModel, HeadMesh


def demo_model() -> tuple[HeadMesh, HairModel]:
    """The built-in head and the default hair model, from the nodes' default params."""
    from hairgraph_nodes.hair.build_strands import BuildStrands
    from hairgraph_nodes.mesh.load_head import LoadHead

    ctx = EvalContext("render.demo")
    head = LoadHead().compute(**LoadHead.__hairgraph_node__.default_params(), ctx=ctx)["head"]
    model = BuildStrands().compute(head, **BuildStrands.__hairgraph_node__.default_params(), ctx=ctx)["model"]
    return head, model


def rest_boundary(model: HairModel) -> np.ndarray:
    """(K, L+1, 2, 3) float64 boundary points at rest, head space."""
    k, n_l = model.n_locks, model.n_links
    rot = Rotation.from_quat(model.link_rotations.reshape(-1, 4)).as_matrix().reshape(k, n_l, 3, 3)
    fidx = np.minimum(np.arange(n_l + 1), n_l - 1)
    return model.rest_points[:, :, None, :] + np.einsum("kjab,kjsb->kjsa", rot[:, fidx], model.boundary_offsets)


def demo_animation(
    model: HairModel,
    n_frames: int = 12,
    *,
    on_twos: bool = False,
    width: int = 1280,
    height: int = 720,
    amplitude: float = 0.35,
    camera_position=(0.0, 0.02, 0.9),
) -> Animation:
    """Every lock bent about its root by ``amplitude * sin`` rad (more toward the tip).

    returns an Animation of ``n_frames`` frames at 24 fps: points (T, K, L+1, 3) and
    boundary (T, K, L+1, 2, 3) float32, identity head poses, a fixed front camera
    """
    pts0 = model.rest_points
    bnd0 = rest_boundary(model)
    k, n = pts0.shape[:2]
    t = np.arange(n_frames) / 24.0
    phase = np.linspace(0.0, np.pi, k)
    root = pts0[:, :1, :]
    rel_p = pts0 - root
    rel_b = bnd0 - root[:, :, None, :]
    frac = np.arange(n) / (n - 1)
    points = np.empty((n_frames, k, n, 3))
    boundary = np.empty((n_frames, k, n, 2, 3))
    for f in range(n_frames):
        ang = amplitude * np.sin(2 * np.pi * 1.2 * t[f] + phase)[:, None] * frac[None, :]  # (K, N)
        rot = Rotation.from_rotvec((ang[..., None] * np.array([0.0, 0.0, 1.0])).reshape(-1, 3))
        m = rot.as_matrix().reshape(k, n, 3, 3)
        points[f] = root + np.einsum("knab,knb->kna", m, rel_p)
        boundary[f] = root[:, :, None, :] + np.einsum("knab,knsb->knsa", m, rel_b)
    cam = CameraTrack(
        positions=np.tile(np.asarray(camera_position, dtype=np.float64), (n_frames, 1)),
        targets=np.zeros((n_frames, 3)),
        ups=np.tile([0.0, 1.0, 0.0], (n_frames, 1)),
        fov_deg=np.full(n_frames, 30.0),
        width=width,
        height=height,
        fps=24.0,
    )
    drawing = (np.arange(n_frames) // 2 * 2 if on_twos else np.arange(n_frames)).astype(np.int32)
    return Animation(
        points=points.astype(np.float32),
        boundary=boundary.astype(np.float32),
        head_pose=np.tile(np.eye(4, dtype=np.float32), (n_frames, 1, 1)),
        camera=cam,
        lock_ids=tuple(model.lock_ids),
        groups=tuple(model.groups),
        thickness=np.asarray(model.thickness, dtype=np.float32),
        fps=24.0,
        drawing=drawing,
    )
