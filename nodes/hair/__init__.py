"""Hair nodes: the sparse hair model of locks (``hair.build_strands``), its splines, imported curves and retargeting."""

# node type hair.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("build_strands",)
