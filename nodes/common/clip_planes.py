"""The near and far clip planes, metres along the view direction, that every image-making node shares.

This module owns ``Z_NEAR`` and ``Z_FAR``: render.toon's reference and GL renderers draw
between them, and export.svg leaves out a lock that reaches the near plane, so a lock the
renderer clips is missing from the line art too.
"""

Z_NEAR, Z_FAR = 0.01, 100.0
