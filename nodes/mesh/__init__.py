"""Mesh nodes: loading the character's head (``mesh.load_head``) and the built-in heads' UV map."""

# node type mesh.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("load_head",)
