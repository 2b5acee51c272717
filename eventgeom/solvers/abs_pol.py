"""Absolute pose from event-plane normals: the polynomial (Cayley) solvers ``abs_pol`` and
``abs_pol_minimal``, hand-written wrappers around the generated cores in :mod:`._gen`.

Constraint (one line per slice, all slices at one instant): ``n_s . (R d_s) = 0``.

* :func:`abs_pol` minimises ``sum_s (n_s' R~(s) d_s)^2`` over the unnormalised Cayley rotation
  ``R~(s) = (1 - s's) I + 2[s]x + 2 s s'``; its three partial derivatives are three cubics in
  ``s`` (up to 27 solutions), solved by the generated elimination template
  :mod:`eventgeom.solvers._gen.abs_pol`.
* :func:`abs_pol_minimal` solves the three quadrics ``n_i' R~(s) d_i = 0`` of exactly three slices
  (up to 8 solutions), :mod:`eventgeom.solvers._gen.abs_pol_minimal` -- the minimal solver a
  robust estimator samples with.

Pipeline of both wrappers (vectorised over candidates, frames and batch instances):

1. **Data** from the slices: ``n = obs.slice_normal``, ``d = lines.d[obs.slice_line]``. All slices
   are treated as *one instant*: pass one window, ``obs.window(0)``.
2. **180-degree guard.** Cayley parameters are infinite at 180 degrees and ill-conditioned near it.
   The rotation is solved in a pre-rotated world frame: the line directions become ``Q_0 d``, the
   core returns roots ``s`` of ``R Q_0'`` and ``R = R(s) Q_0``. If any root is large (complex
   modulus > :data:`LARGE_ROOT` = 100, i.e. a solution within ~1.1 degrees of 180 degrees in that
   frame) or not finite, a second pass solves in three more frames ``Q_1..Q_3`` at once (one
   batched core call) and the candidates of all four frames are ranked together. The four
   frames' unit quaternions ``q_k`` are orthonormal in R^4; a rotation of quaternion ``q`` has
   ``|s| = sqrt(1 - c_k^2) / c_k`` in frame ``k`` with ``c_k = |<q, q_k>|`` and
   ``sum_k c_k^2 = 1``. A rotation badly conditioned in frame 0 (``c_0 < 0.01``) therefore has
   ``max_{k>=1} c_k >= 0.577`` (``|s| <= 1.42``) in one of the others: every rotation, 180 degrees
   included, is solved in a frame where it is well conditioned (roots up to ``|s| = 100`` are
   accurate in frame 0; tested down to exactly 180 degrees in ``tests/test_abs_pol.py``). The
   frames come from a fixed internal seed (deterministic results) or from a caller-provided
   ``rng``. The second pass runs only when needed (rarely for ``abs_pol``; for about 8 % of
   ``abs_pol_minimal`` calls, whose spurious roots are more often large) and costs three more
   core solves. Huge roots are turned into rotations without overflow (``_cayley``).
   *Verification* (``abs_pol`` only): the template itself can lose a root on a rare
   ill-conditioned instance (about 2 in 10,000 noise-free instances, at ordinary rotations). The
   event-plane fits give an estimate of the event noise ``sigma^2``; if the best candidate's
   orthogonality residuals are implausible for it (mean ``r_s^2 / (sigma^2 a' C_s a)`` above
   :data:`CHI2_REDO` = 1000, where ~1 is expected; see step 4 for ``C_s``), the second pass
   runs as well. Under the reference protocol this never fires on the right rotation (largest
   value seen ~2).
3. **Real roots**: a root is kept when ``max_j |Im s_j| <= imag_tol * (1 + |Re s|)`` (a tolerance
   relative to the root's magnitude: large roots, near 180 degrees in a frame, carry
   proportionally larger rounding); its real part is used. If no root passes, the
   ``n_fallback`` roots of smallest relative imaginary part are kept (a noisy double root may
   split into a complex pair).
4. **Root polish** (``polish_steps`` Gauss-Newton steps, default 2): each real candidate ``R`` is
   improved on the orthogonality residuals ``r_s = n_s . (R d_s)`` with the frame-free update
   ``R <- exp([delta]x) R``, ``J_s = (R d_s) x n_s``. With ``weighted=True`` (default) the
   residuals are weighted by their first-order inverse variance ``1 / (a' C_s a)``,
   ``a = R d_s``, where ``sigma^2 C_s`` is the covariance of the total-least-squares event-plane
   normal (the in-plane inverse event scatter; weights refreshed every step, so this is
   iteratively reweighted least squares started from every algebraic root). The weighted cost
   is the same polynomial system with ``n_s`` scaled by ``sqrt(w_s)``; since the weights depend
   on ``R`` we do not re-solve it but polish each root of the unweighted one. Slices whose line
   is short or has few events count less: under the reference protocol this lowers the median
   rotation error from 0.14 to 0.10 degrees (``benchmarks/abs_pol_accuracy.py``). With
   ``weighted=False`` the polish converges to the minimiser of the true (normalised)
   orthogonality cost ``sum_s (n_s . R d_s)^2`` (the study in
   ``notebooks/02_abs_pol_template.ipynb``); ``polish_steps=0`` returns the raw algebraic roots
   (the minimiser of the unnormalised Cayley cost). On noise-free data the polish also restores
   full precision of roots computed in a badly conditioned frame. This is not the ``refine``
   polish: it uses the slices' normals only, never the events. Duplicates (one rotation found in
   several frames) are merged.
5. **Translation** of each candidate by linear least squares on the collinearity rows
   ``((R d) x h) . t = -h . (R m)`` (the same estimate as
   :func:`eventgeom.solvers._common.translation_lsq`, computed for all candidates at once from a
   square root ``G_s`` of the per-slice scatter ``G_s' G_s = sum_e h_e h_e'``: three rows per slice
   stand exactly for all its events; normal equations plus one step of iterative refinement).
6. **Ranking** by the full pose cost of :mod:`eventgeom.solvers._common`
   (``sum_e dist_e^2 + w^2 sum_s (n_s . R d_s)^2``), never by ground truth.
7. Optional ``refine=True``: Levenberg-Marquardt polish (:func:`~._common.refine_pose`) of the
   best three candidates, then re-ranked.

Batched entry points :func:`abs_pol_batch` and :func:`abs_pol_minimal_batch` solve many slice
subsets of one ``(lines, obs)`` at once (a RANSAC's minimal samples, or many independent instances
concatenated into one problem) and return arrays instead of :class:`~eventgeom.Pose` lists.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DegenerateError
from ..geometry import Pose
from ..lines import Lines3D
from ..observations import Observations
from ._common import ORTH_WEIGHT, SolveInfo, check_problem, cheirality_order, front_fractions, pose_costs, refine_pose

__all__ = ["abs_pol", "abs_pol_minimal", "abs_pol_batch", "abs_pol_minimal_batch", "BatchResult"]

Array = NDArray[np.float64]

#: Seed of the internal frame draw (deterministic results when no ``rng`` is passed).
FRAME_SEED = 20260314
#: A root larger than this (complex modulus) or non-finite triggers the second pass.
LARGE_ROOT = 100.0
#: Default relative imaginary-part tolerance for real roots.
IMAG_TOL = 1e-6
#: Default Gauss-Newton root-polish steps (abs_pol: reweighted; abs_pol_minimal: Newton).
POLISH_STEPS = 2
POLISH_STEPS_MINIMAL = 2
#: Verification: a best candidate with a mean normalised orthogonality chi^2 above this triggers the
#: second pass (about 1 for the right rotation; see :func:`_implausible`).
CHI2_REDO = 1000.0
#: Floor of the event-noise variance estimate (normalised coordinates^2): ~1e-7 px at f = 800.
SIGMA2_FLOOR = 1e-20
#: Two candidate rotations closer than this (Frobenius) are one.
DEDUP_TOL = 1e-6

_CORES: dict[str, ModuleType] = {}


def _core(name: str) -> ModuleType:
    """The generated core module ``eventgeom.solvers._gen.<name>`` (imported once)."""
    if name not in _CORES:
        try:
            _CORES[name] = importlib.import_module(f"eventgeom.solvers._gen.{name}")
        except ImportError as exc:  # pragma: no cover - only before generation
            raise ImportError(f"the generated core eventgeom/solvers/_gen/{name}.py is missing; run "
                              "`python -m derivations.generate`") from exc
    return _CORES[name]


# ---------------------------------------------------------------------------- frames
def _quat_to_R(q: Array) -> Array:
    """Rotation matrices of unit quaternions ``(x, y, z, w)``, shape (..., 4) -> (..., 3, 3)."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


