"""Deformation: bending matched database units toward the sketches (``deform.rbf``, paper Eq. 3)."""

# node type deform.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("rbf",)
