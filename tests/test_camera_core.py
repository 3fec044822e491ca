"""The one pinhole camera core: every path that projects (``Camera.project``, a camera
checked by ``make_camera``, the matcher's database projection, the editor's ``Cam``, the SVG
exporter and the toon renderer's pyrender camera) puts a world point on the same
pixel, and ``Camera.ray`` through that pixel hits the point again."""

import os

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from hairgraph.types import Camera, CameraTrack  # noqa: E402
from hairgraph.types.animation import CameraError  # noqa: E402
from hairgraph_nodes.common import cameras  # noqa: E402
from hairgraph_nodes.export.svg import lock_paths  # noqa: E402
from hairgraph_nodes.match._project import project_database  # noqa: E402

CAMERAS = {
    "frontal": Camera(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), 40.0, 320, 240),
    "oblique_rolled": Camera(
        np.array([0.7, 0.35, 0.9]), np.array([0.02, 0.05, -0.03]), np.array([0.4, 1.0, -0.2]), 35.0, 400, 300
    ),
    "wide": Camera(np.array([-0.3, 0.1, 0.5]), np.array([0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.1]), 110.0, 256, 256),
    "narrow": Camera(np.array([0.5, 0.2, 3.0]), np.array([0.0, 0.05, 0.0]), np.array([-0.1, 1.0, 0.0]), 6.0, 320, 200),
    "tall": Camera(np.array([0.2, -0.4, -0.8]), np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.3, 0.0]), 50.0, 200, 360),
}
IDS = list(CAMERAS)


def _points(cam: Camera, n: int = 9) -> np.ndarray:
    """(n, 3) float64 world points spread over the middle of ``cam``'s view, built
    without the camera core: offsets from the target across the view direction."""
    rng = np.random.default_rng(1000 * int(cam.width) + int(cam.height))
    t, p = np.asarray(cam.target), np.asarray(cam.position)
    dist = np.linalg.norm(t - p)
    half = dist * np.tan(np.radians(cam.fov_deg) / 2.0) * min(1.0, cam.width / cam.height)
    return t + rng.uniform(-0.3, 0.3, size=(n, 3)) * half


def _reference(points: np.ndarray, cam: Camera) -> np.ndarray:
    """(n, 2) pixels from the written-out convention, point by point (the oracle)."""
    p, t, up = (np.asarray(a, dtype=np.float64) for a in (cam.position, cam.target, cam.up))
    fwd = (t - p) / np.linalg.norm(t - p)
    up_o = up - (up @ fwd) * fwd  # up made orthogonal to the view direction
    up_o /= np.linalg.norm(up_o)
    right = np.cross(fwd, up_o)
    f = (cam.height / 2.0) / np.tan(np.radians(cam.fov_deg) / 2.0)
    out = []
    for q in points:
        d = q - p
        z = d @ fwd
        out.append([cam.width / 2.0 + f * (d @ right) / z, cam.height / 2.0 - f * (d @ up_o) / z])
    return np.asarray(out)


@pytest.mark.parametrize("name", IDS)
def test_numpy_paths_agree(name):
    cam = CAMERAS[name]
    pts = _points(cam)
    uv, depth = cam.project(pts)
    assert uv.shape == (len(pts), 2) and uv.dtype == np.float64 and depth.shape == (len(pts),)
    assert (depth > 0).all()
    assert np.abs(uv - _reference(pts, cam)).max() < 1e-9
    assert ((uv > 0) & (uv < [cam.width, cam.height])).all()

    # camera.key's and sketch.load's checked construction makes the same camera.
    checked = cameras.make_camera(cam.position, cam.target, cam.up, cam.fov_deg, cam.width, cam.height)
    uv_p, depth_p = checked.project(pts)
    assert np.abs(uv_p - uv).max() < 1e-9 and np.abs(depth_p - depth).max() < 1e-12
    assert np.array_equal(checked.basis(), cam.basis())
    assert checked.focal_pixels() == cam.focal_pixels()
    assert np.array_equal(checked.view_rays(pts), cam.view_rays(pts))

    # The editor's camera carries no image size: it passes it per call.
    render2d = pytest.importorskip("hairgraph.editor.render2d")
    ed = render2d.Cam(cam.position, cam.target, cam.up, cam.fov_deg)
    uv_e, depth_e = ed.project(pts, cam.width, cam.height)
    assert np.abs(uv_e - uv).max() < 1e-9 and np.abs(depth_e - depth).max() < 1e-12
    r, u, f = ed.basis()
    b = cam.basis()
    assert np.allclose(r, b[0], atol=1e-15) and np.allclose(u, -b[1], atol=1e-15) and np.allclose(f, b[2])

    # The SVG exporter: each path starts at its lock's first left boundary point
    # (printed to 0.01 px), through the track's camera at the page's size.
    track = CameraTrack(
        cam.position[None], cam.target[None], cam.up[None], np.array([cam.fov_deg]), cam.width // 2, cam.height // 2
    )
    page = track.camera(0, cam.width, cam.height)
    boundary = np.repeat(pts[:, None, None, :], 2, axis=2)  # (K, 1, 2, 3)
    boundary = np.concatenate([boundary, boundary + 1e-3], axis=1)  # (K, 2, 2, 3)
    for k, d in lock_paths(boundary, page):
        start = np.array([float(x) for x in d[1:].split(" ")[0].split(",")])
        assert np.abs(start - uv[k]).max() <= 0.005 + 1e-9


