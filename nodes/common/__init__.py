"""Helpers shared by several node families (or by the editor), public and named for what they serve: no nodes here.

``cameras`` (checked cameras from typed fields), ``arc_length`` (strokes and projected locks
resampled alike), ``surface_queries`` (closest points, normals, inside-ness on a head),
``layouts`` (the hglayout lock-layout format), ``lock_frames`` (a lock's frame from its
boundary lines), ``clip_planes`` (the renderers' and SVG export's near and far planes),
``colliders`` (the head as colliders, keeping hair outside), ``unit_heads`` (the head
each lock of a key's unit rides on) and ``demo_shot`` (a known scene for the render and
export tests and benchmarks).
"""

NODE_MODULES = ()  # helpers only