_FRAME_CACHE: list[Array] = []


def _frames(rng: np.random.Generator | None) -> Array:
    """Four rotations (4, 3, 3) whose unit quaternions are orthonormal in R^4 (main frame first)."""
    if rng is None and _FRAME_CACHE:
        return _FRAME_CACHE[0]
    gen = np.random.default_rng(FRAME_SEED) if rng is None else rng
    Qq, _ = np.linalg.qr(gen.normal(size=(4, 4)))
    out = _quat_to_R(np.ascontiguousarray(Qq.T))
    if rng is None:
        _FRAME_CACHE.append(out)
    return out


# ---------------------------------------------------------------------------- numeric pieces
def _slice_arrays(lines: Lines3D, obs: Observations
                  ) -> tuple[Array, Array, Array, Array, Array, Array, Array]:
    """Per-slice ``d, m, n`` (S, 3), the square root ``G_s`` (S, 3, 3) of the event scatter
    ``G_s' G_s = H_s = sum_e h_e h_e'`` (``G_s = diag(sqrt(eig)) U'``), and a square root ``W_s``
    (S, 3, 2) of the in-plane inverse scatter ``C_s = W_s W_s' = sum_{j=2,3} u_j u_j' / lambda_j``:
    to first order the covariance of a total-least-squares normal is ``sigma^2 C_s``, so
    ``Var(n_s . a) ~ sigma^2 a' C_s a = sigma^2 |W_s' a|^2`` for a direction ``a`` in the event
    plane. Also per slice the total-least-squares fit residual ``sum_e (h_e . n_s)^2`` (S,) and
    its degrees of freedom ``k_s - 2`` (S,) (the event-noise estimate
    ``sigma^2 = sum residual / sum dof`` of :func:`_implausible`; ``dof + 2`` is the slice's
    event count)."""
    S = obs.n_slices
    sl = obs.slice_line
    d = lines.d[sl]
    m = lines.m[sl]
    n = np.asarray(obs.slice_normal, dtype=float)
    h, es = obs.event_bearing, obs.event_slice
    hh = h[:, :, None] * h[:, None, :]
    idx = es[:, None] * 9 + _AR9
    H = np.bincount(idx.ravel(), weights=hh.ravel(), minlength=9 * S).reshape(S, 3, 3)
    ev, U = np.linalg.eigh(H)
    Ut = np.swapaxes(U, -1, -2)
    G = np.sqrt(np.maximum(ev, 0.0))[:, :, None] * Ut
    top = ev[:, 1:]
    inv = np.divide(1.0, top, out=np.zeros_like(top), where=top > 1e-12 * np.maximum(ev[:, 2:], 1e-300))
    W = U[:, :, 1:] * np.sqrt(inv)[:, None, :]
    resid = np.einsum("si,sij,sj->s", n, H, n)
    dof = np.bincount(es, minlength=S) - 2.0
    return d, m, n, G, W, resid, dof


def _sigma2(resid: Array, dof: Array) -> Array:
    """Event-noise variance from the slices' plane-fit residuals: ``sum resid / sum dof`` over the
    last axis (normalised coordinates^2)."""
    return np.sum(resid, axis=-1) / np.maximum(np.sum(np.maximum(dof, 0.0), axis=-1), 1.0)


_EYE = np.eye(3)
_AR9 = np.arange(9)
#: Levi-Civita symbol: ``(x cross y)_l = eps[l, j, k] x_j y_k``.
_EPS = np.zeros((3, 3, 3))
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0


def _solve3(M: Array, b: Array) -> Array:
    """Solve ``M x = b`` for stacks of 3x3 systems (..., 3, 3), (..., 3) by the adjugate.

    Elementwise; the fallback of :func:`_solve` when LAPACK rejects a (numerically) singular
    system (inf/NaN solutions for that one only instead of an exception for all).
    """
    a, bb, c = M[..., 0, 0], M[..., 0, 1], M[..., 0, 2]
    d, e, f = M[..., 1, 0], M[..., 1, 1], M[..., 1, 2]
    g, h, i = M[..., 2, 0], M[..., 2, 1], M[..., 2, 2]
    A, B_, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + bb * B_ + c * C
    inv = np.empty(M.shape)
    inv[..., 0, 0], inv[..., 1, 0], inv[..., 2, 0] = A, B_, C
    inv[..., 0, 1], inv[..., 1, 1], inv[..., 2, 1] = c * h - bb * i, a * i - c * g, bb * g - a * h
    inv[..., 0, 2], inv[..., 1, 2], inv[..., 2, 2] = bb * f - c * e, c * d - a * f, a * e - bb * d
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sum(inv * b[..., None, :], axis=-1) / det[..., None]


