"""Symbolic building blocks: vectors, products, rotations, exponentials, exact zero tests.

Rotations are fully symbolic and written ``R = R~ / c`` (:func:`rotation`):

``"cayley"``
    ``R~(s) = (1 - s's) I + 2[s]x + 2 s s'``, ``c = 1 + s's`` (all but 180 degrees);
``"quaternion"``
    the homogeneous quaternion matrix, ``c = q'q`` (every rotation, no singularity);
``"matrix"``
    a generic 3x3 matrix of independent symbols (for identities true for *any* matrix).

:func:`symbolic_rotation` keeps ``1 / c`` as a symbol so expressions stay polynomial;
:func:`reduce_zero` clears it and expands numerators, so ``sympy.expand`` proves an identity
without ``simplify``. :func:`lambdify_batched` makes vectorised numpy functions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import sympy as sp
from numpy.typing import NDArray

__all__ = [
    "vec3", "mat3", "skew", "cross", "dot", "vec", "kron", "cayley_unnormalised", "rotation",
    "symbolic_rotation", "INVERSE_SCALES", "ROTATIONS", "so3_exp_rodrigues", "so3_exp_series", "is_zero",
    "reduce_zero", "lambdify_batched",
]

Matrix = sp.Matrix
Expr = sp.Expr

#: Rotation parametrisations accepted by the checks (see the module docstring).
ROTATIONS: tuple[str, ...] = ("cayley", "quaternion")


def vec3(name: str) -> Matrix:
    """Column 3-vector of real symbols ``name_1, name_2, name_3``, shape (3, 1)."""
    return sp.Matrix(sp.symbols(f"{name}_1:4", real=True))


def mat3(name: str) -> Matrix:
    """3x3 matrix of independent real symbols ``name_11 ... name_33``."""
    return sp.Matrix(3, 3, sp.symbols(f"{name}_1:4(1:4)", real=True))


def skew(w: Matrix) -> Matrix:
    """Cross-product matrix ``[w]x`` with ``[w]x a = w x a``, shape (3, 3)."""
    return sp.Matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def cross(a: Matrix, b: Matrix) -> Matrix:
    """``a x b`` for column 3-vectors."""
    return skew(a) * b


def dot(a: Matrix, b: Matrix) -> Expr:
    """``a . b`` as a scalar expression."""
    return (a.T * b)[0, 0]


def vec(M: Matrix) -> Matrix:
    """Column-major vectorisation (numpy ``M.ravel(order="F")``), shape (rows*cols, 1)."""
    return M.T.reshape(M.rows * M.cols, 1)


def kron(a: Matrix, b: Matrix) -> Matrix:
    """Kronecker product of column vectors, ``(a (x) b)[3 i + j] = a_i b_j``."""
    return sp.kronecker_product(a, b)


def cayley_unnormalised(s: Matrix | Sequence[Expr]) -> Matrix:
    """``R~(s) = (1 - s's) I + 2 [s]x + 2 s s'`` (3 x 3), so that ``R = R~(s) / (1 + s's)``.

    ``s`` : the three Cayley parameters (any SymPy expressions, a column or a sequence).
    """
    s = sp.Matrix(s)
    return (1 - dot(s, s)) * sp.eye(3) + 2 * skew(s) + 2 * s * s.T


def rotation(kind: str, name: str = "s") -> tuple[Matrix, Expr]:
    """A fully symbolic rotation as ``(R~, c)`` with ``R = R~ / c``.

    Parameters
    ----------
    kind : {"cayley", "quaternion", "matrix"}
        ``"cayley"``: ``R~ = (1 - s's) I + 2[s]x + 2 s s'``, ``c = 1 + s's`` (symbols
        ``name_1..3``); ``"quaternion"``: ``R~ = (w^2 - q'q) I + 2[q]x w + 2 q q'`` with
        ``(w, q) = name_0..3`` and ``c = w^2 + q'q``; ``"matrix"``: a generic matrix, ``c = 1``
        (not a rotation: only for identities that hold for every matrix).
    name : str
        Symbol prefix, so that two independent rotations can be built.

    Returns
    -------
    R_tilde : sympy.Matrix, shape (3, 3)
    c : sympy expression
    """
    if kind == "cayley":
        s = vec3(name)
        return cayley_unnormalised(s), 1 + dot(s, s)
    if kind == "quaternion":
        w = sp.Symbol(f"{name}_0", real=True)
        q = vec3(name)
        qq = dot(q, q)
        return (w**2 - qq) * sp.eye(3) + 2 * w * skew(q) + 2 * q * q.T, w**2 + qq
    if kind == "matrix":
        return mat3(name.upper()), sp.Integer(1)
    raise ValueError(f"kind must be one of 'cayley', 'quaternion', 'matrix', found {kind!r}")


#: Symbols ``w`` standing for ``1 / c`` of a rotation (see :func:`symbolic_rotation`), with ``c``.
INVERSE_SCALES: dict[sp.Symbol, Expr] = {}


def symbolic_rotation(kind: str, name: str = "s") -> Matrix:
    """The rotation ``R = w R~`` of :func:`rotation`, with a symbol ``w`` standing for ``1 / c``.

    Keeping ``1 / c`` as a symbol (registered in :data:`INVERSE_SCALES`) keeps every expression
    polynomial; :func:`reduce_zero` substitutes ``w = 1 / c`` and clears denominators by
    multiplying with the right power of ``c``, so no rational simplification is ever needed.
    """
    Rt, c = rotation(kind, name)
    if c == 1:
        return Rt
    w = sp.Symbol(f"w_{kind}_{name}", positive=True)  # unique per parametrisation and prefix
    INVERSE_SCALES[w] = c
    return w * Rt




def _clear_inverse(P: sp.Poly, w: sp.Symbol, c: sp.Poly) -> sp.Poly:
    """Numerator of the polynomial ``P = sum_k a_k w^k`` at ``w = 1/c``: ``sum_k a_k c^(D-k)``."""
    iw = P.gens.index(w)
    parts: dict[int, dict[tuple[int, ...], Any]] = {}
    for monom, coeff in P.terms():
        k = monom[iw]
        parts.setdefault(k, {})[monom[:iw] + (0,) + monom[iw + 1:]] = coeff
    D = max(parts)
    out = sp.Poly(0, *P.gens, domain=P.domain)
    for k, terms in parts.items():
        out += sp.Poly.from_dict(terms, *P.gens, domain=P.domain) * c ** (D - k)
    return out


def _as_poly(e: Expr, syms: list[sp.Symbol]) -> sp.Poly | None:
    try:
        return sp.Poly(e, *syms)
    except sp.PolynomialError:
        return None


def _reduce_entry(e: Expr) -> Expr:
    syms = sorted(sp.sympify(e).free_symbols, key=str)
    if not syms:
        return sp.expand(e)
    if any(pw.exp.is_negative for pw in sp.sympify(e).atoms(sp.Pow)):  # rational: clear denominators
        e = sp.numer(sp.together(e))
    P = _as_poly(e, syms)
    if P is None:  # transcendental entries (Rodrigues): plain expansion
        return sp.expand(e)
    for w in syms:
        if w in INVERSE_SCALES and not P.is_zero:
            P = _clear_inverse(P, w, sp.Poly(INVERSE_SCALES[w], *syms, domain=P.domain))
    return P.as_expr()


def reduce_zero(expr: Matrix | Expr) -> Matrix:
    """Reduce each entry to a polynomial that is zero iff the entry is identically zero.

    The entry is put over a common denominator (``together``), its numerator expanded as a
    ``sympy.Poly`` in all its symbols, and every ``w = 1/c`` of a :func:`symbolic_rotation`
    cleared (:func:`_clear_inverse`); entries with transcendental functions (Rodrigues' formula)
    are expanded as expressions instead.

    Returns
    -------
    sympy.Matrix
        Same shape as ``expr`` (a scalar becomes 1x1).
    """
    M = expr if isinstance(expr, sp.MatrixBase) else sp.Matrix([[expr]])
    return M.applyfunc(_reduce_entry)


def is_zero(expr: Matrix | Expr) -> bool:
    """True when every entry of ``expr`` is identically zero (see :func:`reduce_zero`)."""
    return all(e == 0 for e in reduce_zero(expr))


def so3_exp_rodrigues(omega: Matrix, tau: Expr) -> Matrix:
    """``exp([omega]x tau) = I + sin(th tau)/th [omega]x + (1 - cos(th tau))/th^2 [omega]x^2``,
    ``th = |omega|`` (symbolic; undefined at ``omega = 0``)."""
    th = sp.sqrt(dot(omega, omega))
    K = skew(omega)
    return sp.eye(3) + sp.sin(th * tau) / th * K + (1 - sp.cos(th * tau)) / th**2 * (K * K)


def so3_exp_series(omega: Matrix, tau: Expr, order: int) -> Matrix:
    """Truncated exponential ``sum_{k < order} (tau [omega]x)^k / k!`` (error ``O(tau^order)``)."""
    K = skew(omega) * tau
    out, term = sp.zeros(3, 3), sp.eye(3)
    for k in range(order):
        out += term
        term = term * K / (k + 1)
    return out


def lambdify_batched(inputs: Sequence[Matrix | Expr], exprs: Matrix | Sequence[Expr]
                     ) -> Callable[..., NDArray[np.float64]]:
    """Vectorised numpy function of symbolic expressions.

    Parameters
    ----------
    inputs : sequence of sympy matrices (or symbols)
        The argument groups, e.g. ``[n, d]`` with ``n, d`` 3x1 symbol matrices or ``[R]`` with a
        3x3 one. Matrix symbols are read row-major (numpy order).
    exprs : sympy.Matrix or sequence of expressions
        The ``K`` outputs (a matrix is flattened row-major).

    Returns
    -------
    f : callable
        ``f(*arrays) -> (N, K)``; ``arrays[i]`` has shape ``(N, *inputs[i].shape)`` (any shape
        with ``N * size`` entries, e.g. ``(N, 3)`` for a 3x1 group or ``(N,)`` for a scalar) or
        exactly ``size`` entries, which are shared by all ``N`` rows.
    """
    groups = [g if isinstance(g, sp.MatrixBase) else sp.Matrix([g]) for g in inputs]
    syms = [s for g in groups for s in g]
    out = list(exprs)
    f = sp.lambdify(syms, out, modules="numpy", cse=True)

    def g(*arrays: Any) -> NDArray[np.float64]:
        if len(arrays) != len(groups):
            raise ValueError(f"expected {len(groups)} arrays, found {len(arrays)}")
        flat = []
        n_rows = None
        for i, (grp, a) in enumerate(zip(groups, arrays)):
            a = np.asarray(a, float)
            k = len(grp)
            if a.size == k and (a.ndim <= 1 or a.shape == grp.shape):
                flat.append(a.reshape(1, k))
                continue
            if a.size % k:
                raise ValueError(f"arrays[{i}] must have N x {k} entries, found shape {a.shape}")
            a = a.reshape(-1, k)
            if n_rows is not None and a.shape[0] != n_rows:
                raise ValueError(f"arrays[{i}] has {a.shape[0]} rows, expected {n_rows}")
            n_rows = a.shape[0]
            flat.append(a)
        N = 1 if n_rows is None else n_rows
        cols = [c for a in flat for c in np.broadcast_to(a, (N, a.shape[1])).T]
        vals = f(*cols)
        return np.stack([np.broadcast_to(np.asarray(v, float), (N,)) for v in vals], axis=1)

    return g
