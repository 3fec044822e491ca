"""Sketches: the animator's key-frame drawings (``sketch.load``: sketch.json and SVG files)."""
