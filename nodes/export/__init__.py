"""Export nodes: PNG frames, MP4 and GIF video, SVG line art and USD curves, all written
under the run's ``--out`` folder, each file atomically (a temporary name, then a rename)."""

# node type export.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("frames", "svg", "usd", "video")
