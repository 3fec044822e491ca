"""Impulse design: the animator's force impulses (wind, head moves, forces on strands)."""

# node type impulse.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("design",)
