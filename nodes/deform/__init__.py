"""Deformation: bending matched database units toward the sketches (``deform.rbf``, paper Eq. 3)."""