def _solve(M: Array, b: Array) -> Array:
    """Solve ``M x = b`` for stacks of regularised 3x3 systems (..., 3, 3), (..., 3)."""
    try:
        return np.linalg.solve(M, b[..., None])[..., 0]
    except np.linalg.LinAlgError:  # an exactly singular system: elementwise, inf/NaN for it only
        return _solve3(M, b)


#: ``[w]x.ravel() = w @ _SKEW9``.
_SKEW9 = np.zeros((3, 9))
_SKEW9[2, 1] = _SKEW9[0, 5] = _SKEW9[1, 6] = -1.0
_SKEW9[1, 2] = _SKEW9[2, 3] = _SKEW9[0, 7] = 1.0


def _skew(w: Array) -> Array:
    """``[w]x`` (..., 3, 3) of finite float arrays (..., 3), unchecked
    (see :func:`eventgeom.geometry.skew`)."""
    return (w @ _SKEW9).reshape(w.shape[:-1] + (3, 3))


def _exp(phi: Array) -> Array:
    """Rodrigues' formula ``exp([phi]x) = cos(th) I + (sin th / th) [phi]x + (1 - cos th)/th^2 phi phi'``
    (as :func:`eventgeom.geometry.so3_exp`, without its input conversion) in half angles,
    ``sin th / th = 2 q cos(th/2)``, ``(1 - cos th)/th^2 = 2 q^2`` with ``q = sin(th/2) / th``
    (``1/2`` at ``th = 0``): no cancellation and exact near zero."""
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    half = 0.5 * th
    q = np.divide(np.sin(half), th, out=np.full_like(th, 0.5), where=th > 0)
    a = (2.0 * q * np.cos(half))[..., None, None]
    b = (2.0 * q * q)[..., None, None]
    R = b * (phi[..., :, None] * phi[..., None, :]) + a * _skew(phi)
    return R + (1.0 - b * th2[..., None, None]) * _EYE


def _cayley(s: Array) -> Array:
    """:func:`eventgeom.geometry.cayley_to_R` (same overflow-free formula) without its input
    conversion: rotations (..., 3, 3) of finite Cayley parameters (..., 3), huge ones included."""
    r = np.max(np.abs(s), axis=-1, keepdims=True)
    r = np.where(r > 1.0, r, 1.0)
    c = r * np.sqrt(np.sum((s / r) ** 2, axis=-1, keepdims=True) + (1.0 / r) ** 2)  # sqrt(1 + s's)
    u = s / c
    uu = np.sum(u * u, axis=-1)[..., None, None]
    return (1.0 - 2.0 * uu) * _EYE + 2.0 * _skew(u / c) + 2.0 * u[..., :, None] * u[..., None, :]


def _real_roots(s: Array, imag_tol: float, n_fallback: int) -> tuple[Array, Array]:
    """Real parts (..., K, 3) and keep-mask (..., K) of complex roots (..., K, 3)."""
    re, im = s.real, s.imag
    with np.errstate(all="ignore"):
        rel = np.max(np.abs(im), axis=-1) / (1.0 + np.sqrt(np.sum(re * re, axis=-1)))
    finite = np.all(np.isfinite(re) & np.isfinite(im), axis=-1)
    rel = np.where(finite & np.isfinite(rel), rel, np.inf)  # NaN/inf roots never pass
    keep = rel <= imag_tol
    none = ~np.any(keep, axis=-1)
    if n_fallback > 0 and np.any(none):
        order = np.argsort(rel, axis=-1)[..., :n_fallback]
        fb = np.zeros_like(keep)
        np.put_along_axis(fb, order, True, axis=-1)
        keep = np.where(none[..., None], fb & np.isfinite(rel), keep)
    return np.where(keep[..., None], re, 0.0), keep


def _polish_matrices(n: Array, W: Array | None) -> Array:
    """Per-slice ``P_s = [[n_s]x | n_s | W_s]`` (B, S, 3, 4 or 6): for ``a = R d_s`` the row
    ``a' P_s`` is ``(J_s, r_s, W_s' a)`` with ``J_s = a x n_s``, ``r_s = n_s . a`` (one product for
    the Jacobian, the residual and the variance ``|W_s' a|^2`` of :func:`_polish_rotations`)."""
    parts = [_skew(n), n[..., :, None]]  # a' [n]x = ([n]x' a)' = (a x n)'
    if W is not None:
        parts.append(W)
    return np.concatenate(parts, axis=-1)


def _polish_rotations(R: Array, d: Array, P: Array, steps: int, weighted: bool) -> Array:
    """Gauss-Newton on ``r_s = n_s . (R d_s)``: R (B, K, 3, 3); d (B, S, 3); P (B, S, 3, 4|6) from
    :func:`_polish_matrices`.

    With ``weighted`` the residuals are weighted by ``1 / (a' C_s a) = 1 / |W_s' a|^2``,
    ``a = R d_s``, refreshed every step (see :func:`_slice_arrays`); padded slices (``n = 0``)
    drop out.
    """
    dk = d[:, None]
    Pk = P[:, None] if weighted else P[:, None, :, :, :4]
    for _ in range(steps):
        a = dk @ np.swapaxes(R, -1, -2)  # R d_s: (B, K, S, 3)
        Z = (a[..., None, :] @ Pk)[..., 0, :]  # (J, r[, W' a]): (B, K, S, 4|6)
        Z4 = Z[..., :4]
        if weighted:
            var = Z[..., 4] ** 2 + Z[..., 5] ** 2
            wt = np.divide(1.0, var, out=np.zeros_like(var), where=var > 0)
            wt = wt / np.maximum(np.max(wt, axis=-1, keepdims=True), 1e-300)
            Zw = Z4 * wt[..., None]
        else:
            Zw = Z4
        N = np.swapaxes(Zw, -1, -2) @ Z4  # [[J'WJ, J'Wr], ...]: (B, K, 4, 4)
        JtJ = N[..., :3, :3]
        tr = (JtJ[..., 0, 0] + JtJ[..., 1, 1] + JtJ[..., 2, 2])[..., None, None]
        JtJ = JtJ + (1e-12 * tr + 1e-300) * _EYE
        R = _exp(-_solve(JtJ, N[..., :3, 3])) @ R
    return R


