"""3D lines in Plücker coordinates.

A world line through point ``p`` with unit direction ``d`` has moment ``m = p x d``. Under a pose
``X_c = R X_w + t`` it becomes ``d_c = R d``, ``m_c = R m + [t]x R d``; its image line in
normalised coordinates is ``m_c`` (every bearing ``h`` of the line satisfies ``h . m_c = 0``), and
``m_c`` is the normal of the plane through the camera centre and the line (the event plane).
A :class:`Lines3D` stores read-only float64 copies of its arrays, checked once on construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._checks import as_array, float_tolerance, frozen, index_array
from .errors import DegenerateError
from .geometry import cross3

if TYPE_CHECKING:
    from .geometry import Pose

__all__ = ["Lines3D"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Lines3D:
    """``L`` lines in Plücker coordinates.

    Attributes
    ----------
    d : ndarray, shape (L, 3)
        Directions, normalised to unit length on construction unless ``unit=False`` (zero
        directions raise).
    m : ndarray, shape (L, 3)
        Moments ``m = p x d`` (scaled with ``d``); must satisfy ``d . m = 0`` (checked in float64,
        relative tolerance 1e-9, or 64 eps of the input dtype for coarser inputs such as float32).
    unit : bool
        ``True`` (default): unit directions. ``False`` keeps the given scale, e.g. the reference
        implementation's ``d = Q - P``, ``m = P x Q``: the same lines, but every constraint row of a
        line is then weighted by its segment length (all constraints are homogeneous in ``(d, m)``,
        so noise-free solutions are unchanged).

    Both arrays are stored as read-only C-contiguous float64 copies (any input dtype or layout).

    Raises
    ------
    ValueError
        On a wrong shape or a violated Plücker constraint.
    DegenerateError
        On NaN/inf or a zero direction.
    """

    d: Array
    m: Array
    unit: bool = True

    def __post_init__(self) -> None:
        tol = max(float_tolerance(self.d), float_tolerance(self.m))
        d = as_array(self.d, "d", (None, 3))
        m = as_array(self.m, "m", (None, 3))
        if d.shape != m.shape:
            raise ValueError(f"d and m must have the same shape, found {d.shape} and {m.shape}")
        nd = np.linalg.norm(d, axis=1)
        if np.any(nd == 0):
            raise DegenerateError(f"d: {int(np.sum(nd == 0))} line(s) have a zero direction")
        if self.unit:
            d, m = d / nd[:, None], m / nd[:, None]
            nd = np.ones_like(nd)
        scale = nd * np.maximum(np.linalg.norm(m, axis=1), nd)
        bad = np.flatnonzero(np.abs(np.sum(d * m, axis=1)) > tol * scale)
        if bad.size:
            raise ValueError(f"d and m violate the Plücker constraint d . m = 0 (relative tolerance {tol:.1e}) "
                             f"at line(s) {bad[:10].tolist()}")
        object.__setattr__(self, "d", frozen(d, self.d))
        object.__setattr__(self, "m", frozen(m, self.m))
        object.__setattr__(self, "unit", bool(self.unit))

    @classmethod
    def _unchecked(cls, d: Array, m: Array, unit: bool = True) -> Lines3D:
        """Internal fast path: build from C-contiguous float64 arrays already known to be valid and
        owned by the new object (no checks, no copies; they are made read-only)."""
        d.setflags(write=False)
        m.setflags(write=False)
        obj = object.__new__(cls)
        object.__setattr__(obj, "d", d)
        object.__setattr__(obj, "m", m)
        object.__setattr__(obj, "unit", unit)
        return obj

    @classmethod
    def from_endpoints(cls, P: Any, Q: Any, unit: bool = True) -> Lines3D:
        """Lines through ``P[i]`` and ``Q[i]``, shapes (L, 3); ``d = (Q - P)/|Q - P|``, ``m = P x d``.

        With ``unit=False``: the reference's unnormalised ``d = Q - P``, ``m = P x Q``.

        Raises
        ------
        DegenerateError
            If a segment has zero length.
        """
        P = as_array(P, "P", (None, 3))
        Q = as_array(Q, "Q", (None, 3))
        if P.shape != Q.shape:
            raise ValueError(f"P and Q must have the same shape, found {P.shape} and {Q.shape}")
        D = Q - P
        n = np.linalg.norm(D, axis=1)
        tol = 1e-12 * np.maximum(1.0, np.maximum(np.linalg.norm(P, axis=1), np.linalg.norm(Q, axis=1)))
        bad = np.flatnonzero(n <= tol)
        if bad.size:
            raise DegenerateError(f"zero-length segment(s) at index {bad.tolist()}: P == Q")
        if not unit:
            return cls(D, np.cross(P, Q), unit=False)
        d = D / n[:, None]
        return cls(d, np.cross(P, d))

    def __len__(self) -> int:
        return self.d.shape[0]

    def subset(self, idx: Any) -> Lines3D:
        """The lines ``idx`` (int indices, shape (K,), or a boolean mask, shape (L,)).

        Raises
        ------
        ValueError
            Naming ``idx``: out-of-range indices or a mask of the wrong length.
        """
        i = index_array(idx, "idx", len(self))
        return Lines3D._unchecked(self.d[i], self.m[i], self.unit)

    def closest_points(self) -> Array:
        """Point of each line closest to the origin, ``d x m / |d|^2``, shape (L, 3)."""
        return cross3(self.d, self.m) / np.sum(self.d * self.d, axis=1, keepdims=True)

    def translated(self, c: Any) -> Lines3D:
        """The same lines in a frame whose origin is at ``c`` (points ``p -> p - c``): ``m - c x d``.

        Parameters
        ----------
        c : array-like, shape (3,)
            New origin, in the current frame.

        Raises
        ------
        ValueError
            If ``c`` is not 3 finite numbers (naming ``c`` and the shape found).
        """
        c = as_array(c, "c", (3,), finite=False)
        if not np.all(np.isfinite(c)):
            raise ValueError(f"c must be finite, found {c.tolist()}")
        return Lines3D._unchecked(self.d, np.ascontiguousarray(self.m - cross3(c[None, :], self.d)), self.unit)

    def scaled(self, k: float) -> Lines3D:
        """The same lines with all lengths multiplied by ``k`` (points ``p -> k p``): ``m -> k m``.

        Raises
        ------
        ValueError
            If ``k`` is not a finite non-zero number.
        """
        try:
            kf = float(k)
        except (TypeError, ValueError):
            raise ValueError(f"k must be a number, found {k!r}") from None
        if not (np.isfinite(kf) and kf != 0.0):
            raise ValueError(f"k must be finite and non-zero, found {k!r}")
        return Lines3D._unchecked(self.d, kf * self.m, self.unit)

    def transform(self, pose: Pose) -> Lines3D:
        """Lines in the frame ``pose`` maps to: ``d' = R d``, ``m' = R m + [t]x R d``."""
        d_c = self.d @ pose.R.T
        return Lines3D(d_c, self.m @ pose.R.T + np.cross(pose.t, d_c), self.unit)

    def image_lines(self, pose: Pose) -> Array:
        """Unnormalised image lines ``m_c`` (normalised coordinates), shape (L, 3)."""
        d_c = self.d @ pose.R.T
        return self.m @ pose.R.T + np.cross(pose.t, d_c)
