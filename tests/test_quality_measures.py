"""tests/support/quality.py: each measure on synthetic data whose answer is known."""

import numpy as np
import pytest

from hairgraph.types import Animation, CameraTrack, HeadMesh
from hairgraph.types.sketch import Sketch, Sketches
from hairgraph_nodes.common.cameras import make_camera
from tests.support import quality as q


def _anim(points, head_pose=None, drawing=None):
    """An Animation around (T, K, P, 3) world points (the other fields are filler)."""
    T, K = points.shape[:2]
    z = np.zeros((T, 3))
    return Animation(
        points=np.asarray(points, np.float32),
        boundary=np.stack([points, points], -2).astype(np.float32),
        head_pose=np.tile(np.eye(4), (T, 1, 1)).astype(np.float32) if head_pose is None else head_pose,
        camera=CameraTrack(z + [0, 0, 1], z, z + [0, 1, 0], np.full(T, 30.0), 64, 48, 24.0),
        lock_ids=tuple(f"l{k}" for k in range(K)),
        groups=("g",) * K,
        thickness=np.ones(K, np.float32),
        fps=24.0,
        drawing=np.arange(T, dtype=np.int32) if drawing is None else drawing,
    )


# -- inside_stats ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def sphere():
    import trimesh

    # the hull's triangulation: subdividing and projecting leaves slight dents, and the
    # by-hand depth below is exact only for a convex mesh
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.1).convex_hull
    v, f = np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = v[f].mean(axis=1)
    return HeadMesh(v, f, "sphere"), c, n


def _plane_depth(p, sphere):
    """Depth below the surface of a convex mesh, by hand: min over faces of the distance
    to the face's plane (exact for points inside a convex polyhedron)."""
    _, c, n = sphere
    return np.min(((c - p) * n).sum(axis=1))


def _rigid(angle, t):
    R = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    return M


def test_inside_stats_known_depths_through_the_head_pose(sphere):
    head, c, n = sphere
    T, K, P = 2, 2, 5
    hp = np.zeros((T, K, P, 3))  # head space
    for t in range(T):
        for k in range(K):
            for j in range(P):
                face = 7 * (t * K * P + k * P + j) % len(c)
                hp[t, k, j] = c[face] + 0.002 * n[face]  # 2 mm outside
            hp[t, k, :2] = 0.0  # root and first joint deep inside: never measured
    hp[1, 0, 3] = c[11] - 0.003 * n[11]  # 3 mm inside
    hp[1, 1, 4] = c[40] - 0.0005 * n[40]  # 0.5 mm inside: within the 1 mm tolerance
    poses = np.stack([_rigid(0.3, [0.1, 0.2, -0.1]), _rigid(-0.7, [0.0, -0.05, 0.3])])
    world = np.einsum("tab,tkjb->tkja", poses[:, :3, :3], hp) + poses[:, None, None, :3, 3]
    s = q.inside_stats(_anim(world, head_pose=poses.astype(np.float32)), head)
    assert s["n_points"] == T * K * (P - 2)
    assert s["inside_fraction"] == pytest.approx(1 / 12)
    assert s["frames_fraction"] == 0.5 and s["inside_frames"] == [1]
    expected = _plane_depth(hp[1, 0, 3], sphere) * 1000.0
    assert expected == pytest.approx(3.0, abs=1e-6)
    assert s["max_depth_mm"] == pytest.approx(expected, abs=2e-4)  # float32 world points


def test_inside_stats_all_outside_is_zero(sphere):
    head, c, n = sphere
    pts = (c[:8] + 0.01 * n[:8]).reshape(1, 2, 4, 3)
    s = q.inside_stats(_anim(pts), head)
    assert s == {**s, "inside_fraction": 0.0, "frames_fraction": 0.0, "max_depth_mm": 0.0, "inside_frames": []}


def test_signed_distance_sign_and_size(sphere):
    head, c, n = sphere
    d = q.signed_distance(np.stack([c[0] - 0.004 * n[0], c[0] + 0.004 * n[0]]), head.vertices, head.faces)
    inside = -_plane_depth(c[0] - 0.004 * n[0], sphere)  # a neighbour's plane may be nearer than 4 mm
    assert d[0] == pytest.approx(inside, abs=1e-9) and d[1] == pytest.approx(0.004, abs=1e-9)