def _translation_matrices(n: Array, G: Array, W: Array | None = None) -> Array:
    """Per-slice ``T_s`` (B, S, 6, 13 or 15) with ``[a, b]' T_s = (rows of [G_s [a]x | G_s b]
    (3 x 4, row-major), n_s . a[, W_s' a])`` for ``a = R d_s``, ``b = R m_s``: one product gives the
    three collinearity rows of the slice (``G_i x a``, ``G_i . b``), its orthogonality residual
    and, with ``W``, the square root of its variance shape (see :func:`_translations_costs`)."""
    B, S = G.shape[:2]
    T = np.zeros((B, S, 6, 13 if W is None else 15))
    T4 = T[..., :12].reshape(B, S, 6, 3, 4)  # a view
    T4[:, :, :3, :, :3] = np.einsum("bsij,ljm->bsmil", G, _EPS)  # (G_i x a)_l = eps_ljm G_ij a_m
    T4[:, :, 3:, :, 3] = np.swapaxes(G, -1, -2)
    T[:, :, :3, 12] = n
    if W is not None:
        T[:, :, :3, 13:] = W
    return T


def _translations_costs(R: Array, d: Array, m: Array, T: Array, w: float
                        ) -> tuple[Array, Array, Array, Array, Array | None]:
    """Least-squares translation, pose cost and translation condition for candidates.

    Parameters
    ----------
    R : (B, K, 3, 3) candidate rotations
    d, m : (B, S, 3) slice line direction and moment (zero rows = padding)
    T : (B, S, 6, 13|15) per-slice matrices of :func:`_translation_matrices` (from the normals,
        the square roots ``G_s`` of the event scatters, ``G_s' G_s = sum_e h_e h_e'``, and
        optionally ``W_s``)
    w : orthogonality weight

    Returns
    -------
    t : (B, K, 3); cost : (B, K); cond : (B, K) (condition number of the t rows);
    orth : (B, K, S) orthogonality residuals ``n_s . R d_s``; var : (B, K, S) their variance
    shapes ``|W_s' R d_s|^2`` (None without ``W``)

    Notes
    -----
    With ``l_s = R m_s + t x R d_s = b_s - [a_s]x t`` the algebraic collinearity cost is
    ``sum_e (h_e . l_s)^2 = |G_s l_s|^2``, so the three rows ``G_s [a_s]x t = G_s b_s`` per slice
    stand for all its events exactly. Solved by the normal equations (3x3, by their
    eigendecomposition, which also gives the condition number) plus one step of iterative
    refinement with the explicit rows, which recovers the accuracy of a QR solve for
    condition numbers up to ~1e7. The distance numerators ``|G_s l_s|^2`` are the final residuals
    of those rows.
    """
    B_, K = R.shape[:2]
    S = d.shape[1]
    Rt = np.swapaxes(R, -1, -2)
    ab = np.concatenate([d, m], axis=-1).reshape(B_, 1, 2 * S, 3) @ Rt  # R d, R m: (B, K, 2S, 3)
    ab = ab.reshape(B_, K, S, 1, 6)
    X = (ab @ T[:, None])[..., 0, :]  # (B, K, S, 13)
    Ay = X[..., :12].reshape(B_, K, 3 * S, 4)  # rows [G [a]x | G b]
    orth = X[..., 12]
    var = X[..., 13] ** 2 + X[..., 14] ** 2 if X.shape[-1] == 15 else None
    N = np.swapaxes(Ay, -1, -2) @ Ay  # (B, K, 4, 4)
    ev, V = np.linalg.eigh(N[..., :3, :3])
    cond = np.sqrt(np.where(ev[..., 0] > 0, ev[..., -1] / np.maximum(ev[..., 0], 1e-300), np.inf))
    # (M + reg I)^-1 = V diag(1 / (ev + reg)) V': the regularised inverse (finite t for a singular
    # system) from the same decomposition, one LAPACK call for the condition and both solves
    Minv = (V / (ev + (1e-14 * ev[..., -1:] + 1e-300))[..., None, :]) @ np.swapaxes(V, -1, -2)
    t = (Minv @ N[..., :3, 3:])[..., 0]
    v = np.empty((B_, K, 4, 1))
    v[..., :3, 0] = -t
    v[..., 3, 0] = 1.0
    res = Ay @ v  # G b - G [a]x t: (B, K, 3S, 1)
    t = t + (Minv @ (np.swapaxes(Ay, -1, -2) @ res)[..., :3, :])[..., 0]
    v[..., :3, 0] = -t
    gl = (Ay @ v).reshape(B_, K, S, 3)  # G_s l_s
    num = np.sum(gl * gl, axis=-1)
    a0, a1, a2 = ab[..., 0, 0], ab[..., 0, 1], ab[..., 0, 2]
    t0, t1, t2 = t[..., 0, None], t[..., 1, None], t[..., 2, None]
    l0 = ab[..., 0, 3] + (t1 * a2 - t2 * a1)
    l1 = ab[..., 0, 4] + (t2 * a0 - t0 * a2)
    den = l0 * l0 + l1 * l1
    with np.errstate(divide="ignore", invalid="ignore"):
        dist2 = np.where(den > 0, num / den, np.where(num > 0, np.inf, 0.0))
    cost = np.sum(dist2, axis=-1) + w * w * np.sum(orth * orth, axis=-1)
    return t, cost, cond, orth, var


def _dedup(R: Array, keep: Array, cost: Array, tol: float) -> Array:
    """Mask (..., K) dropping candidates within ``tol`` (Frobenius) of a better kept one.

    For rotations ``|R_i - R_j|_F^2 = 6 - 2 <R_i, R_j>``.
    """
    Rf = R.reshape(R.shape[:-2] + (9,))
    d2 = 6.0 - 2.0 * (Rf @ np.swapaxes(Rf, -1, -2))  # (..., K, K)
    close = d2 < tol * tol
    c = np.where(keep, cost, np.inf)
    K = c.shape[-1]
    idx = np.arange(K)
    better = (c[..., None, :] < c[..., :, None]) | (
        (c[..., None, :] == c[..., :, None]) & (idx[None, :] < idx[:, None]))
    dup = np.any(close & better & keep[..., None, :], axis=-1)
    return keep & ~dup


# ---------------------------------------------------------------------------- the engine
@dataclass(frozen=True)
class BatchResult:
    """Candidates of a batched solve, best first along axis 1.

    Attributes
    ----------
    R : ndarray, shape (B, K, 3, 3)
        Candidate rotations ``R_cw`` (world to camera).
    t : ndarray, shape (B, K, 3)
        Their least-squares translations.
    cost : ndarray, shape (B, K)
        Pose cost (``inf`` where ``valid`` is False).
    valid : ndarray of bool, shape (B, K)
        Real, distinct candidates; the valid ones come first.
    cond : ndarray, shape (B, K)
        Condition number of each translation system. (``R``, ``t`` and ``cond`` of entries whose
        ``valid`` is False are placeholders, e.g. the identity, zeros and ``inf``.)
    n_real : ndarray of int, shape (B,)
        Real roots before merging duplicates (over all frames and passes).
    second_pass : ndarray of bool, shape (B,)
        Whether the three extra frames were solved (a root near 180 degrees in the main frame).
    """

    R: Array
    t: Array
    cost: Array
    valid: NDArray[np.bool_]
    cond: Array
    n_real: NDArray[np.int64]
    second_pass: NDArray[np.bool_]

    def best(self) -> tuple[Array, Array, Array]:
        """The best candidate of each instance: ``R (B, 3, 3), t (B, 3), cost (B,)``."""
        return self.R[:, 0], self.t[:, 0], self.cost[:, 0]


