"""The wire data types of the hairgraph pipeline, re-exported in one place.

Each type is a frozen ``@wire`` dataclass over numpy arrays whose docstring states the
shape, dtype and space of every array. ``hair`` owns the head and the hair model,
``motion`` the impulse designs and the motion database, ``sketch`` the key cameras,
sketches, projections, matches and deformed units, ``animation`` the cameras and the
finished shot, ``render`` the thickness meshes and rendered frames.
"""

from .animation import Animation, Camera, CameraTrack
from .hair import Colliders, HairModel, HeadMesh
from .motion import ImpulseDesigns, MotionDB
from .render import Frames, ThicknessMeshes
from .sketch import DeformedUnits, KeyCameras, MatchResult, Projection, Sketch, Sketches

__all__ = [
    "Animation",
    "Camera",
    "CameraTrack",
    "Colliders",
    "DeformedUnits",
    "Frames",
    "HairModel",
    "HeadMesh",
    "ImpulseDesigns",
    "KeyCameras",
    "MatchResult",
    "MotionDB",
    "Projection",
    "Sketch",
    "Sketches",
    "ThicknessMeshes",
]