# -- sketch_fit ------------------------------------------------------------------------

CAM = make_camera([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 30.0, 640, 480)


def _sketch(frame, lock_index, points, cam=CAM):
    pts = np.asarray(points, np.float64)
    return Sketch(
        frame=frame,
        camera=cam,
        lock_ids=tuple(f"l{k}" for k in lock_index),
        lock_index=np.asarray(lock_index, np.int64),
        points=pts,
        raw=tuple(pts),
    )


def test_straight_lock_against_a_shifted_straight_stroke():
    L = 8
    T, K = 4, 2
    pts = np.zeros((T, K, L + 1, 3))
    x = 0.1 * np.linspace(0.0, 1.0, L + 1) ** 2  # unequal 3D spacing: the fit resamples by image arc
    pts[2, 1] = np.stack([x - 0.05, np.zeros_like(x), np.zeros_like(x)], 1)
    uv, _ = CAM.project(pts[2, 1])
    straight = q.resample_equal_arc(uv, L + 1)
    assert np.allclose(np.diff(straight, axis=0), np.diff(straight, axis=0)[0])  # equal steps on a line
    offset = np.array([3.0, 4.0])
    sk = Sketches((_sketch(2, [1], [straight + offset]),), ("l0", "l1"), L)
    fit = q.sketch_fit(_anim(pts), sk)
    (row,) = fit["rows"]
    assert row["key_frame"] == 2 and row["lock"] == "l1" and row["behind"] == 0
    # the Animation holds float32 points: a few micro-pixels of rounding
    assert row["px"] == pytest.approx(5.0, abs=1e-5)
    assert row["px_root"] == pytest.approx(0.0, abs=1e-5)
    assert row["eq1"] == pytest.approx(0.0, abs=1e-6)
    assert fit["mean_px"] == pytest.approx(5.0) and fit["max_px"] == pytest.approx(5.0)


def test_rotated_stroke_gives_its_angle_and_chord_distances():
    L = 6
    pts = np.zeros((1, 1, L + 1, 3))
    pts[0, 0, :, 1] = -np.linspace(0.0, 0.08, L + 1)  # hanging straight down
    uv, _ = CAM.project(pts[0, 0])
    theta = 0.25
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    rot = (uv - uv[0]) @ R.T + uv[0]
    fit = q.sketch_fit(_anim(pts), Sketches((_sketch(0, [0], [rot]),), ("l0",), L))
    (row,) = fit["rows"]
    assert row["eq1"] == pytest.approx(theta, abs=1e-6)  # float32 points
    r = np.linalg.norm(uv - uv[0], axis=1)
    assert row["px_root"] == pytest.approx(np.mean(2 * r * np.sin(theta / 2)), rel=1e-6)
    assert row["px"] == pytest.approx(row["px_root"], rel=1e-6)  # roots coincide


def test_eq1_wraps_angles():
    a = np.array([[0.0, 0.0], [-1.0, 0.001]])  # pointing left, just above -pi... wraps
    b = np.array([[0.0, 0.0], [-1.0, -0.001]])
    assert q.eq1_error(a, b) == pytest.approx(0.002, abs=1e-6)


# -- stroke_coverage -------------------------------------------------------------------


def test_stroke_coverage_on_a_painted_stroke():
    hair, other = q.toon_palette({})
    bg, skin, lit, outline, highlight = other[3], other[0], hair[0], hair[4], hair[3]
    img = np.empty((80, 100, 3), np.uint8)
    img[:] = bg
    img[39:42, 10:61] = lit  # columns 10..60 painted over the stroke's rows
    img[39:42, 30:33] = highlight
    img[10:13, :] = outline  # a black outline all along row 11
    img[60:70, :] = skin  # skin is not hair
    s1 = np.array([[10.5, 40.5], [50.0, 40.5], [90.5, 40.5]])  # length 80: samples at 26.5 .. 90.5
    s2 = np.array([[0.5, 11.5], [99.5, 11.5]])
    s3 = np.array([[0.5, 65.5], [99.5, 65.5]])
    sk = Sketch(
        frame=0,
        camera=make_camera([0, 0, 1], [0, 0, 0], [0, 1, 0], 30.0, 100, 80),
        lock_ids=("a", "b", "c"),
        lock_index=np.arange(3),
        points=np.zeros((3, 3, 2)),
        raw=(s1, s2, s3),
    )
    cov = q.stroke_coverage(img, sk, hair, other)
    # s1: 65 samples at u = 26.5 .. 90.5; pixels 26..60 painted, 61 is within 1 px
    assert cov["n_samples"][0] == 65
    assert cov["per_stroke"][0] == pytest.approx(36 / 65)
    assert cov["per_stroke"][1] == 1.0 and cov["per_stroke"][2] == 0.0
    assert cov["min"] == 0.0 and cov["mean"] == pytest.approx((36 / 65 + 1.0) / 3)
    assert q.stroke_coverage(img, sk, hair, other, tolerance_px=0)["per_stroke"][0] == pytest.approx(35 / 65)


def test_stroke_coverage_scales_strokes_and_reads_png(tmp_path):
    import imageio.v3 as iio

    hair, other = q.toon_palette({"background": [0.0, 0.0, 1.0]})
    img = np.zeros((40, 50, 3), np.uint8)
    img[:] = other[3]
    img[18:22, :] = np.round(np.array([0.35, 0.19, 0.15]) * 0.72 * 255)  # deep shadow
    img[18:22, 25:] = (hair[0].astype(int) + 3).clip(0, 255)  # lit, drifted a few levels
    path = tmp_path / "key.png"
    iio.imwrite(path, img)
    sk = Sketch(  # drawn on a 100 x 80 canvas: the image is half that
        frame=0,
        camera=make_camera([0, 0, 1], [0, 0, 0], [0, 1, 0], 30.0, 100, 80),
        lock_ids=("a",),
        lock_index=np.arange(1),
        points=np.zeros((1, 3, 2)),
        raw=(np.array([[0.0, 40.0], [99.0, 40.0]]),),
    )
    cov = q.stroke_coverage(path, sk, hair, other)
    assert cov["per_stroke"] == [1.0]


def test_hair_mask_nearest_palette_colour():
    hair, other = q.toon_palette({})
    img = np.stack([hair[0], hair[1], hair[2], hair[3], hair[4], other[0], other[1], other[2], other[3]])[None]
    assert q.hair_mask(img, hair, other).tolist() == [[True] * 5 + [False] * 4]


def test_key_frames_shown():
    a = _anim(np.zeros((9, 1, 2, 3)), drawing=np.array([0, 0, 2, 3, 3, 5, 5, 6, 6], np.int32))
    assert q.key_frames_shown(a, [3, 5, 8]) == {"shown": [True, True, False], "odd_keys": [3, 5], "odd_shown": True}
    assert q.key_frames_shown(a, [1])["odd_shown"] is False


# -- motion_jolts ----------------------------------------------------------------------


def test_motion_jolts_of_a_lock_that_stops_dead_at_a_key():
    """One point slides 2 mm a frame along x and stops at frame 6; the head turns 90
    degrees about z and drifts meanwhile, which the measure must take off."""
    from scipy.spatial.transform import Rotation

    T = 12
    x = np.minimum(np.arange(T), 6) * 0.002
    head = np.tile(np.eye(4), (T, 1, 1))
    head[:, :3, :3] = Rotation.from_euler("z", np.linspace(0, 90, T)[:, None], degrees=True).as_matrix()
    head[:, :3, 3] = np.arange(T)[:, None] * [0.01, 0.0, 0.0]
    local = np.zeros((T, 1, 2, 3))
    local[:, 0, 1, 0] = x  # point 1 slides; point 0 (the root) stays
    world = np.einsum("tij,tkpj->tkpi", head[:, :3, :3], local) + head[:, None, None, :3, 3]
    j = q.motion_jolts(_anim(world, head_pose=head.astype(np.float32)), key_frames=[0, 6, 11])
    assert j["per_frame"].shape == (T,)
    assert j["keys_max_frame"] == 6 and j["keys_max_mm"] == pytest.approx(2.0, abs=1e-3)
    assert j["max_mm"] == pytest.approx(2.0, abs=1e-3) and j["max_frame"] == 6
    assert j["median_mm"] < 1e-3  # steady sliding, standing: no change of velocity