def _roots(core: ModuleType, n: Array, d: Array, Qs: Array) -> Array:
    """Complex Cayley roots (B, F, N, 3) of ``R Q_k'`` for frames ``Qs`` (F, 3, 3); n, d (B, S, 3)."""
    dq = d[:, None] @ np.swapaxes(Qs, -1, -2)  # Q_k d_s: (B, F, S, 3)
    nq = np.broadcast_to(n[:, None], dq.shape)
    with np.errstate(all="ignore"):
        return np.asarray(core.solve(core.pack(nq, dq)))


def _rotations(s: Array, Qs: Array, imag_tol: float, n_fallback: int) -> tuple[Array, Array]:
    """Rotations (B, F*N, 3, 3) and keep-mask of roots ``s`` (B, F, N, 3) solved in frames ``Qs``."""
    B, F, N = s.shape[:3]
    sr, keep = _real_roots(s.reshape(B, F * N, 3), imag_tol, n_fallback)
    R = _cayley(sr).reshape(B, F, N, 3, 3) @ Qs[None, :, None]
    R = R.reshape(B, F * N, 3, 3)
    return np.where(keep[..., None, None], R, _EYE), keep


def _compress(R: Array, keep: Array) -> tuple[Array, Array]:
    """Move the kept candidates first and drop the columns no instance keeps."""
    cnt = np.count_nonzero(keep, axis=-1)
    K = max(int(cnt.max(initial=0)), 1)
    if R.shape[0] == 1:  # one instance: a plain gather of the kept columns
        idx = np.flatnonzero(keep[0]) if cnt[0] else np.zeros(1, np.intp)
        return R[:, idx], keep[:, idx]
    order = np.argsort(~keep, axis=-1, kind="stable")[:, :K]
    rows = np.arange(R.shape[0])[:, None]
    return R[rows, order], keep[rows, order]


def _engine(core_name: str, d: Array, m: Array, n: Array, G: Array, *, w: float, frames: Array,
            imag_tol: float, polish_steps: int, W: Array | None = None, weighted: bool = False,
            sig2: Array | None = None, n_fallback: int = 3) -> BatchResult:
    """Solve B instances: d, m, n (B, S, 3), G (B, S, 3, 3) scatter roots (zero rows pad slices).

    ``frames`` (4, 3, 3): rotations with orthonormal quaternions; the first is the main frame, the
    other three the second pass (see the module docstring). ``W`` (B, S, 3, 2): square roots of
    the normal covariance shapes ``C_s = W_s W_s'`` (weights of the polish when ``weighted``);
    ``sig2`` (B,): event noise variance estimate; with both, a best candidate whose orthogonality
    residuals are implausibly large for that noise triggers the second pass too (verification,
    module docstring step 2).
    """
    core = _core(core_name)
    B = d.shape[0]
    weighted = weighted and W is not None
    P = _polish_matrices(n, W if weighted else None) if polish_steps else None
    verify = W is not None and sig2 is not None
    T = _translation_matrices(n, G, W if verify else None)
    s = _roots(core, n, d, frames[:1])  # (B, 1, N, 3)
    mag = np.sqrt(np.sum(s.real**2 + s.imag**2, axis=-1))
    bad = np.any(~np.isfinite(mag) | (mag > LARGE_ROOT), axis=(1, 2))
    R, keep = _rotations(s, frames[:1], imag_tol, n_fallback)

    def sub(x: Array | None, idx: NDArray[np.int64] | None) -> Array | None:
        return x if (x is None or idx is None) else x[idx]

    parts: list[tuple[NDArray[np.int64], BatchResult]] = []
    if not bad.any():  # the common case: every instance solved in the main frame
        good, gi = np.arange(B), None
    else:
        good = np.flatnonzero(~bad)
        gi = good
    if good.size:
        r1, orth, var = _candidates(sub(R, gi), sub(keep, gi), sub(d, gi), sub(m, gi), sub(P, gi),
                                    sub(T, gi), w, polish_steps, weighted, bad[good])
        if verify:
            sus = _implausible(r1, orth, var, sub(n, gi), sig2[good])
            if np.any(sus):
                bad[good[sus]] = True
                r1 = _rows(r1, ~sus)
                good = good[~sus]
        if good.size:
            parts.append((good, r1))
    if not parts or parts[0][0].size < B:
        # second pass only for the instances that need it, finished separately so that the others
        # do not carry its 4x wider candidate arrays
        redo = np.flatnonzero(bad)
        s2 = _roots(core, n[redo], d[redo], frames[1:])  # (b, 3, N, 3)
        R2, keep2 = _rotations(s2, frames[1:], imag_tol, n_fallback)
        R2 = np.concatenate([R[redo], R2], axis=1)
        keep2 = np.concatenate([keep[redo], keep2], axis=1)
        parts.append((redo, _candidates(R2, keep2, d[redo], m[redo], sub(P, redo), T[redo], w,
                                        polish_steps, weighted, bad[redo])[0]))
    if len(parts) == 1 and parts[0][0].size == B:
        return parts[0][1]
    K = max(r.R.shape[1] for _, r in parts)
    out = BatchResult(np.broadcast_to(_EYE, (B, K, 3, 3)).copy(), np.zeros((B, K, 3)),
                      np.full((B, K), np.inf), np.zeros((B, K), bool), np.full((B, K), np.inf),
                      np.zeros(B, np.int64), bad)
    for idx, r in parts:
        k = r.R.shape[1]
        out.R[idx, :k], out.t[idx, :k], out.cost[idx, :k] = r.R, r.t, r.cost
        out.valid[idx, :k], out.cond[idx, :k], out.n_real[idx] = r.valid, r.cond, r.n_real
    return out


def _rows(r: BatchResult, mask: NDArray[np.bool_]) -> BatchResult:
    return BatchResult(r.R[mask], r.t[mask], r.cost[mask], r.valid[mask], r.cond[mask], r.n_real[mask],
                       r.second_pass[mask])