@pytest.mark.parametrize("name", IDS)
def test_matcher_projection_agrees(name):
    """The matcher projects the whole database in float32: the same pixels to float32
    rounding (the camera-space coordinates carry ~1e-7 relative error, times the focal
    length in pixels)."""
    cam = CAMERAS[name]
    pts = _points(cam)
    uv, _ = cam.project(pts)
    uv_m, _, behind = project_database(pts[None, None, None], cam)
    assert behind == 0 and uv_m.dtype == np.float32
    tol = 4e-7 * cam.focal_pixels() * max(1.0, float(np.abs(pts).max()) / np.linalg.norm(cam.target - cam.position))
    assert np.abs(uv_m[0, 0, 0].astype(np.float64) - uv).max() < max(tol, 1e-4)
    uv32, _ = cam.project(pts, dtype=np.float32)
    assert uv32.dtype == np.float32 and np.abs(uv32 - uv).max() < max(tol, 1e-4)


@pytest.mark.parametrize("name", IDS)
def test_ray_round_trip(name):
    cam = CAMERAS[name]
    pts = _points(cam)
    uv, depth = cam.project(pts)
    o, d = cam.ray(uv)
    assert o.shape == (3,) and d.shape == (len(pts), 3)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-14)
    t = np.linalg.norm(pts - o, axis=1)
    assert np.abs(o + t[:, None] * d - pts).max() < 1e-9  # the ray hits the point
    assert np.abs((d @ cam.basis()[2]) * t - depth).max() < 1e-9
    uv2, _ = cam.project(o + 2.5 * d)  # and any point on it projects back to uv
    assert np.abs(uv2 - uv).max() < 1e-9
    o1, d1 = cam.ray(uv[0])
    assert d1.shape == (3,) and np.allclose(d1, d[0])
    render2d = pytest.importorskip("hairgraph.editor.render2d")
    oe, de = render2d.Cam(cam.position, cam.target, cam.up, cam.fov_deg).ray(tuple(uv[0]), cam.width, cam.height)
    assert np.allclose(oe, o) and np.abs(de - d[0]).max() < 1e-12


@pytest.mark.parametrize("name", IDS)
def test_gl_pose_is_the_same_pinhole(name):
    cam = CAMERAS[name]
    pose = cam.gl_pose()
    b = cam.basis()
    assert pose.shape == (4, 4) and np.allclose(pose[3], [0, 0, 0, 1])
    assert np.allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(pose[:3, :3]), 1.0)
    assert np.allclose(-pose[:3, 2], b[2]) and np.allclose(pose[:3, 3], cam.position)
    # OpenGL camera space: x right, y up, looking along -z.
    pts = _points(cam)
    w2c = np.linalg.inv(pose)
    pc = pts @ w2c[:3, :3].T + w2c[:3, 3]
    f = cam.focal_pixels()
    uv_gl = np.stack([cam.width / 2 + f * pc[:, 0] / -pc[:, 2], cam.height / 2 - f * pc[:, 1] / -pc[:, 2]], -1)
    assert np.abs(uv_gl - cam.project(pts)[0]).max() < 1e-9


