"""Render nodes: lock thickness meshes (``render.thickness``) and cel shading (``render.toon``)."""

# node type render.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("thickness", "toon")