def _implausible(r: BatchResult, orth: Array, var: Array, n: Array, sig2: Array) -> NDArray[np.bool_]:
    """Best candidates whose orthogonality residuals are implausible for the event noise.

    ``chi2 = sum_s r_s^2 / (sigma^2 a' C_s a) / S`` with ``r_s = n_s . (R d_s)`` (``orth`` (b, S)),
    ``a = R d_s``, ``a' C_s a = |W_s' a|^2`` (``var`` (b, S)) of the best candidate and
    ``sigma^2`` estimated from the event-plane fits; about 1 at the right rotation, and a lost
    root (the template failing on a rare ill-conditioned instance) gives a far larger value.
    """
    S = np.count_nonzero(np.any(n != 0, axis=-1), axis=-1)
    s2 = np.maximum(sig2, SIGMA2_FLOOR)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        chi2 = np.sum(np.where(var > 0, orth * orth / (var * s2), 0.0), axis=-1) / np.maximum(S, 1)
    return ~r.valid[:, 0] | ~(chi2 <= CHI2_REDO)


def _candidates(R: Array, keep: Array, d: Array, m: Array, P: Array | None, T: Array, w: float,
                polish_steps: int, weighted: bool, second: NDArray[np.bool_]
                ) -> tuple[BatchResult, Array, Array | None]:
    """Polish, translation, cost, merging of duplicates and ranking of candidates R (B, K, 3, 3).

    Also the best candidate's orthogonality residuals and variance shapes (B, S) (see
    :func:`_translations_costs`; for :func:`_implausible`)."""
    R, keep = _compress(R, keep)
    ok = np.isfinite(R.reshape(R.shape[:-2] + (9,)).sum(axis=-1))
    if not ok.all():
        keep = keep & ok
        R = np.where(ok[..., None, None], R, _EYE)
    B, K = keep.shape
    nk = int(np.count_nonzero(keep))
    if B > 1 and nk < 0.75 * keep.size:
        # ragged batch (instances with fewer real roots than the widest one): polish and solve only
        # the kept candidates, each as its own instance, and scatter them back
        bi, ki = np.nonzero(keep)
        Rk = R[bi, ki][:, None]
        if polish_steps:
            Rk = _polish_rotations(Rk, d[bi], P[bi], polish_steps, weighted)
        tk, ck, dk, ok_, vk = _translations_costs(Rk, d[bi], m[bi], T[bi], w)
        R = R.copy()
        R[bi, ki] = Rk[:, 0]
        t = np.zeros((B, K, 3))
        t[bi, ki] = tk[:, 0]
        cost = np.full((B, K), np.inf)
        cost[bi, ki] = ck[:, 0]
        cond = np.full((B, K), np.inf)
        cond[bi, ki] = dk[:, 0]
        orth = np.zeros((B, K, d.shape[1]))
        orth[bi, ki] = ok_[:, 0]
        var = None
        if vk is not None:
            var = np.zeros((B, K, d.shape[1]))
            var[bi, ki] = vk[:, 0]
        ok = np.isfinite(R.reshape(R.shape[:-2] + (9,)).sum(axis=-1))
        if not ok.all():
            keep = keep & ok
            R = np.where(ok[..., None, None], R, _EYE)
    else:
        if polish_steps:
            R = _polish_rotations(R, d, P, polish_steps, weighted)
            ok = np.isfinite(R.reshape(R.shape[:-2] + (9,)).sum(axis=-1))
            if not ok.all():
                keep = keep & ok
                R = np.where(ok[..., None, None], R, _EYE)
        t, cost, cond, orth, var = _translations_costs(R, d, m, T, w)
    keep = keep & np.isfinite(cost)
    n_real = np.count_nonzero(keep, axis=-1)
    cost = np.where(keep, cost, np.inf)
    keep = _dedup(R, keep, cost, DEDUP_TOL)
    cost = np.where(keep, cost, np.inf)
    order = np.argsort(cost, axis=-1, kind="stable")
    if R.shape[0] == 1:
        o = order[0]
        res = BatchResult(R[:, o], t[:, o], cost[:, o], keep[:, o], cond[:, o], n_real.astype(np.int64),
                          second)
    else:
        rows = np.arange(R.shape[0])[:, None]
        res = BatchResult(R[rows, order], t[rows, order], cost[rows, order], keep[rows, order],
                          cond[rows, order], n_real.astype(np.int64), second)
    rows0 = np.arange(R.shape[0])
    best = order[:, 0]
    return res, orth[rows0, best], (None if var is None else var[rows0, best])


# ---------------------------------------------------------------------------- checks
def _check_geometry(d: Array, n: Array, dof: Array, solver: str) -> None:
    """Rotation: at least 3 distinct, not all parallel line directions ``d`` (S, 3) (the rotation
    about d is free otherwise). Translation: the collinearity rows of one line all point along its
    event-plane normal (noise-free), so a line gives one equation in ``t``: the normals ``n``
    (S, 3) of the slices with events (``dof + 2`` events, :func:`_slice_arrays`) must span R^3."""
    has_ev = dof > -2.0
    both = bool(has_ev.all()) and d.shape[0] >= 3
    if both:  # one batched SVD for both checks
        sv_d, sv_n = np.linalg.svd(np.stack([d, n]), compute_uv=False)
    else:
        sv_d = np.linalg.svd(d, compute_uv=False)
    if sv_d.size < 2 or sv_d[1] <= 1e-9 * sv_d[0]:
        raise DegenerateError(f"{solver}: all line directions are parallel; the rotation about them "
                              "is not determined")
    if not both:
        if not np.any(has_ev):
            raise DegenerateError(f"{solver}: no events; the translation needs collinearity rows")
        sv_n = np.linalg.svd(n[has_ev], compute_uv=False)
    if sv_n.size < 3 or sv_n[2] <= 1e-9 * sv_n[0]:
        raise DegenerateError(f"{solver}: the collinearity rows give fewer than 3 independent "
                              "equations in t (each line gives one: need >= 3 lines with events whose "
                              "event planes are not all through one direction)")


def _check_common(lines: Any, obs: Any, solver: str, imag_tol: float, polish_steps: int) -> None:
    check_problem(lines, obs, solver=solver, min_lines=3, min_events_per_line=1)
    if not (imag_tol >= 0 and np.isfinite(imag_tol)):
        raise ValueError(f"{solver}: imag_tol must be finite and >= 0, found {imag_tol!r}")
    if int(polish_steps) != polish_steps or polish_steps < 0:
        raise ValueError(f"{solver}: polish_steps must be an integer >= 0, found {polish_steps!r}")


