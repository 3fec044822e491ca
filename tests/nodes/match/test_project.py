"""match.project: the database projected into the key cameras."""

import numpy as np

from tests.support.match_scenes import CAM


def test_projection_shapes(setup):
    db, sk, proj, _ = setup
    assert proj.uv.shape == (2, 60, 5, 6, 17, 2) and proj.uv.dtype == np.float32
    assert proj.codes.shape == (2, 6, 16, 300) and proj.codes.dtype == np.uint16
    assert proj.behind.tolist() == [0, 0]
    uv, _ = CAM.project(np.asarray(db.points[7, 2, 3], np.float64))
    assert np.allclose(proj.uv[0, 7, 2, 3], uv, atol=1e-3)


def _moved(db, velocity=(0.0, 0.0, 0.0), head_turn_rad_per_frame=0.0):
    """db with every unit's points moving at ``velocity`` (m/s) along its frames, and the
    whole of it (head and hair) turning about y by the given angle per frame."""
    import dataclasses

    from scipy.spatial.transform import Rotation

    S, F = db.points.shape[:2]
    t = np.arange(F) / db.fps
    pts = np.asarray(db.points, np.float64) + t[None, :, None, None, None] * np.asarray(velocity)
    pose = np.tile(np.eye(4), (S, F, 1, 1))
    pose[:, :, :3, :3] = Rotation.from_rotvec(np.outer(np.arange(F), [0.0, head_turn_rad_per_frame, 0.0])).as_matrix()
    pts = np.einsum("fij,sfkpj->sfkpi", pose[0, :, :3, :3], pts)
    return dataclasses.replace(db, points=pts.astype(np.float32), head_pose=pose.astype(np.float32))


def test_hair_speed_is_how_fast_the_hair_moves_in_the_world(setup):
    """Each frame's hair speed is its points' mean speed in the world: a unit sliding at
    0.3 m/s reads 0.3 m/s; hair turning with the head moves (the shot replays a unit's
    head motion), at the speed the turn gives each point."""
    import dataclasses

    from hairgraph_nodes.match.project import MatchProject
    from tests.support.match_scenes import CTX

    db, sk, proj, _ = setup
    assert proj.hair_speed.shape == (60, 5) and proj.hair_speed.dtype == np.float32
    own = np.linalg.norm(np.gradient(np.asarray(db.points, np.float64), 1 / db.fps, axis=1), axis=-1)
    assert np.allclose(proj.hair_speed, own.mean(axis=(-1, -2)), rtol=1e-4, atol=1e-6)

    frozen = dataclasses.replace(db, points=np.repeat(db.points[:, :1], 5, axis=1))
    speed = lambda d: MatchProject().compute(d, sk, ctx=CTX)["projection"].hair_speed  # noqa: E731
    assert np.allclose(speed(frozen), 0.0, atol=1e-6)
    assert np.allclose(speed(_moved(frozen, velocity=(0.3, 0.0, 0.0))), 0.3, rtol=1e-4)
    turn = 0.05  # rad a frame about y, through the origin: each point at its distance from the axis
    radius = np.linalg.norm(np.asarray(frozen.points, np.float64)[..., [0, 2]], axis=-1).mean(axis=(-1, -2))
    mid = speed(_moved(frozen, head_turn_rad_per_frame=turn))[:, 1:-1]
    assert np.allclose(mid, radius[:, 1:-1] * 2 * np.sin(turn) / 2 * db.fps, rtol=1e-3)
