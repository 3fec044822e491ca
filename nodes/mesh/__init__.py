"""Mesh nodes: loading the character's head (``mesh.load_head``) and querying its surface."""
