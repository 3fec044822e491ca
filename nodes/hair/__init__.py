"""Hair nodes: the sparse hair model of locks (``hair.build_strands``) and its splines."""