def _finish(lines: Lines3D, obs: Observations, res: BatchResult, refine: bool, w: float,
            return_info: bool, solver: str, extra: dict[str, Any]) -> Any:
    valid = res.valid[0]
    k = int(np.count_nonzero(valid))
    if k == 0:
        raise DegenerateError(f"{solver}: no real solution (degenerate input?)")
    Rs, ts, costs, conds = res.R[0, :k], res.t[0, :k], res.cost[0, :k], res.cond[0, :k]
    # cheirality first (events in front of the camera), then the cost (candidates arrive by cost)
    order = cheirality_order(costs, front_fractions(lines, obs, Rs, ts))
    Rs, ts, costs, conds = Rs[order], ts[order], costs[order], conds[order]
    # orthonormal by construction; each pose views its own rows of these fresh arrays
    unchecked = Pose._unchecked
    poses = [unchecked(Rs[i], ts[i]) for i in range(k)]
    if refine:
        top = min(3, k)
        allp = [refine_pose(lines, obs, p, w) for p in poses[:top]] + poses[top:]
        aR, at = np.stack([p.R for p in allp]), np.stack([p.t for p in allp])
        allc = pose_costs(lines, obs, aR, at, w)
        order = cheirality_order(allc, front_fractions(lines, obs, aR, at))  # indices into allp (= conds)
        kept: list[int] = []
        for i in order:  # at most 3 + k poses: drop refinements that converged to the same pose
            if all(np.linalg.norm(allp[i].R - allp[j].R) > DEDUP_TOL
                   or np.linalg.norm(allp[i].t - allp[j].t) > DEDUP_TOL * (1 + np.linalg.norm(allp[j].t))
                   for j in kept):
                kept.append(int(i))
        poses = [allp[i] for i in kept]
        costs = allc[kept]
        conds = conds[kept]
    if not return_info:
        return poses
    info = SolveInfo(costs=np.asarray(costs, float), condition=float(conds[0]),
                     n_candidates=int(res.n_real[0]),
                     detail={"translation_conditions": np.asarray(conds),
                             "second_pass": bool(res.second_pass[0]), **extra})
    return poses, info


# ---------------------------------------------------------------------------- public
def abs_pol(lines: Lines3D, obs: Observations, refine: bool = False, return_info: bool = False, *,
            rng: np.random.Generator | None = None, weighted: bool = True,
            imag_tol: float = IMAG_TOL, polish_steps: int = POLISH_STEPS,
            orth_weight: float = ORTH_WEIGHT) -> Any:
    """Absolute pose from ``S >= 3`` slices of ``>= 3`` lines at one instant (27-solution solver).

    Finds all stationary points of the unnormalised Cayley orthogonality cost
    ``sum_s (n_s' R~(s) d_s)^2`` with the generated template, polishes each real one on the
    (by default variance-weighted) orthogonality residuals, then translation by least squares and
    ranking by the pose cost, as described in the module docstring.

    Parameters
    ----------
    lines : Lines3D
        World lines (L).
    obs : Observations
        Slices of ONE instant (e.g. ``scene.obs.window(0)``): all slices are treated as
        simultaneous; ``obs.slice_normal`` (S, 3) is in the camera frame, events give the
        collinearity rows for ``t``.
    refine : bool, default False
        Levenberg-Marquardt polish of the best candidates on the pose cost (as ``abs_lin``).
    return_info : bool, default False
        Also return a :class:`~eventgeom.solvers._common.SolveInfo` (``costs`` of the returned
        poses, ``condition`` = condition number of the best pose's translation system,
        ``n_candidates`` = real roots over all frames; ``detail``: ``second_pass`` (bool),
        ``translation_conditions`` of every returned pose).
    rng : numpy.random.Generator, optional
        Draws the pre-rotation frames; default: a fixed internal seed (:data:`FRAME_SEED`), so
        results are deterministic.
    imag_tol : float, default 1e-6
        Relative imaginary-part tolerance for real roots.
    weighted : bool, default True
        Weight the orthogonality residuals of the root polish by their inverse variance (module
        docstring, step 4); ``False``: unweighted (the normalised orthogonality cost).
    polish_steps : int, default 2
        Gauss-Newton root-polish steps on the orthogonality residuals (0: raw algebraic roots).
    orth_weight : float
        Weight ``w`` of the orthogonality term of the ranking cost.

    Returns
    -------
    poses : list of Pose
        World-to-camera poses, best first by the pose cost.
    info : SolveInfo
        Only with ``return_info=True``.

    Raises
    ------
    DegenerateError
        Fewer than 3 slices or 3 distinct lines with events, parallel directions, collinearity rows
        of rank < 3 for ``t`` (each line gives one independent equation in ``t``), or no real root.

    Notes
    -----
    With exactly three lines the pose is ambiguous: the minimal problem's up to 8 poses all fit
    the data exactly (see :func:`abs_pol_minimal`), and they are all returned, ranked by cost
    (ties). Four or more lines in general position determine it.
    """
    _check_common(lines, obs, "abs_pol", imag_tol, polish_steps)
    d, m, n, G, W, fres, fdof = _slice_arrays(lines, obs)
    _check_geometry(d, n, fdof, "abs_pol")
    res = _engine("abs_pol", d[None], m[None], n[None], G[None], w=orth_weight,
                  frames=_frames(rng), imag_tol=imag_tol, polish_steps=polish_steps,
                  W=W[None], weighted=weighted, sig2=_sigma2(fres, fdof)[None])
    return _finish(lines, obs, res, refine, orth_weight, return_info, "abs_pol", {})


def abs_pol_minimal(lines: Lines3D, obs: Observations, refine: bool = False, return_info: bool = False, *,
                    rng: np.random.Generator | None = None,
                    imag_tol: float = IMAG_TOL, polish_steps: int = POLISH_STEPS_MINIMAL,
                    orth_weight: float = ORTH_WEIGHT) -> Any:
    """Minimal absolute pose from exactly three slices of three distinct lines (up to 8 solutions).

    Solves ``n_i' R~(s) d_i = 0``, ``i = 1..3``; every real solution is returned (each satisfies
    the three orthogonality constraints exactly and, noise-free, its least-squares translation
    fits the events too: the minimal problem has up to 8 genuine poses). Ranked by the pose cost.

    Parameters
    ----------
    lines, obs, refine, return_info, rng, imag_tol, orth_weight
        As :func:`abs_pol`; ``obs`` must hold exactly 3 slices of 3 distinct lines, each with
        events (one instant).
    polish_steps : int, default 2
        Newton steps on the three constraints (frame-free update; no weighting: the system is
        square).

    Returns
    -------
    poses : list of Pose
        Distinct real solutions (at most 8), best first.
    info : SolveInfo
        Only with ``return_info=True``.

    Raises
    ------
    DegenerateError
        Not exactly 3 slices of 3 distinct lines with events, parallel directions, translation rows
        of rank < 3, or no real root.
    """
    _check_common(lines, obs, "abs_pol_minimal", imag_tol, polish_steps)
    if obs.n_slices != 3 or len(set(obs.slice_line.tolist())) != 3:
        raise DegenerateError("abs_pol_minimal needs exactly 3 slices of 3 distinct lines; found "
                              f"{obs.n_slices} slices of {np.unique(obs.slice_line).size} lines")
    d, m, n, G, _, _, fdof = _slice_arrays(lines, obs)
    _check_geometry(d, n, fdof, "abs_pol_minimal")
    res = _engine("abs_pol_minimal", d[None], m[None], n[None], G[None], w=orth_weight,
                  frames=_frames(rng), imag_tol=imag_tol, polish_steps=polish_steps)
    return _finish(lines, obs, res, refine, orth_weight, return_info, "abs_pol_minimal",
                   {})


