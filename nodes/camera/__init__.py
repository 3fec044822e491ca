"""Cameras: key cameras (``camera.key``), the camera over a shot (``camera.track``) and the
pinhole projection every later stage shares (``_pinhole``)."""
