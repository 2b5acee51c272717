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
from ..geometry import Pose, cayley_to_R, cross3, so3_exp
from ..lines import Lines3D
from ..observations import Observations
from ._common import ORTH_WEIGHT, SolveInfo, check_problem, refine_pose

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
    ``G_s' G_s = H_s = sum_e h_e h_e'`` (``G_s = diag(sqrt(eig)) U'``), and the in-plane inverse
    scatter ``C_s = sum_{j=2,3} u_j u_j' / lambda_j`` (S, 3, 3): to first order the covariance of a
    total-least-squares normal is ``sigma^2 C_s``, so ``Var(n_s . a) ~ sigma^2 a' C_s a`` for a
    direction ``a`` in the event plane. Also per slice the total-least-squares fit residual
    ``sum_e (h_e . n_s)^2`` (S,) and its degrees of freedom ``k_s - 2`` (S,) (the event-noise
    estimate ``sigma^2 = sum residual / sum dof`` of :func:`_implausible`)."""
    S = obs.n_slices
    d = lines.d[obs.slice_line]
    m = lines.m[obs.slice_line]
    n = np.asarray(obs.slice_normal)
    h, es = obs.event_bearing, obs.event_slice
    hh = (h[:, :, None] * h[:, None, :]).reshape(-1, 9)
    idx = (es[:, None] * 9 + np.arange(9)).ravel()
    H = np.bincount(idx, weights=hh.ravel(), minlength=9 * S).reshape(S, 3, 3)
    ev, U = np.linalg.eigh(H)
    G = np.sqrt(np.maximum(ev, 0.0))[:, :, None] * np.swapaxes(U, -1, -2)
    top = ev[:, 1:]
    with np.errstate(divide="ignore"):
        inv = np.where(top > 1e-12 * np.maximum(ev[:, 2:], 1e-300), 1.0 / top, 0.0)
    C = (U[:, :, 1:] * inv[:, None, :]) @ np.swapaxes(U[:, :, 1:], -1, -2)
    resid = np.einsum("si,sij,sj->s", n, H, n)
    dof = np.bincount(es, minlength=S) - 2.0
    return d, m, n, G, C, resid, dof


def _sigma2(resid: Array, dof: Array) -> Array:
    """Event-noise variance from the slices' plane-fit residuals: ``sum resid / sum dof`` over the
    last axis (normalised coordinates^2)."""
    return np.sum(resid, axis=-1) / np.maximum(np.sum(np.maximum(dof, 0.0), axis=-1), 1.0)


_EYE = np.eye(3)


def _solve3(M: Array, b: Array) -> Array:
    """Solve ``M x = b`` for stacks of 3x3 systems (..., 3, 3), (..., 3) by the adjugate.

    Elementwise (much faster than LAPACK for many tiny systems); used for symmetric
    positive-definite, regularised Gauss-Newton and normal-equation matrices only.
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


def _real_roots(s: Array, imag_tol: float, n_fallback: int) -> tuple[Array, Array]:
    """Real parts (..., K, 3) and keep-mask (..., K) of complex roots (..., K, 3)."""
    with np.errstate(all="ignore"):
        re = s.real
        rel = np.max(np.abs(s.imag), axis=-1) / (1.0 + np.sqrt(np.sum(re * re, axis=-1)))
    finite = np.all(np.isfinite(re) & np.isfinite(s.imag), axis=-1)
    rel = np.where(finite & np.isfinite(rel), rel, np.inf)  # NaN/inf roots never pass
    keep = rel <= imag_tol
    none = ~np.any(keep, axis=-1)
    if n_fallback > 0 and np.any(none):
        order = np.argsort(rel, axis=-1)[..., :n_fallback]
        fb = np.zeros_like(keep)
        np.put_along_axis(fb, order, True, axis=-1)
        keep = np.where(none[..., None], fb & np.isfinite(rel), keep)
    return np.where(keep[..., None], re, 0.0), keep


def _polish_rotations(R: Array, n: Array, d: Array, steps: int, C: Array | None = None) -> Array:
    """Gauss-Newton on ``r_s = n_s . (R d_s)``: R (B, K, 3, 3); n, d (B, S, 3).

    With ``C`` (B, S, 3, 3) the residuals are weighted by ``1 / (a' C_s a)``, ``a = R d_s``,
    refreshed every step (see :func:`_slice_arrays`); padded slices (``n = 0``) drop out.
    """
    for _ in range(steps):
        a = d[:, None] @ np.swapaxes(R, -1, -2)  # R d_s: (B, K, S, 3)
        r = np.sum(a * n[:, None], axis=-1)
        J = cross3(a, n[:, None])
        if C is not None:
            var = np.sum(a[..., :, None] * C[:, None] * a[..., None, :], axis=(-1, -2))
            with np.errstate(divide="ignore"):
                wt = np.where(var > 0, 1.0 / var, 0.0)
            wt = wt / np.maximum(np.max(wt, axis=-1, keepdims=True), 1e-300)
            Jw = J * wt[..., None]
        else:
            Jw = J
        JtJ = np.swapaxes(Jw, -1, -2) @ J
        Jtr = np.sum(Jw * r[..., None], axis=-2)
        tr = (JtJ[..., 0, 0] + JtJ[..., 1, 1] + JtJ[..., 2, 2])[..., None, None]
        JtJ = JtJ + (1e-12 * tr + 1e-300) * _EYE
        R = so3_exp(-_solve3(JtJ, Jtr)) @ R
    return R


def _translations_costs(R: Array, d: Array, m: Array, n: Array, G: Array, w: float
                        ) -> tuple[Array, Array, Array]:
    """Least-squares translation, pose cost and translation condition for candidates.

    Parameters
    ----------
    R : (B, K, 3, 3) candidate rotations
    d, m, n : (B, S, 3) slice line direction, moment and event-plane normal (zero rows = padding)
    G : (B, S, 3, 3) per-slice square root of the event scatter, ``G' G = sum_e h_e h_e'``
    w : orthogonality weight

    Returns
    -------
    t : (B, K, 3); cost : (B, K); cond : (B, K) (condition number of the t rows)

    Notes
    -----
    With ``l_s = R m_s + t x R d_s = b_s - [a_s]x t`` the algebraic collinearity cost is
    ``sum_e (h_e . l_s)^2 = sum_s |G_s l_s|^2``: the three rows ``G_s (b_s - [a_s]x t)`` of a slice
    stand for all its events exactly. Solved by the normal equations (3x3, adjugate) plus one step
    of iterative refinement with the explicit rows, which recovers the accuracy of a QR solve for
    condition numbers up to ~1e7.
    """
    Rt = np.swapaxes(R, -1, -2)
    a = d[:, None] @ Rt  # R d: (B, K, S, 3)
    b = m[:, None] @ Rt  # R m
    Gk = G[:, None]  # (B, 1, S, 3, 3)
    A = cross3(Gk, a[..., None, :])  # G [a]x: row i is G_i x a, (B, K, S, 3, 3)
    y = np.sum(Gk * b[..., None, :], axis=-1)  # G b : (B, K, S, 3)
    B_, K, S = A.shape[:3]
    A = A.reshape(B_, K, 3 * S, 3)
    y = y.reshape(B_, K, 3 * S)
    At = np.swapaxes(A, -1, -2)
    M = At @ A
    ev = np.linalg.eigvalsh(M)
    cond = np.sqrt(np.where(ev[..., 0] > 0, ev[..., -1] / np.maximum(ev[..., 0], 1e-300), np.inf))
    M = M + (1e-14 * ev[..., -1:, None] + 1e-300) * _EYE  # finite t for a singular system
    t = _solve3(M, (At @ y[..., None])[..., 0])
    res = y - (A @ t[..., None])[..., 0]
    t = t + _solve3(M, (At @ res[..., None])[..., 0])
    l = b + cross3(t[:, :, None], a)
    gl = np.sum(Gk * l[..., None, :], axis=-1)
    num = np.sum(gl * gl, axis=-1)
    den = l[..., 0] ** 2 + l[..., 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        dist2 = np.where(den > 0, num / den, np.where(num > 0, np.inf, 0.0))
    orth = np.sum(n[:, None] * a, axis=-1)
    cost = np.sum(dist2, axis=-1) + w * w * np.sum(orth * orth, axis=-1)
    return t, cost, cond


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
        Condition number of each translation system.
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
    dq = np.einsum("fij,bsj->bfsi", Qs, d)
    nq = np.broadcast_to(n[:, None], dq.shape)
    with np.errstate(all="ignore"):
        return np.asarray(core.solve(core.pack(nq, dq)))


def _rotations(s: Array, Qs: Array, imag_tol: float, n_fallback: int) -> tuple[Array, Array]:
    """Rotations (B, F*N, 3, 3) and keep-mask of roots ``s`` (B, F, N, 3) solved in frames ``Qs``."""
    B, F, N = s.shape[:3]
    sr, keep = _real_roots(s.reshape(B, F * N, 3), imag_tol, n_fallback)
    R = cayley_to_R(sr).reshape(B, F, N, 3, 3) @ Qs[None, :, None]
    R = R.reshape(B, F * N, 3, 3)
    return np.where(keep[..., None, None], R, _EYE), keep


def _compress(R: Array, keep: Array) -> tuple[Array, Array]:
    """Move the kept candidates first and drop the columns no instance keeps."""
    K = max(int(np.max(np.count_nonzero(keep, axis=-1), initial=0)), 1)
    order = np.argsort(~keep, axis=-1, kind="stable")[:, :K]
    rows = np.arange(R.shape[0])[:, None]
    return R[rows, order], keep[rows, order]


def _engine(core_name: str, d: Array, m: Array, n: Array, G: Array, *, w: float, frames: Array,
            imag_tol: float, polish_steps: int, C: Array | None = None, weighted: bool = False,
            sig2: Array | None = None, n_fallback: int = 3) -> BatchResult:
    """Solve B instances: d, m, n (B, S, 3), G (B, S, 3, 3) scatter roots (zero rows pad slices).

    ``frames`` (4, 3, 3): rotations with orthonormal quaternions; the first is the main frame, the
    other three the second pass (see the module docstring). ``C`` (B, S, 3, 3): normal covariance
    shapes (weights of the polish when ``weighted``); ``sig2`` (B,): event noise variance estimate;
    with both, a best candidate whose orthogonality residuals are implausibly large for that
    noise triggers the second pass too (verification, module docstring step 2).
    """
    core = _core(core_name)
    B = d.shape[0]
    Cw = C if weighted else None
    s = _roots(core, n, d, frames[:1])  # (B, 1, N, 3)
    mag = np.sqrt(np.sum(s.real**2 + s.imag**2, axis=-1))
    bad = np.any(~np.isfinite(mag) | (mag > LARGE_ROOT), axis=(1, 2))
    R, keep = _rotations(s, frames[:1], imag_tol, n_fallback)

    def sub(x: Array | None, idx: NDArray[np.int64]) -> Array | None:
        return None if x is None else x[idx]

    parts: list[tuple[NDArray[np.int64], BatchResult]] = []
    good = np.flatnonzero(~bad)
    if good.size:
        r1 = _candidates(R[good], keep[good], d[good], m[good], n[good], G[good], sub(Cw, good), w,
                         polish_steps, bad[good])
        if C is not None and sig2 is not None:
            sus = _implausible(r1, d[good], n[good], C[good], sig2[good])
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
        parts.append((redo, _candidates(R2, keep2, d[redo], m[redo], n[redo], G[redo], sub(Cw, redo), w,
                                        polish_steps, bad[redo])))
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


def _implausible(r: BatchResult, d: Array, n: Array, C: Array, sig2: Array) -> NDArray[np.bool_]:
    """Best candidates whose orthogonality residuals are implausible for the event noise.

    ``chi2 = sum_s r_s^2 / (sigma^2 a' C_s a) / S`` with ``r_s = n_s . (R d_s)``, ``a = R d_s`` and
    ``sigma^2`` estimated from the event-plane fits; about 1 at the right rotation, and a lost
    root (the template failing on a rare ill-conditioned instance) gives a far larger value.
    """
    R = r.R[:, 0]
    a = d @ np.swapaxes(R, -1, -2)  # (b, S, 3)
    res = np.sum(a * n, axis=-1)
    var = np.sum(a[..., :, None] * C * a[..., None, :], axis=(-1, -2))
    S = np.count_nonzero(np.any(n != 0, axis=-1), axis=-1)
    s2 = np.maximum(sig2, SIGMA2_FLOOR)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        chi2 = np.sum(np.where(var > 0, res * res / (var * s2), 0.0), axis=-1) / np.maximum(S, 1)
    return ~r.valid[:, 0] | ~(chi2 <= CHI2_REDO)


def _candidates(R: Array, keep: Array, d: Array, m: Array, n: Array, G: Array, C: Array | None, w: float,
                polish_steps: int, second: NDArray[np.bool_]) -> BatchResult:
    """Polish, translation, cost, merging of duplicates and ranking of candidates R (B, K, 3, 3)."""
    R, keep = _compress(R, keep)
    ok = np.all(np.isfinite(R), axis=(-1, -2))
    if not np.all(ok):
        keep = keep & ok
        R = np.where(ok[..., None, None], R, _EYE)
    if polish_steps:
        R = _polish_rotations(R, n, d, polish_steps, C)
        ok = np.all(np.isfinite(R), axis=(-1, -2))
        keep = keep & ok
        R = np.where(ok[..., None, None], R, _EYE)
    t, cost, cond = _translations_costs(R, d, m, n, G, w)
    keep = keep & np.isfinite(cost)
    n_real = np.count_nonzero(keep, axis=-1)
    cost = np.where(keep, cost, np.inf)
    keep = _dedup(R, keep, cost, DEDUP_TOL)
    cost = np.where(keep, cost, np.inf)
    order = np.argsort(cost, axis=-1, kind="stable")
    rows = np.arange(R.shape[0])[:, None]
    return BatchResult(R[rows, order], t[rows, order], cost[rows, order], keep[rows, order],
                       cond[rows, order], n_real.astype(np.int64), second)


# ---------------------------------------------------------------------------- checks
def _check_rotation_geometry(d: Array, solver: str) -> None:
    """At least 3 distinct, not all parallel line directions (rotation about d is free otherwise)."""
    sv = np.linalg.svd(d, compute_uv=False)
    if sv.size < 2 or sv[1] <= 1e-9 * sv[0]:
        raise DegenerateError(f"{solver}: all line directions are parallel; the rotation about them "
                              "is not determined")


def _check_translation_geometry(lines: Lines3D, obs: Observations, solver: str) -> None:
    """The collinearity rows of one line all point along its event-plane normal (noise-free), so a
    line gives one equation in ``t``: the normals of the lines with events must span R^3."""
    has_ev = np.bincount(obs.event_slice, minlength=obs.n_slices) > 0
    if not np.any(has_ev):
        raise DegenerateError(f"{solver}: no events; the translation needs collinearity rows")
    n = obs.slice_normal[has_ev]
    sv = np.linalg.svd(n, compute_uv=False)
    if sv.size < 3 or sv[2] <= 1e-9 * sv[0]:
        raise DegenerateError(f"{solver}: the collinearity rows give fewer than 3 independent "
                              "equations in t (each line gives one: need >= 3 lines with events whose "
                              "event planes are not all through one direction)")


def _check_common(lines: Any, obs: Any, solver: str, imag_tol: float, polish_steps: int) -> None:
    check_problem(lines, obs, solver=solver, min_lines=3, min_events_per_line=1)
    if not (imag_tol >= 0 and np.isfinite(imag_tol)):
        raise ValueError(f"{solver}: imag_tol must be finite and >= 0, found {imag_tol!r}")
    if int(polish_steps) != polish_steps or polish_steps < 0:
        raise ValueError(f"{solver}: polish_steps must be an integer >= 0, found {polish_steps!r}")


def _pose_unchecked(R: Array, t: Array) -> Pose:
    """A :class:`Pose` without re-validating ``R`` (orthonormal by construction here)."""
    p = object.__new__(Pose)
    object.__setattr__(p, "R", np.array(R, dtype=float))
    object.__setattr__(p, "t", np.array(t, dtype=float))
    return p


def _finish(lines: Lines3D, obs: Observations, res: BatchResult, refine: bool, w: float,
            return_info: bool, solver: str, extra: dict[str, Any]) -> Any:
    valid = res.valid[0]
    k = int(np.count_nonzero(valid))
    if k == 0:
        raise DegenerateError(f"{solver}: no real solution (degenerate input?)")
    Rs, ts, costs, conds = res.R[0, :k], res.t[0, :k], res.cost[0, :k], res.cond[0, :k]
    poses = [_pose_unchecked(Rs[i], ts[i]) for i in range(k)]
    if refine:
        from ._common import pose_cost

        top = min(3, k)
        refined = [refine_pose(lines, obs, p, w) for p in poses[:top]]
        rc = np.array([pose_cost(lines, obs, p, w) for p in refined])
        allp = refined + poses[top:]
        allc = np.concatenate([rc, costs[top:]])
        order = np.argsort(allc, kind="stable")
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
    d, m, n, G, C, fres, fdof = _slice_arrays(lines, obs)
    _check_rotation_geometry(d, "abs_pol")
    _check_translation_geometry(lines, obs, "abs_pol")
    res = _engine("abs_pol", d[None], m[None], n[None], G[None], w=orth_weight,
                  frames=_frames(rng), imag_tol=imag_tol, polish_steps=polish_steps,
                  C=C[None], weighted=weighted, sig2=_sigma2(fres, fdof)[None])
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
    if obs.n_slices != 3 or np.unique(obs.slice_line).size != 3:
        raise DegenerateError("abs_pol_minimal needs exactly 3 slices of 3 distinct lines; found "
                              f"{obs.n_slices} slices of {np.unique(obs.slice_line).size} lines")
    d, m, n, G, _, _, _ = _slice_arrays(lines, obs)
    _check_rotation_geometry(d, "abs_pol_minimal")
    _check_translation_geometry(lines, obs, "abs_pol_minimal")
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
    d, m, n, G, C, fres, fdof = _slice_arrays(lines, obs)
    return d[idx], m[idx], n[idx], G[idx], C[idx], _sigma2(fres[idx], fdof[idx])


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
    d, m, n, G, C, sig2 = _batch_arrays(lines, obs, slices, None, "abs_pol_batch")
    return _engine("abs_pol", d, m, n, G, w=orth_weight, frames=_frames(rng), imag_tol=imag_tol,
                   polish_steps=polish_steps, C=C, weighted=weighted, sig2=sig2)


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