def _batch_arrays(lines: Lines3D, obs: Observations, slices: Any, k: int | None, solver: str
                  ) -> tuple[Array, Array, Array, Array, Array, Array]:
    if not isinstance(lines, Lines3D) or not isinstance(obs, Observations):
        raise TypeError(f"{solver}: lines must be Lines3D and obs Observations")
    idx = np.asarray(slices)
    if idx.ndim != 2 or (k is not None and idx.shape[1] != k) or idx.shape[1] < 3:
        want = f"(B, {k})" if k is not None else "(B, S) with S >= 3"
        raise ValueError(f"{solver}: slices must have shape {want}, found {idx.shape}")
    if not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"{solver}: slices must hold integer slice indices, found dtype {idx.dtype}")
    if idx.size and (idx.min() < 0 or idx.max() >= obs.n_slices):
        raise ValueError(f"{solver}: slices must index into [0, {obs.n_slices}), found range "
                         f"[{idx.min()}, {idx.max()}]")
    if obs.n_slices and obs.slice_line.max() >= len(lines):
        raise ValueError(f"{solver}: obs.slice_line refers to line {int(obs.slice_line.max())} but lines "
                         f"has only {len(lines)}")
    d, m, n, G, W, fres, fdof = _slice_arrays(lines, obs)
    return d[idx], m[idx], n[idx], G[idx], W[idx], _sigma2(fres[idx], fdof[idx])


def stack_problems(problems: Any) -> tuple[Lines3D, Observations, NDArray[np.int64]]:
    """Concatenate independent one-instant problems for the batched entry points.

    Parameters
    ----------
    problems : sequence of (Lines3D, Observations)
        Each with the same number of slices ``S``.

    Returns
    -------
    lines : Lines3D
        All lines (problem ``b``'s line indices offset by the lines before it).
    obs : Observations
        All slices and events, re-indexed.
    slices : ndarray of int, shape (B, S)
        The slice indices of each problem, to pass to :func:`abs_pol_batch` (or their first
        three to :func:`abs_pol_minimal_batch`).
    """
    problems = list(problems)
    if not problems:
        raise ValueError("stack_problems needs at least one (lines, obs) problem")
    counts = {obs.n_slices for _, obs in problems}
    if len(counts) != 1:
        raise ValueError(f"stack_problems needs problems with equal slice counts, found {sorted(counts)}")
    line_off = np.cumsum([0] + [len(lines) for lines, _ in problems[:-1]])
    slice_off = np.cumsum([0] + [obs.n_slices for _, obs in problems[:-1]])
    cat = np.concatenate
    obs = Observations(cat([o.slice_line + k for (_, o), k in zip(problems, line_off)]),
                       cat([o.slice_time for _, o in problems]), cat([o.slice_normal for _, o in problems]),
                       cat([o.slice_window for _, o in problems]),
                       cat([o.event_slice + k for (_, o), k in zip(problems, slice_off)]),
                       cat([o.event_bearing for _, o in problems]), cat([o.event_time for _, o in problems]))
    lines = Lines3D(cat([li.d for li, _ in problems]), cat([li.m for li, _ in problems]),
                    unit=all(li.unit for li, _ in problems))
    S = counts.pop()
    return lines, obs, slice_off[:, None] + np.arange(S)[None, :]


def abs_pol_batch(lines: Lines3D, obs: Observations, slices: Any, *, rng: np.random.Generator | None = None,
                  weighted: bool = True, imag_tol: float = IMAG_TOL, polish_steps: int = POLISH_STEPS,
                  orth_weight: float = ORTH_WEIGHT) -> BatchResult:
    """Batched :func:`abs_pol`: solve ``B`` slice subsets of one problem at once.

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        One instant. Independent instances can be concatenated into one ``(lines, obs)`` (line
        indices offset per instance) and solved with one row of ``slices`` each.
    slices : array-like of int, shape (B, S), S >= 3
        Slice indices of each instance (equal count per instance).

    rng, weighted, imag_tol, polish_steps, orth_weight
        As :func:`abs_pol`.

    Returns
    -------
    BatchResult
        Arrays of candidates, best first (``.best()`` for the best pose of each instance). No
        degeneracy checks per instance: a degenerate instance shows as ``valid`` all False or a
        huge ``cond``. No ``refine``: polish chosen instances with
        :func:`~eventgeom.solvers._common.refine_pose`.
    """
    d, m, n, G, W, sig2 = _batch_arrays(lines, obs, slices, None, "abs_pol_batch")
    return _engine("abs_pol", d, m, n, G, w=orth_weight, frames=_frames(rng), imag_tol=imag_tol,
                   polish_steps=polish_steps, W=W, weighted=weighted, sig2=sig2)


def abs_pol_minimal_batch(lines: Lines3D, obs: Observations, slices: Any, *,
                          rng: np.random.Generator | None = None,
                          imag_tol: float = IMAG_TOL, polish_steps: int = POLISH_STEPS_MINIMAL,
                          orth_weight: float = ORTH_WEIGHT) -> BatchResult:
    """Batched :func:`abs_pol_minimal` over minimal samples ``slices`` (B, 3) of one problem.

    The RANSAC entry point: every row is a triple of slice indices (of distinct lines); all
    ``B`` samples are solved with one call of the generated core. See :func:`abs_pol_batch`.
    """
    d, m, n, G, _, _ = _batch_arrays(lines, obs, slices, 3, "abs_pol_minimal_batch")
    return _engine("abs_pol_minimal", d, m, n, G, w=orth_weight, frames=_frames(rng),
                   imag_tol=imag_tol, polish_steps=polish_steps)