def test_conventions_and_degenerate_cameras():
    cam = CAMERAS["frontal"]
    uv, z = cam.project(np.array([0.0, 0.0, 0.0]))
    assert np.allclose(uv, [160, 120]) and np.isclose(z, 1.0)
    assert cam.project(np.array([0.1, 0.0, 0.0]))[0][0] > 160  # +x right
    assert cam.project(np.array([0.0, 0.1, 0.0]))[0][1] < 120  # up is toward v = 0
    assert cameras.CameraError is CameraError and issubclass(CameraError, ValueError)
    for kw, msg in (
        (dict(target=np.array([0.0, 0.0, 1.0])), "looks nowhere"),
        (dict(up=np.zeros(3)), "zero vector"),
        (dict(up=np.array([0.0, 0.0, 2.0])), "parallel"),
    ):
        bad = Camera(**{**cam.__dict__, **kw})
        for call in (bad.basis, bad.gl_pose, lambda b=bad: b.project(np.zeros(3)), lambda b=bad: b.ray((1.0, 1.0))):
            with pytest.raises(CameraError, match=msg):
                call()
    # min_depth: points behind the camera are pushed off the image, never mirrored.
    uv_b, z_b = cam.project(np.array([0.1, 0.0, 2.0]), min_depth=1e-6)
    assert z_b < 0 and uv_b[0] > 1e4


def _egl() -> bool:
    try:
        from hairgraph_nodes.render._toon import CodeRenderer

        CodeRenderer(16, 16).close()
        return True
    except Exception:
        return False


@pytest.mark.skipif(not _egl(), reason="no offscreen OpenGL (EGL) context")
@pytest.mark.parametrize("name", IDS)
def test_toon_renderer_draws_where_the_camera_projects(name):
    """A small square facing the camera (parallel to the image plane, so it projects to
    a square centred on its centre's pixel), drawn by the toon renderer's pyrender
    camera in the window render.toon would pick: its covered pixels centre on uv."""
    from hairgraph_nodes.render._toon import CodeRenderer, code_colours, window
    from hairgraph_nodes.render.toon import frame_camera

    cam = CAMERAS[name]
    cam = frame_camera(cam.position, cam.target, cam.up, cam.fov_deg, cam.width, cam.height)
    pts = _points(cam, 4)
    uv, depth = cam.project(pts)
    b = cam.basis()
    renderer = CodeRenderer(cam.width, cam.height)
    try:
        for p, q, z in zip(pts, uv, depth):
            s = 4.0 * z / cam.focal_pixels()  # half size: 4 px
            quad = np.array([p - s * b[0] - s * b[1], p + s * b[0] - s * b[1], p + s * b[0] + s * b[1]])
            quad = np.concatenate([quad, [p - s * b[0] + s * b[1]]]).astype(np.float32)
            faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
            colours = code_colours(np.ones(4), np.zeros(4), np.full(4, 7))
            win = window(quad, cam, pad=6, align=2)
            assert win[2] > 0 and win[3] > 0
            code, dep = renderer.render(quad, colours, faces, cam, win)
            wgt = code[..., 2].astype(np.float64)  # the id channel: coverage at the edges
            assert wgt.sum() > 0
            rows, cols = np.indices(wgt.shape)
            centroid = np.array(
                [((cols + 0.5) * wgt).sum() / wgt.sum() + win[1], ((rows + 0.5) * wgt).sum() / wgt.sum() + win[0]]
            )
            assert np.abs(centroid - q).max() < 0.5, (centroid, q)
            full = dep[wgt == wgt.max()]
            assert np.abs(full[full > 0] - z).max() < 1e-3 * z  # pyrender's depth is the view depth
    finally:
        renderer.close()


def test_the_kept_basis_follows_the_camera_and_cannot_be_spoiled():
    cam = Camera(np.array([0.0, 0.1, 1.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), 40.0, 320, 240)
    first = cam.basis()
    first[:] = 0.0  # a caller writing into what it was given
    assert np.allclose(np.linalg.norm(cam.basis(), axis=1), 1.0)
    cam.position[0] = 0.5  # the camera's own array written in place
    fresh = Camera(np.array([0.5, 0.1, 1.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), 40.0, 320, 240)
    assert np.array_equal(cam.basis(), fresh.basis())
    assert cam.project(np.zeros(3))[0].tolist() == fresh.project(np.zeros(3))[0].tolist()
