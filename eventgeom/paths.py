"""Where the real recordings are (``$EVENTGEOM_DATA``) and where results are cached (``$EVENTGEOM_CACHE``)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["data_dir", "dataset_dir", "cache_dir", "DataNotFoundError"]

ENV_VAR = "EVENTGEOM_DATA"
CACHE_ENV_VAR = "EVENTGEOM_CACHE"


class DataNotFoundError(FileNotFoundError):
    """A dataset folder is absent (a plain clone without ``../shared/data``)."""


def data_dir() -> Path:
    """The folder holding the datasets.

    ``$EVENTGEOM_DATA`` if set, else ``../shared/data`` beside the checkout (the folder that
    contains this package's project root). The folder may not exist: use :func:`dataset_dir`
    to get one dataset with a clear error, or test ``data_dir().is_dir()``.
    """
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser().resolve()
    root = Path(__file__).resolve().parent.parent  # project root (the checkout)
    return (root.parent / "shared" / "data").resolve()


def dataset_dir(name: str = "ecd_shapes_rotation") -> Path:
    """The folder of dataset ``name`` under :func:`data_dir`.

    Raises
    ------
    DataNotFoundError
        With the path tried and how to point ``EVENTGEOM_DATA`` elsewhere.
    """
    p = data_dir() / name
    if not p.is_dir():
        raise DataNotFoundError(f"dataset {name!r} not found at {p}; set {ENV_VAR} to the folder "
                                f"that contains {name}/")
    return p


def cache_dir() -> Path:
    """The folder for cached results (wall maps, textures): ``$EVENTGEOM_CACHE`` if set, else
    ``~/.cache/eventgeom``. Not created here: writers create it on demand."""
    env = os.environ.get(CACHE_ENV_VAR)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "eventgeom"
