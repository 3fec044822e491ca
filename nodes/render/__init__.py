"""Render nodes: lock thickness meshes (``render.thickness``) and cel shading (``render.toon``)."""
