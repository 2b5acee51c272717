"""Readers and writers of dataset files, and continuous-time ground truth.

* :mod:`.events` — :class:`EventArray`, the raw event container (sensor pixels, seconds).
* :mod:`.ecd` — Event-Camera Dataset text formats: :func:`read_events` / :func:`write_events`
  (``t x y p``), :func:`read_calib`, :func:`read_image_index`, :func:`read_frame`.
* :mod:`.recording` — :func:`load_ecd`: a whole sequence folder as an :class:`EcdRecording`.
* :mod:`.tum` — TUM trajectories (camera-to-world): :func:`read_tum`, :func:`write_tum`,
  :func:`write_tum_poses` (from this package's world-to-camera :class:`~eventgeom.Pose`).
* :mod:`.trajectory` — :class:`Trajectory`: interpolated ground truth, velocities, smoothing, camera offset.
* :mod:`.formats` — the files cameras write: :func:`read_event_file` (AEDAT4, Prophesee EVT2/EVT3
  ``.raw`` and ``.dat`` through faery; DSEC-style HDF5 through h5py; ECD text), :func:`write_event_file`.

Every malformed file raises :class:`FormatError` (a :class:`ValueError`, :mod:`._text`) naming the
file and the 1-based line. Only numpy and scipy are imported with this package; pyarrow (events)
and OpenCV (frames) are imported inside the functions that need them.
"""

from ._text import FormatError
from .ecd import (
    read_calib,
    read_events,
    read_frame,
    read_image_index,
    write_events,
)
from .events import EventArray
from .formats import (
    EVENT_FORMATS,
    EventFileInfo,
    detect_event_format,
    event_file_info,
    read_aedat4,
    read_dat,
    read_event_file,
    read_evt,
    read_hdf5,
    write_event_file,
)
from .recording import EcdRecording, load_ecd
from .trajectory import DEFAULT_SMOOTHING, Trajectory
from .tum import poses_to_tum, read_tum, write_tum, write_tum_poses

__all__ = ["FormatError", "EventArray", "read_events", "write_events", "read_calib",
           "read_image_index", "read_frame", "EcdRecording", "load_ecd", "read_tum", "write_tum",
           "write_tum_poses", "poses_to_tum", "Trajectory", "DEFAULT_SMOOTHING", "read_event_file",
           "write_event_file", "detect_event_format", "event_file_info", "EventFileInfo", "EVENT_FORMATS",
           "read_aedat4", "read_evt", "read_dat", "read_hdf5"]
