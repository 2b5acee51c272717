"""Line maps: 3D segments with a finite extent, ids, labels, per-segment columns and a text format.

A :class:`LineMap` holds world endpoints ``segments`` (L, 2, 3) (world frame, the map's unit, usually
metres), unique integer ``ids``, optional string ``labels``, free header fields ``meta`` and named
per-segment numeric ``columns``. ``.lines`` gives the unit Plücker :class:`~eventgeom.Lines3D`
(``d = (Q - P)/|Q - P|``, ``m = P x d``). :meth:`LineMap.read` / :meth:`LineMap.write` use one small
text format (described in :meth:`LineMap.read`) that also covers the committed wall map,
``eventgeom/data/ecd_shapes_rotation_map.txt``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._checks import as_array
from .errors import DegenerateError
from .lines import Lines3D

__all__ = ["LineMap", "PlaneFit"]

Array = NDArray[np.float64]

#: Column names with a fixed meaning in the text format (everything else is a numeric ``columns`` entry).
GEOMETRY_COLUMNS = ("x0", "y0", "z0", "x1", "y1", "z1")
_KEY = re.compile(r"^#\s?([A-Za-z_][A-Za-z0-9_.-]*):(?:\s(.*))?$")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")
_DEFAULT_TITLE = "eventgeom line map"


class PlaneFit(NamedTuple):
    """Best-fit plane ``n . X = d`` of a map's endpoints (world frame, the map's unit)."""

    n: Array  #: (3,) unit normal, sign chosen so that ``d >= 0``
    d: float  #: offset: distance of the plane from the world origin
    rms: float  #: root-mean-square distance of the 2 L endpoints from the plane


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class LineMap:
    """``L`` 3D segments with ids (a map of straight edges).

    Parameters
    ----------
    segments : array-like, shape (L, 2, 3)
        World endpoints ``segments[i] = (P_i, Q_i)``, finite, ``P_i != Q_i``.
    ids : array-like of int, shape (L,), optional
        Unique segment ids (default ``0 .. L-1``). Ids name segments across files and subsets;
        row indices do not survive :meth:`subset`.
    labels : sequence of str, length L, optional
        Names without white space (e.g. ``"door_left"``), or ``None``.
    meta : mapping str -> str, optional
        Free header fields (``# key: value`` lines of the file); keys are names
        ``[A-Za-z_][A-Za-z0-9_.-]*`` other than ``columns``; values may hold newlines. Two keys
        have a place of their own in the file: ``title`` (its first line) and ``column_notes``
        (continuation lines of ``# columns:``).
    columns : mapping str -> array-like (L,), optional
        Named per-segment numbers (e.g. the wall map's ``n_frames``, ``support``); integer arrays
        stay int64, anything else becomes float64. Names as for ``meta``, not ``id``, ``label``
        or the endpoint names ``x0 .. z1``.

    All arrays are read-only copies. ``len(map)`` is ``L``; ``map.lines`` the unit Plücker lines.

    Raises
    ------
    ValueError
        Shapes, non-integer or repeated ids, bad labels, names or column lengths.
    DegenerateError
        Non-finite endpoints or a zero-length segment.
    """

    segments: Array
    ids: NDArray[np.int64] | None = None
    labels: tuple[str, ...] | None = None
    meta: Mapping[str, str] = field(default_factory=dict)
    columns: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        seg = as_array(self.segments, "segments", (None, 2, 3))
        n = seg.shape[0]
        length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        scale = np.maximum(1.0, np.abs(seg).max(axis=(1, 2))) if n else np.zeros(0)
        bad = np.flatnonzero(length <= 1e-12 * scale)
        if bad.size:
            raise DegenerateError(f"segments: zero-length segment(s) at index {bad[:10].tolist()}")
        ids = np.arange(n, dtype=np.int64) if self.ids is None else self._check_ids(self.ids, n)
        labels = None if self.labels is None else self._check_labels(self.labels, n)
        meta = {}
        for k, v in dict(self.meta).items():
            if not isinstance(k, str) or not _NAME.match(k) or k == "columns":
                raise ValueError(f"meta: keys must be names [A-Za-z_][A-Za-z0-9_.-]* other than 'columns', "
                                 f"found {k!r}")
            meta[k] = str(v)
        cols = {}
        for k, v in dict(self.columns).items():
            if not isinstance(k, str) or not _NAME.match(k) or k in ("id", "label", "columns") + GEOMETRY_COLUMNS:
                raise ValueError(f"columns: names must be [A-Za-z_][A-Za-z0-9_.-]* other than id, label and "
                                 f"x0..z1, found {k!r}")
            a = np.asarray(v)
            if a.shape != (n,):
                raise ValueError(f"columns[{k!r}] must have shape ({n},), found {a.shape}")
            if a.dtype.kind in "iub":
                a = a.astype(np.int64)
            else:
                a = as_array(a, f"columns[{k!r}]", (n,), finite=False)
            cols[k] = _readonly(a)
        d = (seg[:, 1] - seg[:, 0]) / length[:, None]
        lines = Lines3D._unchecked(d, np.cross(seg[:, 0], d))
        object.__setattr__(self, "segments", _readonly(seg))
        object.__setattr__(self, "ids", _readonly(ids))
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "meta", MappingProxyType(meta))
        object.__setattr__(self, "columns", MappingProxyType(cols))
        object.__setattr__(self, "_lines", lines)

    @staticmethod
    def _check_ids(ids: Any, n: int) -> NDArray[np.int64]:
        a = np.asarray(ids)
        if a.shape != (n,):
            raise ValueError(f"ids must have shape ({n},), found {a.shape}")
        if a.size and not np.issubdtype(a.dtype, np.integer):
            af = np.asarray(a, dtype=float)
            if not np.all(np.isfinite(af)) or np.any(af != np.round(af)):
                raise ValueError(f"ids must hold integers, found dtype {a.dtype}")
        a = a.astype(np.int64)
        u, counts = np.unique(a, return_counts=True)
        if np.any(counts > 1):
            raise ValueError(f"ids must be unique, repeated: {u[counts > 1][:10].tolist()}")
        return a

    @staticmethod
    def _check_labels(labels: Any, n: int) -> tuple[str, ...]:
        labels = tuple(labels)
        if len(labels) != n:
            raise ValueError(f"labels must have {n} entries (one per segment), found {len(labels)}")
        for i, s in enumerate(labels):
            if not isinstance(s, str) or not s or any(c.isspace() for c in s) or s.startswith("#"):
                raise ValueError(f"labels[{i}] must be a non-empty string without white space, not starting "
                                 f"with '#', found {s!r}")
        return labels

    # ------------------------------------------------------------------ geometry
    def __len__(self) -> int:
        return int(self.segments.shape[0])

    def __repr__(self) -> str:
        extra = f", columns={list(self.columns)}" if self.columns else ""
        return f"LineMap({len(self)} segments{extra})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LineMap):
            return NotImplemented
        return (np.array_equal(self.segments, other.segments) and np.array_equal(self.ids, other.ids)
                and self.labels == other.labels and dict(self.meta) == dict(other.meta)
                and self.columns.keys() == other.columns.keys()
                and all(np.array_equal(v, other.columns[k], equal_nan=v.dtype.kind == "f")
                        for k, v in self.columns.items()))

    __hash__ = None  # type: ignore[assignment]

    @property
    def lines(self) -> Lines3D:
        """Unit Plücker lines of the segments (world frame), ``L`` of them, in row order."""
        return self._lines  # type: ignore[attr-defined]

    @property
    def endpoints(self) -> tuple[Array, Array]:
        """``(P, Q)``, each (L, 3): first and second endpoints (read-only views)."""
        return self.segments[:, 0], self.segments[:, 1]

    def lengths(self) -> Array:
        """Segment lengths ``|Q - P|``, shape (L,) (map unit)."""
        return np.linalg.norm(self.segments[:, 1] - self.segments[:, 0], axis=1)

    def midpoints(self) -> Array:
        """Segment midpoints, shape (L, 3) (world frame)."""
        return 0.5 * (self.segments[:, 0] + self.segments[:, 1])

    def centroid(self) -> Array:
        """Mean of all endpoints, shape (3,) (e.g. where a simulated camera looks)."""
        return self.segments.reshape(-1, 3).mean(axis=0)

    def index_of(self, ids: Any) -> NDArray[np.int64]:
        """Row indices of the segments with ids ``ids`` (N,); ``ValueError`` names unknown ids."""
        q = np.atleast_1d(np.asarray(ids)).astype(np.int64)
        order = np.argsort(self.ids)
        pos = np.clip(np.searchsorted(self.ids, q, sorter=order), 0, max(len(self) - 1, 0))
        found = order[pos] if len(self) else pos
        ok = (self.ids[found] == q) if len(self) else np.zeros(q.shape, bool)
        if not np.all(ok):
            raise ValueError(f"ids not in the map: {q[~ok][:10].tolist()}")
        return found

    def subset(self, idx: Any) -> LineMap:
        """The segments ``idx`` (row indices or a boolean mask (L,)), with their ids, labels, columns.

        Raises
        ------
        ValueError
            An index out of ``[-L, L)``, a mask of the wrong length, or a non-integer index.
        """
        a = np.asarray(idx)
        n = len(self)
        if a.dtype == bool:
            if a.shape != (n,):
                raise ValueError(f"idx: a boolean mask must have shape ({n},), found {a.shape}")
            a = np.flatnonzero(a)
        else:
            a = np.atleast_1d(a)
            if a.ndim != 1 or (a.size and not np.issubdtype(a.dtype, np.integer)):
                raise ValueError(f"idx must be 1-D integer indices or a boolean mask, found shape {a.shape} "
                                 f"dtype {a.dtype}")
            if a.size and (a.min() < -n or a.max() >= n):
                raise ValueError(f"idx must index into [-{n}, {n}), found range [{a.min()}, {a.max()}]")
        labels = None if self.labels is None else tuple(self.labels[i] for i in a)
        return LineMap(self.segments[a], self.ids[a], labels, self.meta,
                       {k: v[a] for k, v in self.columns.items()})

    def plane(self) -> PlaneFit:
        """Least-squares plane of the 2 L endpoints (total least squares, by SVD).

        Returns
        -------
        PlaneFit
            ``n`` (3,) unit normal, ``d`` with ``n . X = d`` (sign chosen so that ``d >= 0``; for a
            plane through the origin, the first non-zero component of ``n`` is positive), and
            ``rms``, the root-mean-square distance of the endpoints from the plane (map unit).

        Raises
        ------
        DegenerateError
            Fewer than two segments, or all endpoints on one line (the plane is not defined).
        """
        X = self.segments.reshape(-1, 3)
        if len(self) < 2:
            raise DegenerateError(f"plane: needs at least 2 segments, found {len(self)}")
        c = X.mean(axis=0)
        _, s, Vt = np.linalg.svd(X - c, full_matrices=False)
        if s[1] <= 1e-12 * max(s[0], 1e-300):
            raise DegenerateError("plane: all endpoints lie on one line; the plane is not defined")
        n = Vt[2]
        d = float(n @ c)
        if d < 0 or (d == 0 and n[np.flatnonzero(n != 0)[0]] < 0):
            n, d = -n, -d
        return PlaneFit(n, abs(d) if d == 0 else d, float(s[2] / np.sqrt(X.shape[0])))

    def is_planar(self, tol: float | None = None) -> bool:
        """Whether all segments lie on one plane within ``tol``.

        Parameters
        ----------
        tol : float, optional
            Largest RMS distance of the endpoints from their best-fit plane (map unit). Default
            ``1e-3`` times the map's size (the RMS distance of the endpoints from their centroid).

        Returns
        -------
        bool
            ``True`` also when the plane is not unique (one segment, collinear segments).
        """
        if len(self) < 2:
            return True
        X = self.segments.reshape(-1, 3)
        size = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
        tol = 1e-3 * size if tol is None else float(tol)
        if not tol >= 0:
            raise ValueError(f"tol must be >= 0, found {tol!r}")
        try:
            return self.plane().rms <= tol
        except DegenerateError:
            return True

    # ------------------------------------------------------------------ text format
    @classmethod
    def read(cls, path: str | Path) -> LineMap:
        """Read a line map text file.

        Format (UTF-8, white-space separated, one segment per row)::

            # eventgeom line map                       <- a first free comment is meta["title"]
            # frame: world = motion-capture frame      <- '# key: value' lines become meta[key]
            #   more text                              <- '#' + 2 or more spaces continues the last key
            # columns: id x0 y0 z0 x1 y1 z1 support label
            3 0.0 0.0 1.0 0.5 0.0 1.0 120 door_left

        ``# columns:`` names the row's fields: ``x0 y0 z0 x1 y1 z1`` (the endpoints, required),
        optionally ``id`` (integer; default the row number from 0) and ``label`` (the last field, a
        string without spaces); every other name is a numeric per-segment column
        (:attr:`columns`; integer when all its values are). Without a ``# columns:`` line, rows are
        ``id x0 y0 z0 x1 y1 z1 [label]``. Lines continuing ``# columns:`` are kept as
        ``meta["column_notes"]``; other free comment lines are ignored. The committed wall map
        (``x0 .. z1 n_frames support``, ``# plane:`` and ``# camera_offset:`` header lines) is such
        a file.

        Raises
        ------
        FileNotFoundError
            If the file does not exist.
        ValueError
            A malformed row or header, naming the file and the 1-based line; repeated ids; a
            file without segments is allowed (an empty map).
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"line map not found: {path}")
        meta: dict[str, str] = {}
        names: list[str] | None = None
        last_key: str | None = None
        rows: list[list[str]] = []
        row_lines: list[int] = []
        title: str | None = None
        for i, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            s = raw.strip()
            if not s:
                continue
            if s.startswith("#"):
                if re.match(r"^#\s{2,}\S", s) and last_key is not None:  # continuation of the last key
                    key = "column_notes" if last_key == "columns" else last_key
                    text = s[1:].strip()
                    meta[key] = f"{meta[key]}\n{text}" if meta.get(key) else text
                    continue
                m = _KEY.match(s)
                if m is None:
                    if title is None and not meta and names is None and not rows and len(s) > 1:
                        title = s[1:].strip()
                    last_key = None
                    continue
                key, value = m.group(1), (m.group(2) or "").strip()
                if key == "columns":
                    if names is not None:
                        raise ValueError(f"{path}:{i}: a second '# columns:' line")
                    if rows:
                        raise ValueError(f"{path}:{i}: '# columns:' must come before the first segment row")
                    names = cls._parse_columns(value, f"{path}:{i}")
                    meta.setdefault("column_notes", "")
                else:
                    if key in meta:
                        raise ValueError(f"{path}:{i}: header key {key!r} given twice")
                    meta[key] = value
                last_key = key
                continue
            last_key = None
            rows.append(s.split())
            row_lines.append(i)
        if not meta.get("column_notes"):
            meta.pop("column_notes", None)
        if title is not None and title != _DEFAULT_TITLE:
            meta.setdefault("title", title)
        return cls._from_rows(rows, row_lines, names, meta, path)

    @staticmethod
    def _parse_columns(value: str, where: str) -> list[str]:
        names = value.split()
        for nm in names:
            if not _NAME.match(nm):
                raise ValueError(f"{where}: bad column name {nm!r}")
        dup = {nm for nm in names if names.count(nm) > 1}
        if dup:
            raise ValueError(f"{where}: repeated column name(s) {sorted(dup)}")
        missing = [nm for nm in GEOMETRY_COLUMNS if nm not in names]
        if missing:
            raise ValueError(f"{where}: '# columns:' lacks the endpoint column(s) {missing}")
        if "label" in names and names[-1] != "label":
            raise ValueError(f"{where}: 'label' must be the last column")
        return names

    @classmethod
    def _from_rows(cls, rows: list[list[str]], row_lines: list[int], names: list[str] | None,
                   meta: dict[str, str], path: Path) -> LineMap:
        with_label = None
        if names is None:
            names = ["id", *GEOMETRY_COLUMNS]
            with_label = any(len(r) == 8 for r in rows)
            if with_label:
                names = [*names, "label"]
        ncol = len(names)
        has_label = names[-1] == "label"
        values: dict[str, list[str]] = {nm: [] for nm in names}
        for r, i in zip(rows, row_lines):
            ok = len(r) == ncol or (with_label and len(r) == ncol - 1)
            if not ok:
                raise ValueError(f"{path}:{i}: expected {ncol} fields ({' '.join(names)}), found {len(r)}")
            if len(r) == ncol - 1:
                raise ValueError(f"{path}:{i}: no label while other rows have one (labels are all or none)")
            for nm, tok in zip(names, r):
                values[nm].append(tok)
        n = len(rows)

        def numbers(nm: str, integer: bool) -> np.ndarray:
            out = np.empty(n, np.int64 if integer else float)
            for j, tok in enumerate(values[nm]):
                try:
                    out[j] = int(tok) if integer else float(tok)
                except ValueError:
                    kind = "an integer" if integer else "a number"
                    raise ValueError(f"{path}:{row_lines[j]}: column {nm!r} must be {kind}, found {tok!r}") from None
                if not integer and not np.isfinite(out[j]) and nm in GEOMETRY_COLUMNS:
                    raise ValueError(f"{path}:{row_lines[j]}: column {nm!r} is not finite: {tok!r}")
            return out

        coords = np.stack([numbers(nm, False) for nm in GEOMETRY_COLUMNS], axis=1) if n else np.zeros((0, 6))
        seg = coords.reshape(-1, 2, 3)
        lengths = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        bad = np.flatnonzero(lengths <= 1e-12 * np.maximum(1.0, np.abs(seg).max(axis=(1, 2)) if n else 1.0))
        if bad.size:
            raise ValueError(f"{path}:{row_lines[bad[0]]}: zero-length segment (both endpoints equal)")
        ids = numbers("id", True) if "id" in names else None
        if ids is not None:
            order = np.argsort(ids, kind="stable")
            rep = np.flatnonzero(np.diff(ids[order]) == 0)
            if rep.size:
                j = int(order[rep[0] + 1])
                raise ValueError(f"{path}:{row_lines[j]}: id {ids[j]} repeats the id of line "
                                 f"{row_lines[int(order[rep[0]])]}")
        labels = tuple(values["label"]) if has_label else None
        cols: dict[str, np.ndarray] = {}
        for nm in names:
            if nm in GEOMETRY_COLUMNS or nm in ("id", "label"):
                continue
            toks = values[nm]
            integer = all(re.fullmatch(r"[+-]?\d+", t) for t in toks) and n > 0
            cols[nm] = numbers(nm, integer)
        try:
            return cls(seg, ids, labels, meta, cols)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None

    def write(self, path: str | Path, precision: int | None = None) -> None:
        """Write the map in the format of :meth:`read` (header, ``# columns:``, one row per segment).

        Parameters
        ----------
        path : str or Path
            Output file (overwritten).
        precision : int, optional
            Digits after the decimal point for the endpoints and float columns; default the
            shortest text that reads back to the same float (exact round trip).
        """
        names = ["id", *GEOMETRY_COLUMNS, *self.columns, *(["label"] if self.labels is not None else [])]
        meta = dict(self.meta)
        out = [f"# {meta.pop('title', _DEFAULT_TITLE)}"]
        notes = meta.pop("column_notes", "")
        for k, v in meta.items():
            first, *rest = v.split("\n")
            out.append(f"# {k}: {first}".rstrip())
            out.extend(f"#   {r}" for r in rest)
        out.append("# columns: " + " ".join(names))
        out.extend(f"#   {r}" for r in notes.split("\n") if notes)

        def fmt(x: float) -> str:
            return repr(float(x)) if precision is None else f"{x:.{int(precision)}f}"

        cols = list(self.columns.values())
        for i in range(len(self)):
            row = [str(int(self.ids[i]))] + [fmt(x) for x in self.segments[i].ravel()]
            row += [str(int(c[i])) if c.dtype.kind == "i" else fmt(c[i]) for c in cols]
            if self.labels is not None:
                row.append(self.labels[i])
            out.append(" ".join(row))
        Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")
