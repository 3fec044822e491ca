"""The wire data types of the hairgraph pipeline, re-exported in one place.

Each type is a frozen ``@wire`` dataclass over numpy arrays whose docstring states the
shape, dtype and space of every array. ``hair`` owns the head and the hair model,
``motion`` the impulse designs and the motion database; later pipeline stages add
their own modules here.
"""

from .animation import Animation, Camera, CameraTrack
from .hair import HairModel, HeadMesh
from .motion import ImpulseDesigns, MotionDB

__all__ = ["Animation", "Camera", "CameraTrack", "HeadMesh", "HairModel", "ImpulseDesigns", "MotionDB"]
