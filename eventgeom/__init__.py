"""eventgeom: absolute pose and velocity of an event camera from known 3D lines.

Data model (see ``docs/architecture.md``): :class:`Pose` (world to camera, ``X_c = R X_w + t``),
:class:`Velocity`, :class:`Lines3D` (Plücker), :class:`PinholeCamera`, :class:`Observations`
(slices and events, struct of arrays), :class:`LineMap` (3D segments of a map). Solvers live in
:mod:`eventgeom.solvers`.
"""

from .camera import PinholeCamera
from .errors import DegenerateError
from .geometry import Pose, Velocity
from .linemap import LineMap
from .lines import Lines3D
from .observations import Observations
from .paths import data_dir, dataset_dir
from .tracking import Track, TrackOptions, track

__all__ = ["Pose", "Velocity", "Lines3D", "LineMap", "PinholeCamera", "Observations", "DegenerateError",
           "data_dir", "dataset_dir", "track", "Track", "TrackOptions"]
__version__ = "0.1.0"
