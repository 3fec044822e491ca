"""Export nodes: PNG frames, MP4 and GIF video, SVG line art and USD curves, all written
under the run's ``--out`` folder, each file atomically (a temporary name, then a rename)."""
