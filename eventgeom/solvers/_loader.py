"""Loading the compiled kernels once, wherever the package is installed.

numba caches compiled code beside the sources (``__pycache__``). When the package folder is not
writable (a shared or container install) the kernels of this package are cached in a per-user
folder instead: ``$XDG_CACHE_HOME/eventgeom/numba`` (default ``~/.cache``), else a private
``eventgeom-numba-<uid>`` folder in the temporary directory; with none writable they compile in
memory on every run (one warning). ``NUMBA_CACHE_DIR``, when set, wins as in numba. A failed
import leaves nothing half-loaded: the next call retries and raises the same
:class:`KernelLoadError`. Entry points: :func:`kernels` (the module), :func:`cache_location`,
:func:`kernels_cached` (no numba import).
"""

from __future__ import annotations

import hashlib
import importlib
import os
import sys
import tempfile
import threading
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["kernels", "cache_location", "kernels_cached", "KernelLoadError", "KERNELS"]

#: The compiled module loaded by :func:`kernels`.
KERNELS = "eventgeom.solvers._kernels"

_PACKAGE = Path(__file__).resolve().parent.parent  # eventgeom/
_SOLVERS = Path(__file__).resolve().parent
_lock = threading.RLock()
_module: ModuleType | None = None
_configured = False


class KernelLoadError(ImportError):
    """The compiled kernels could not be loaded (the message says why; retried on the next call)."""


def _writable(folder: Path, private: bool = False) -> bool:
    """Whether ``folder`` exists or can be created, and a file can be written in it (as numba checks);
    ``private``: it must also belong to this user and be closed to others (0700)."""
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700 if private else 0o777)
        if private:
            st = folder.stat()
            if (hasattr(os, "getuid") and st.st_uid != os.getuid()) or st.st_mode & 0o077:
                return False
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def _subpath(source_dir: Path) -> str:
    """numba's name of a source folder's cache inside a cache root (``UserProvidedCacheLocator``)."""
    sub = os.path.abspath(source_dir)
    return "_".join([os.path.split(sub)[-1], hashlib.sha1(sub.encode()).hexdigest()])


def _user_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "eventgeom" / "numba"


def _tmp_root() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    return Path(tempfile.gettempdir()) / f"eventgeom-numba-{uid}"


def cache_root() -> tuple[str, Path | None]:
    """Where this package's kernels are cached: ``(kind, root)`` with kind ``"env"``
    (``NUMBA_CACHE_DIR``), ``"package"`` (beside the sources), ``"user"``, ``"tmp"`` or ``"none"``.

    For ``"package"`` the root is the package folder itself (each source folder caches in its own
    ``__pycache__``); for the others, source folder ``F`` caches in ``root / <numba subpath of F>``.
    """
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return "env", Path(env)
    if _writable(_SOLVERS / "__pycache__"):
        return "package", _PACKAGE
    root = _user_root()
    if _writable(root):
        return "user", root
    root = _tmp_root()
    if _writable(root, private=True):
        return "tmp", root
    return "none", None


def cache_location(source_dir: Path = _SOLVERS) -> Path | None:
    """Folder holding the numba cache of the kernels defined in ``source_dir`` (None: no cache)."""
    kind, root = cache_root()
    if root is None:
        return None
    if kind == "package":
        return Path(source_dir) / "__pycache__"
    return root / _subpath(Path(source_dir))


def kernels_cached() -> bool:
    """Whether the compiled kernels are in the cache this process uses (else the first solve compiles
    them). Reads the folder only; does not import numba."""
    folder = cache_location(_SOLVERS / "_numba")
    return folder is not None and folder.is_dir() and any(folder.glob("pose.abs_lin_solve-*.nbi"))


def _configure() -> None:
    """Point numba's cache for this package's files at :func:`cache_root` (once per process)."""
    global _configured
    if _configured:
        return
    kind, root = cache_root()
    if kind in ("env", "package"):
        _configured = True
        return
    from numba.core import caching, dispatcher

    if root is None:
        warnings.warn("eventgeom: no writable cache folder (package folder, ~/.cache, temporary folder): "
                      "the solvers' kernels compile in memory on every run", RuntimeWarning, stacklevel=4)
        original = dispatcher.Dispatcher.enable_caching

        def enable_caching(self: Any) -> None:
            if not _ours(getattr(self.py_func.__code__, "co_filename", "")):
                original(self)

        dispatcher.Dispatcher.enable_caching = enable_caching
        _configured = True
        return

    class EventgeomCacheLocator(caching.UserProvidedCacheLocator):
        """numba locator: this package's sources, cached under :func:`cache_root`."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            super().__init__(py_func, py_file)
            self._cache_path = str(root / _subpath(Path(py_file).parent))

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not _ours(py_file):
                return None
            return caching._SourceFileBackedLocatorMixin.from_function.__func__(cls, py_func, py_file)

    classes = caching.CacheImpl._locator_classes
    if not any(c.__name__ == "EventgeomCacheLocator" for c in classes):
        classes.insert(1, EventgeomCacheLocator)  # after NUMBA_CACHE_DIR's, before beside-the-source
    _configured = True


def _ours(py_file: str) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(_PACKAGE)
    except (OSError, ValueError):
        return False


def kernels() -> ModuleType:
    """The compiled kernels module, imported on the first call (numba and the cache set up here).

    Raises
    ------
    KernelLoadError
        If the import fails; nothing stays half-imported, so every later call retries and, if the
        cause persists, raises the same error.
    """
    global _module
    if _module is not None:
        return _module
    with _lock:
        if _module is not None:
            return _module
        before = set(sys.modules)
        try:
            _configure()
            mod = importlib.import_module(KERNELS)
        except Exception as exc:
            for name in set(sys.modules) - before:
                if name.startswith("eventgeom."):
                    del sys.modules[name]
            raise KernelLoadError(f"eventgeom: cannot load the compiled solver kernels: {type(exc).__name__}: "
                                  f"{exc}") from exc
        _module = mod
        return mod
