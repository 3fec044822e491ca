"""Write a head the way a user's file comes, for the README's example and the tests.

The built-in head2 with its painted face (or any texture given), as a textured GLB 27
units tall, off-centre, a few faces missing (not watertight), with a hair clip at the
back as a second part. ``python tools/make_user_head.py my_head.glb``
"""

from __future__ import annotations

import sys

import numpy as np
import trimesh
from PIL import Image


def write_user_head(path, texture: np.ndarray | None = None) -> trimesh.Trimesh:
    """Write the head to ``path`` (any format trimesh exports); texture: (H, W, 3) uint8
    or None (the painted face). Returns the head part as written."""
    from hairgraph import EvalContext
    from hairgraph_nodes.mesh.load_head import LoadHead, builtin_head_part

    h = LoadHead().compute(
        path="builtin:head2",
        unit="m",
        up_axis="y",
        front_axis="+z",
        recenter=False,
        fit_height=0.0,
        ctx=EvalContext("make_user_head"),
    )["head"]
    # The head without the built-in's neck: a user's head file is a head, and fit_height
    # then sizes the head itself (the README's example numbers are for a head alone).
    part_v, part_f = builtin_head_part("builtin:head2")
    n = len(part_v)
    assert np.array_equal(np.asarray(h.vertices[:n]), part_v)  # the neck follows the head in the file
    image = Image.fromarray(h.texture if texture is None else texture)
    mat = trimesh.visual.material.PBRMaterial(baseColorTexture=image, baseColorFactor=[255, 255, 255, 255])
    vis = trimesh.visual.TextureVisuals(uv=h.uv[:n], material=mat)
    head = trimesh.Trimesh(h.vertices[:n] * 137.0 + [40.0, -12.0, 7.5], part_f[10:], visual=vis, process=False)
    clip = trimesh.creation.icosphere(subdivisions=2, radius=3.0)
    clip.apply_translation([40.0, -8.0, -5.5])
    clip.visual.face_colors = [90, 60, 140, 255]
    trimesh.Scene([head, clip]).export(str(path))
    return head


if __name__ == "__main__":
    m = write_user_head(sys.argv[1] if len(sys.argv) > 1 else "my_head.glb")
    print(
        f"wrote {sys.argv[1] if len(sys.argv) > 1 else 'my_head.glb'}: {np.ptp(m.vertices[:, 1]):.1f} units tall, "
        f"watertight {m.is_watertight}"
    )
