"""Cameras: key cameras (``camera.key``) and the camera over a shot (``camera.track``)."""

# node type camera.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("key", "track")
