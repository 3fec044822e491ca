"""Sketches: the animator's key-frame drawings (``sketch.load``: sketch.json and SVG files)."""

# node type sketch.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("load",)
