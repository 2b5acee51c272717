"""eventgeom: absolute pose and velocity of an event camera from known 3D lines.

Data model (see ``docs/architecture.md``): :class:`Pose` (world to camera, ``X_c = R X_w + t``),
:class:`Velocity`, :class:`Lines3D` (Plücker), :class:`PinholeCamera`, :class:`Observations`
(slices and events, struct of arrays), :class:`LineMap` (3D segments of a map). Solvers live in
:mod:`eventgeom.solvers`; :func:`track` (raw events -> a trajectory) loads the front-end on first use.
"""

from typing import TYPE_CHECKING, Any

from .camera import PinholeCamera
from .errors import DegenerateError
from .geometry import Pose, Velocity
from .linemap import LineMap
from .lines import Lines3D
from .observations import Observations
from .paths import data_dir, dataset_dir

if TYPE_CHECKING:
    from .tracking import Track, TrackOptions, track

__all__ = ["Pose", "Velocity", "Lines3D", "LineMap", "PinholeCamera", "Observations", "DegenerateError",
           "data_dir", "dataset_dir", "track", "Track", "TrackOptions"]
__version__ = "0.1.0"

#: Loaded on first use: the tracker pulls in the compiled front-end, ``import eventgeom`` stays numpy only.
_LAZY = {"track": "tracking", "Track": "tracking", "TrackOptions": "tracking"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'eventgeom' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
