"""The compiled kernels (:mod:`eventgeom.solvers._kernels`, :mod:`eventgeom.solvers._template`)
against independent NumPy references, and compiled against their pure-Python ``py_func``.

Tolerances are stated in units of ``EPS`` (double precision machine epsilon, 2.2e-16) or relative to
a natural scale of the quantity, each with the reason next to it. Every test uses fixed seeds.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from eventgeom.geometry import so3_exp
from eventgeom.lines import Lines3D
from eventgeom.simulate import reference_scene
from eventgeom.solvers import _common, _kernels, abs_lin
from eventgeom.solvers._gen import abs_pol as gen_abs_pol
from eventgeom.solvers._gen import abs_pol_minimal as gen_abs_pol_minimal

ap = importlib.import_module("eventgeom.solvers._abs_pol")

EPS = np.finfo(float).eps


# ============================================================================ helpers
def _rotations(rng: np.random.Generator, k: int) -> np.ndarray:
    """``k`` uniformly random rotations (random unit quaternions)."""
    return Rotation.from_quat(rng.normal(size=(k, 4))).as_matrix()


def _symmetric_cases(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Random symmetric 3x3 matrices (n each) by class; ``Q diag(w) Q'`` with random rotations ``Q``."""
    def qwq(w: np.ndarray) -> np.ndarray:
        Q = _rotations(rng, n)
        A = np.einsum("nij,nj,nkj->nik", Q, w, Q)
        return 0.5 * (A + np.swapaxes(A, 1, 2))  # exactly symmetric

    G = rng.normal(size=(n, 3, 3))
    w_rank1 = np.zeros((n, 3))
    w_rank1[:, 0] = rng.uniform(-2, 2, n)
    w_rank2 = rng.normal(size=(n, 3))
    w_rank2[:, 0] = 0.0
    w_near = rng.normal(size=(n, 3))
    w_near[:, 1] = w_near[:, 0] * (1 + 1e-9)
    w_psd = rng.exponential(size=(n, 3)) * np.array([1e-8, 1.0, 1.0])  # a scatter of events on a line
    return {
        "general": G + np.swapaxes(G, 1, 2),
        "rank1": qwq(w_rank1),
        "rank2": qwq(w_rank2),
        "near_repeated": qwq(w_near),
        "psd_ill_conditioned": qwq(w_psd),
        "diagonal": np.einsum("ni,ij->nij", rng.normal(size=(n, 3)), np.eye(3)),
        "multiple_of_identity": np.einsum("n,ij->nij", rng.normal(size=n), np.eye(3)),
        "zero": np.zeros((4, 3, 3)),
    }


def _repeated(rng: np.random.Generator, n: int) -> np.ndarray:
    """Symmetric matrices with an exactly repeated eigenvalue (a double eigenvalue of ``Q diag(w) Q'``)."""
    w = rng.normal(size=(n, 3))
    w[:, 1] = w[:, 0]
    Q = _rotations(rng, n)
    A = np.einsum("nij,nj,nkj->nik", Q, w, Q)
    return 0.5 * (A + np.swapaxes(A, 1, 2))


def _eigh3_errors(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per matrix, relative to its largest |eigenvalue|: eigenvalue error against LAPACK, residual
    ``|A V - V diag(w)|``; and ``|V'V - I|``, ascending order flags."""
    out = [_kernels.eigh3(a) for a in A]
    w = np.array([o[0] for o in out])
    V = np.array([o[1] for o in out])
    w_np = np.linalg.eigvalsh(A)
    scale = np.abs(w_np).max(axis=1)
    scale = np.where(scale > 0, scale, 1.0)  # the zero matrix: absolute errors (must be exactly 0)
    e_val = np.abs(w - w_np).max(axis=1) / scale
    e_res = np.abs(A @ V - V * w[:, None, :]).max(axis=(1, 2)) / scale
    e_orth = np.abs(np.swapaxes(V, 1, 2) @ V - np.eye(3)).max(axis=(1, 2))
    ascending = np.all(np.diff(w, axis=1) >= 0, axis=1)
    return e_val, e_res, e_orth, ascending


def _scene(seed: int, n_lines: int = 8, n_events: int = 3, pixel_noise: float = 0.0, plucker: str = "unit"):
    """Window 0 of a reference scene: ``(lines, obs, pose)``."""
    sc = reference_scene(np.random.default_rng(seed), n_lines=n_lines, n_samples=1, n_events=n_events,
                         pixel_noise=pixel_noise, plucker=plucker)
    return sc.lines, sc.obs.window(0), sc.pose


def _candidates(rng: np.random.Generator, pose, n_random: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Truth, truth perturbed at three scales, and random poses: ``Rs (K, 3, 3), ts (K, 3)``."""
    Rs, ts = [pose.R], [pose.t]
    for eps in (1e-6, 1e-3, 0.1):
        Rs.append(so3_exp(eps * rng.normal(size=3)) @ pose.R)
        ts.append(pose.t + eps * rng.normal(size=3))
    Rs.extend(_rotations(rng, n_random))
    ts.extend(2.0 * rng.normal(size=(n_random, 3)))
    return np.array(Rs), np.array(ts)


def _ref_camera_lines(lines, obs, Rs, ts):
    """Per candidate and slice: ``a = R d`` and the image line ``l = R m + t x R d`` (K, S, 3)."""
    d, m = lines.d[obs.slice_line], lines.m[obs.slice_line]
    with np.errstate(invalid="ignore"):  # non-finite candidates give NaN lines, as they should
        a = np.einsum("kij,sj->ksi", Rs, d)
        l = np.einsum("kij,sj->ksi", Rs, m) + np.cross(ts[:, None, :], a)
    return a, l


def ref_pose_costs(lines, obs, Rs, ts, w):
    """``sum_e (h.l / |l_xy|)^2 + w^2 sum_s (n_s . R d_s)^2`` per candidate; non-finite -> inf."""
    a, l = _ref_camera_lines(lines, obs, Rs, ts)
    le = l[:, obs.event_slice]
    with np.errstate(all="ignore"):
        dist = np.einsum("ei,kei->ke", obs.event_bearing, le) / np.hypot(le[..., 0], le[..., 1])
        orth = np.einsum("si,ksi->ks", obs.slice_normal, a)
        c = np.sum(dist**2, axis=1) + w**2 * np.sum(orth**2, axis=1)
    return np.where(np.isfinite(c), c, np.inf)


def cost_rounding(lines, obs, Rs, ts, w, extra=None):
    """Bound on the rounding error of a computed pose cost ``c = |r|^2`` (K,).

    Each residual is a cancelling dot product: ``dist_e = h.l / |l_xy|`` with ``l = R m + t x R d``
    carries an absolute error ``delta_e ~ EPS |h| (|m| + |t||d| + |l|) / |l_xy|`` (near the truth
    ``dist`` is tiny and its relative error huge), the orthogonality residual ``~ EPS w |n||d|``.
    Then ``|c - c_exact| <= 2 |r| |delta| + |delta|^2`` (Cauchy-Schwarz), with a safety factor 10 on
    ``delta``; ``extra`` (K, n) adds further per-residual errors.
    """
    a, l = _ref_camera_lines(lines, obs, Rs, ts)
    es, h = obs.event_slice, obs.event_bearing
    m_norm = np.linalg.norm(lines.m[obs.slice_line], axis=1)
    d_norm = np.linalg.norm(lines.d[obs.slice_line], axis=1)
    t_norm = np.linalg.norm(ts, axis=1)[:, None]
    l_norm = np.linalg.norm(l, axis=-1)
    with np.errstate(all="ignore"):
        line_err = (m_norm + t_norm * d_norm + l_norm) / np.hypot(l[..., 0], l[..., 1])  # (K, S)
        delta = [10 * EPS * np.linalg.norm(h, axis=1) * line_err[:, es],
                 10 * EPS * w * np.linalg.norm(obs.slice_normal, axis=1) * d_norm * np.ones((len(Rs), 1))]
        if extra is not None:
            delta.append(extra)
        d2 = np.sum(np.concatenate(delta, axis=1) ** 2, axis=1)
        c = ref_pose_costs(lines, obs, Rs, ts, w)
        return 1e-12 * c + 2 * np.sqrt(c * d2) + d2


def ref_front_fractions(lines, obs, Rs, ts):
    """Mean over events of ``l . (h x a) > 0``; also the fraction of events too close to 0 to call."""
    a, l = _ref_camera_lines(lines, obs, Rs, ts)
    h = obs.event_bearing
    ae, le = a[:, obs.event_slice], l[:, obs.event_slice]
    hxa = np.cross(h[None], ae)
    with np.errstate(invalid="ignore"):
        v = np.einsum("kei,kei->ke", le, hxa)
        # |v| below 1e-12 of its operands' scale: its sign is rounding, either answer is right
        close = np.abs(v) <= 1e-12 * np.linalg.norm(le, axis=-1) * np.linalg.norm(hxa, axis=-1)
    return np.mean(v > 0, axis=1), np.mean(close, axis=1)


def ref_translations(lines, obs, Rs):
    """Least squares (LAPACK, SVD based) of ``((R d) x h) . t = -h . (R m)`` per candidate, and the
    condition number of its rows (K,)."""
    d, m = lines.d[obs.slice_line][obs.event_slice], lines.m[obs.slice_line][obs.event_slice]
    h = obs.event_bearing
    out, cond = np.empty((len(Rs), 3)), np.empty(len(Rs))
    for k, R in enumerate(Rs):
        A = np.cross(d @ R.T, h)
        y = -np.einsum("ei,ei->e", h, m @ R.T)
        out[k] = np.linalg.lstsq(A, y, rcond=None)[0]
        cond[k] = np.linalg.cond(A)
    return out, cond


# ============================================================================ 1. eigh3
def test_eigh3_matches_lapack_on_hard_cases():
    rng = np.random.default_rng(20260601)
    for scale in (1.0, 1e-12, 1e12):
        for name, A in _symmetric_cases(rng, 300).items():
            A = scale * A
            e_val, e_res, e_orth, asc = _eigh3_errors(A)
            # Jacobi and LAPACK are both backward stable: eigenvalues within a few ulps of the largest
            # one (measured <= 12 EPS over these classes); 1e-14 = 45 EPS leaves room for rounding
            # differences across CPUs. Exact cases (diagonal, zero) must come out exact.
            assert e_val.max() <= 1e-14, (name, scale, e_val.max() / EPS)
            assert e_res.max() <= 1e-14, (name, scale, e_res.max() / EPS)
            assert e_orth.max() <= 1e-14, (name, scale, e_orth.max() / EPS)
            assert asc.all(), (name, scale)
            if name in ("diagonal", "multiple_of_identity", "zero"):
                w = np.array([_kernels.eigh3(a)[0] for a in A])
                assert np.array_equal(w, np.sort(np.diagonal(A, axis1=1, axis2=2), axis=1))


def test_eigh3_repeated_eigenvalue_as_accurate_as_lapack():
    """Exactly repeated eigenvalues (where an off-diagonal entry stalls at rounding level unless the
    kernel zeroes it): as accurate as the other cases, ~45 ulps of the largest eigenvalue at worst."""
    A = _repeated(np.random.default_rng(5), 2000)
    e_val, e_res, e_orth, asc = _eigh3_errors(A)
    assert e_val.max() <= 1e-14 and e_res.max() <= 1e-14 and e_orth.max() <= 1e-14
    assert asc.all()
    assert np.median(e_val) <= 5 * EPS


@pytest.mark.parametrize("scale", [1e-170, 1e170])
def test_eigh3_extreme_scales(scale):
    """Entries far beyond the range where squares over- or underflow (the kernel scales first)."""
    A = _symmetric_cases(np.random.default_rng(3), 50)["general"] * scale
    e_val, e_res, e_orth, _ = _eigh3_errors(A)
    assert e_val.max() <= 1e-14 and e_orth.max() <= 1e-14


# ============================================================================ small compiled helpers
def test_solve3_matches_numpy():
    rng = np.random.default_rng(11)
    A = rng.normal(size=(500, 3, 3))
    b = rng.normal(size=(500, 3))
    x = np.array([_kernels._solve3(a, v) for a, v in zip(A, b)])
    x_np = np.linalg.solve(A, b[..., None])[..., 0]
    cond = np.linalg.cond(A)
    # Cramer's rule on a 3x3 system: forward error ~ cond(A) EPS |x| (plus the determinant's
    # rounding); 20 cond EPS covers both.
    err = np.linalg.norm(x - x_np, axis=1) / np.linalg.norm(x_np, axis=1)
    assert np.all(err <= 20 * cond * EPS)
    with np.errstate(all="ignore"):
        assert not np.all(np.isfinite(_kernels._solve3(np.zeros((3, 3)), np.ones(3))))  # singular: inf/NaN


def test_exp_left_and_cayley_R():
    rng = np.random.default_rng(12)
    for phi in np.concatenate([rng.normal(size=(200, 3)), 1e-9 * rng.normal(size=(50, 3)), np.zeros((1, 3))]):
        R0 = _rotations(rng, 1)[0]
        R = _kernels._exp_left(phi, R0)
        # Rodrigues with half angles vs scipy's quaternion route: both within a few EPS
        assert np.abs(R - Rotation.from_rotvec(phi).as_matrix() @ R0).max() <= 20 * EPS
    for s in np.concatenate([rng.normal(size=(200, 3)), 1e3 * rng.normal(size=(20, 3))]):
        R = _kernels._cayley_R(s)
        ss = s @ s
        S = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
        R_ref = ((1 - ss) * np.eye(3) + 2 * S + 2 * np.outer(s, s)) / (1 + ss)
        assert np.abs(R - R_ref).max() <= 20 * EPS
    for s in (np.array([1e200, -3e199, 2e198]), np.array([1e300, 1e300, 1e300])):  # no overflow
        R = _kernels._cayley_R(s)
        assert np.all(np.isfinite(R))
        assert np.abs(R.T @ R - np.eye(3)).max() <= 20 * EPS and np.linalg.det(R) > 0
        u = s / np.abs(s).max()
        u /= np.linalg.norm(u)  # |s| -> inf: rotation by pi about s
        assert np.abs(R - (2 * np.outer(u, u) - np.eye(3))).max() <= 20 * EPS


# ============================================================================ 2. pose cost, cheirality, t
SCENES = [dict(seed=100 + i, n_lines=nl, n_events=ne, pixel_noise=px, plucker=pl)
          for i, (nl, ne, px, pl) in enumerate([(6, 2, 0.0, "unit"), (8, 3, 0.0, "unit"), (20, 15, 0.0, "unit"),
                                                (6, 2, 1.0, "unit"), (12, 5, 1.0, "unit"), (20, 15, 1.0, "unit"),
                                                (8, 4, 0.0, "reference"), (10, 4, 1.0, "reference")])]


@pytest.mark.parametrize("cfg", SCENES, ids=lambda c: f"L{c['n_lines']}E{c['n_events']}px{c['pixel_noise']}"
                         f"{c['plucker'][0]}")
def test_pose_costs_front_translations_match_reference(cfg):
    rng = np.random.default_rng(cfg["seed"] + 1000)
    for rep in range(3):
        lines, obs, pose = _scene(cfg["seed"] + 17 * rep, cfg["n_lines"], cfg["n_events"], cfg["pixel_noise"],
                                  cfg["plucker"])
        Rs, ts = _candidates(rng, pose)
        for w in (0.0, _common.ORTH_WEIGHT, 1.0):
            c = _common.pose_costs(lines, obs, Rs, ts, w)
            c_ref = ref_pose_costs(lines, obs, Rs, ts, w)
            # same residuals in another order: within the rounding bound of the cancelling dot products
            # (cost_rounding); it is relative 1e-12 for poses far from the truth, ~1e-10 at 1e-6 from it
            tol = cost_rounding(lines, obs, Rs, ts, w)
            assert np.all(np.abs(c - c_ref) <= tol), (w, np.abs(c - c_ref) / tol)
        f = _common.front_fractions(lines, obs, Rs, ts)
        f_ref, close = ref_front_fractions(lines, obs, Rs, ts)
        assert np.all(np.abs(f - f_ref) <= close)  # exact except for events whose sign is rounding
        t = _common.translations_lsq(lines, obs, Rs)
        t_ref, cond = ref_translations(lines, obs, Rs)
        # normal equations + one refinement step vs an SVD least squares: forward errors ~ cond EPS |t|
        # + cond^2 EPS |r| / |A|; bound 100 EPS cond^2 |t| (cond of the rows 3..15 here; measured
        # <= 2.2 EPS cond^2, <= 33 EPS), and typically within ~cond EPS
        err = np.linalg.norm(t - t_ref, axis=1) / np.linalg.norm(t_ref, axis=1)
        assert np.all(err <= 100 * EPS * cond**2), (err, cond)
        assert np.median(err / cond) <= 10 * EPS
        if cfg["pixel_noise"] == 0:  # self-check of the references: the true pose fits exactly
            assert c_ref[0] <= 1e-20 and f_ref[0] == 1.0
            assert np.linalg.norm(t_ref[0] - pose.t) <= 1e-9 * np.linalg.norm(pose.t)
        else:
            assert np.all(c_ref > 1e-12)


def test_pose_costs_non_finite_and_rank_deficient():
    lines, obs, pose = _scene(7, n_lines=8, n_events=4)
    Rs = np.repeat(pose.R[None], 6, axis=0)
    ts = np.repeat(pose.t[None], 6, axis=0)
    ts[1, 0] = np.nan
    ts[2, 2] = np.inf
    ts[3] = -np.inf
    Rs[4, 0, 0] = np.nan
    c = _common.pose_costs(lines, obs, Rs, ts)
    assert c[0] <= 1e-20 and c[5] <= 1e-20
    assert np.all(c[1:5] == np.inf)
    c_ref = ref_pose_costs(lines, obs, Rs, ts, _common.ORTH_WEIGHT)
    assert np.all(c_ref[1:5] == np.inf) and np.allclose(c[[0, 5]], c_ref[[0, 5]], rtol=0, atol=1e-24)
    f = _common.front_fractions(lines, obs, Rs, ts)
    assert f[0] == 1.0 and f[1] == 0.0 and f[4] == 0.0  # NaN comparisons are False: not in front
    # empty candidate batch
    assert _common.pose_costs(lines, obs, np.zeros((0, 3, 3)), np.zeros((0, 3))).shape == (0,)
    assert _common.translations_lsq(lines, obs, np.zeros((0, 3, 3))).shape == (0, 3)
    # one or two lines: the translation rows have rank 1 / 2 -> NaN, and a NaN t costs inf
    for k in (1, 2):
        sub = obs.subset(obs.lines_used[:k])
        t = _common.translations_lsq(lines, sub, Rs[:1])
        assert np.all(np.isnan(t))
        assert _common.pose_costs(lines, sub, Rs[:1], t)[0] == np.inf
    # three lines determine t: finite again
    sub = obs.subset(obs.lines_used[:3])
    t = _common.translations_lsq(lines, sub, Rs[:1])
    assert np.linalg.norm(t[0] - pose.t) <= 1e-9 * np.linalg.norm(pose.t)


# ============================================================================ 3. abs_lin
def _kernel_args(lines, obs, normalize, w=_common.ORTH_WEIGHT):
    """The arguments :func:`eventgeom.solvers.abs_lin` passes to ``abs_lin_solve``."""
    return (lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice, obs.event_bearing,
            obs.lines_used, bool(normalize), float(w) ** 2)


@pytest.mark.parametrize("normalize", [True, False])
def test_abs_lin_noise_free_recovery(normalize):
    rng = np.random.default_rng(31)
    err_R, err_t = [], []
    for i in range(60):
        lines, obs, pose = _scene(3000 + i, int(rng.integers(6, 16)), int(rng.integers(2, 5)))
        p = abs_lin(lines, obs, refine=False, normalize=normalize)[0]
        err_R.append(np.abs(p.R - pose.R).max())
        err_t.append(np.linalg.norm(p.t - pose.t) / np.linalg.norm(pose.t))
    # exact data: the null vector is exact to rounding times the condition of M (<~1e4 here; measured
    # <= 4e-14 in R, <= 3e-13 relative in t, for both frames)
    assert max(err_R) <= 1e-9 and max(err_t) <= 1e-9, (max(err_R), max(err_t))


def _match_pair(Ra: np.ndarray, Rb: np.ndarray) -> list[int]:
    """Order of ``Rb``'s two candidates that matches ``Ra``'s (the twisted pair comes from the SVD of
    an E with a double singular value, whose order is not defined by the math)."""
    same = np.abs(Ra - Rb).max()
    swap = np.abs(Ra - Rb[::-1]).max()
    return [0, 1] if same <= swap else [1, 0]


@pytest.mark.parametrize("normalize", [True, False])
def test_abs_lin_kernel_matches_py_func(normalize):
    for seed, nl, ne, px in [(41, 6, 2, 0.0), (42, 9, 3, 1.0), (43, 20, 15, 1.0), (44, 12, 4, 0.0)]:
        lines, obs, _ = _scene(seed, nl, ne, px)
        args = _kernel_args(lines, obs, normalize)
        st, Rs, ts, costs, front, sv = _kernels.abs_lin_solve(*args)
        st_p, Rs_p, ts_p, costs_p, front_p, sv_p = _kernels.abs_lin_solve.py_func(*args)
        assert st == st_p == _kernels.OK
        o = _match_pair(Rs, Rs_p)
        # same algorithm, LAPACK through numba vs numpy: agreement to rounding amplified by the
        # conditioning of M (sv[0] / sv[16] <= 6e3 here): 1e-10 absolute on unit-scale R, relative on t
        # (measured: usually bit identical)
        assert np.abs(Rs - Rs_p[o]).max() <= 1e-10
        assert np.abs(ts - ts_p[o]).max() <= 1e-10 * np.abs(ts).max()
        assert np.all(np.abs(costs - costs_p[o]) <= 1e-8 * costs + 1e-24)
        assert np.array_equal(front, front_p[o])
        assert np.abs(sv - sv_p).max() <= 1e-12 * sv[0]


def test_abs_lin_kernel_concurrent_lines():
    """Lines through one point: CONCURRENT, compiled and Python alike."""
    lines, obs, _ = _scene(45, 8, 3)
    p = np.array([0.3, -1.0, 4.0])
    conc = Lines3D(lines.d, np.cross(p, lines.d))
    args = _kernel_args(conc, obs, True)
    assert _kernels.abs_lin_solve(*args)[0] == _kernels.CONCURRENT
    assert _kernels.abs_lin_solve.py_func(*args)[0] == _kernels.CONCURRENT


# ============================================================================ 4. abs_pol kernels
def _pol_instances(seeds, n_lines, pixel_noise):
    """``[d, m, n, G, W]`` (B, S, ...) of one scene per seed (all its slices, in order), the event-noise
    estimates ``sig2`` (B,) as ``abs_pol`` computes them, and the scenes."""
    scenes = [_scene(s, n_lines, 4, pixel_noise) for s in seeds]
    per = [ap._slice_arrays(lines, obs) for lines, obs, _ in scenes]
    sig2 = np.array([ap._sigma2(p[5], p[6]) for p in per])
    return [np.stack([p[i] for p in per]) for i in range(5)], sig2, scenes


def _check_pol_candidate(lines, obs, R, t, cost, G):
    """One ``pol_candidates`` candidate against the references: its ``t`` is the least squares of
    the explicit event rows, its cost the pose cost (both to their rounding bounds)."""
    t_ref, cond = ref_translations(lines, obs, R[None])
    # rounding of a least-squares solve (100 EPS cond^2, see above) plus the kernel's Tikhonov term
    # 1e-14 x the largest eigenvalue of the normal matrix (shifts t by <= 1e-14 cond^2 relative)
    assert np.linalg.norm(t - t_ref[0]) <= (100 * EPS + 1e-14) * cond[0] ** 2 * np.linalg.norm(t_ref[0])
    # the scatter form |G_s l_s|^2 of sum_e (h_e . l_s)^2: G_s's row of the (rounding-level) smallest
    # eigenvalue lam_0 ~ EPS lam_max has norm sqrt(EPS lam_max) and lies along l_s, so the residual
    # |G_s l_s| carries an extra error ~ sqrt(EPS lam_max) |l_s| / |l_xy| (a cost floor ~EPS lam_max
    # where the per-event sum reaches EPS^2), plus EPS sqrt(lam_max) (|b| + |a||t|) / |l_xy|
    a, l = _ref_camera_lines(lines, obs, R[None], t[None])
    lam = np.linalg.eigvalsh(np.swapaxes(G, 1, 2) @ G)[:, -1]
    lxy = np.hypot(l[0, :, 0], l[0, :, 1])
    b_norm = np.linalg.norm(l[0] - np.cross(t, a[0]), axis=1)
    extra = (np.sqrt(10 * EPS * lam) * np.linalg.norm(l[0], axis=1)
             + 10 * EPS * np.sqrt(lam) * (b_norm + np.linalg.norm(a[0], axis=1) * np.linalg.norm(t))) / lxy
    tol = cost_rounding(lines, obs, R[None], t[None], ap.ORTH_WEIGHT, extra[None])
    c_ref = ref_pose_costs(lines, obs, R[None], t[None], ap.ORTH_WEIGHT)
    assert abs(cost - c_ref[0]) <= tol[0], (cost, c_ref, tol)
    return c_ref[0]


@pytest.mark.parametrize("pixel_noise", [0.0, 1.0])
def test_pol_slice_arrays_py_func_and_scatter_roots(pixel_noise):
    for seed, nl, ne in [(51, 6, 2), (52, 8, 4), (53, 20, 15)]:
        lines, obs, _ = _scene(seed, nl, ne, pixel_noise)
        S = obs.n_slices
        # all slices in order, and a batch that uses some slices in another order (pos = -1: skip)
        pos_all = np.arange(S)
        pos_sub = np.full(S, -1)
        pos_sub[[3, 0, 5]] = [0, 1, 2]
        for pos in (pos_all, pos_sub):
            args = (lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice, obs.event_bearing,
                    pos, True)
            out = _kernels.pol_slice_arrays(*args)
            out_p = _kernels.pol_slice_arrays.py_func(*args)
            for a, b in zip(out, out_p):  # same arithmetic (eigh3 is compiled in both): bit identical
                np.testing.assert_array_equal(a, b)
            d, m, n, G, W, resid, dof, sv_d, sv_n = out
            used = np.flatnonzero(pos >= 0)[np.argsort(pos[pos >= 0])]  # input slice of each output row
            np.testing.assert_array_equal(d, lines.d[obs.slice_line[used]])
            np.testing.assert_array_equal(m, lines.m[obs.slice_line[used]])
            np.testing.assert_array_equal(n, obs.slice_normal[used])
            for r, s in enumerate(used):
                h = obs.event_bearing[obs.event_slice == s]
                H = h.T @ h
                w, U = np.linalg.eigh(H)
                # G_s' G_s = H_s: eigh3's residual (a few EPS |H|) plus the clipping of a rounding-level
                # negative eigenvalue (measured <= 6.4 EPS); bound 64 EPS |H|
                assert np.abs(G[r].T @ G[r] - H).max() <= 64 * EPS * np.abs(H).max()
                C = (U[:, 1:] / w[1:]) @ U[:, 1:].T  # in-plane inverse scatter, top-2 eigenvectors
                # C ~ u_2 u_2' / lambda_2 is as accurate as lambda_2 and u_2, ~EPS lambda_3 / lambda_2
                # relative (backward-stable eigensolvers; measured <= 1.8 EPS lambda_3 / lambda_2, which
                # reaches 2e5 for two close events: 6e-11 at worst, ~1e-14 typically); bound: 20 EPS
                # lambda_3 / lambda_2, and never more than 1e-10
                tol = min(20 * EPS * (w[2] / w[1]), 1e-10)
                assert np.abs(W[r] @ W[r].T - C).max() <= tol * np.abs(C).max()
                assert np.isclose(resid[r], np.sum((h @ n[r]) ** 2), rtol=1e-10, atol=1e-14 * np.abs(H).max())
                assert dof[r] == h.shape[0] - 2
            np.testing.assert_allclose(sv_d, np.linalg.svd(d, compute_uv=False), rtol=1e-12)
            np.testing.assert_allclose(sv_n, np.linalg.svd(n, compute_uv=False), rtol=1e-12)


def _pol_candidates_both(core_name, d, m, n, G, W, frames, polish_steps, weighted, real_only=True, sig2=None,
                         implausible=False):
    """``pol_candidates`` compiled and as Python, with the arguments ``abs_pol._engine`` passes
    (``real_only``: the nearly real roots only, NaN for the others, as ``_engine`` does; else all
    complex roots; ``sig2``: verify the best candidate against that event noise, else not;
    ``implausible``: the caller expects that verification to fail for every instance)."""
    s = ap._roots(ap._core(core_name), n, d, frames, *((ap.IMAG_TOL, 3) if real_only else ()))
    verify = np.full(len(d), -1.0) if sig2 is None else np.maximum(sig2, ap.SIGMA2_FLOOR)
    large = ap.LARGE_ROOT_POLISHED if polish_steps > 0 else ap.LARGE_ROOT
    args = (s, frames, d, m, n, G, W, ap.ORTH_WEIGHT**2, ap.IMAG_TOL, 3, polish_steps, weighted, ap.DEDUP_TOL,
            large, verify, ap.CHI2_REDO, *ap._mirror_axes(d))
    out = _kernels.pol_candidates(*args)
    # second pass wanted: a root larger than ``large`` (complex modulus) or at infinity, or no root
    # at all (verification aside: the chi^2 of these instances' true rotations is ~1, far below 1000)
    with np.errstate(invalid="ignore"):
        mag = np.sqrt(np.sum(s.real**2 + s.imag**2, axis=-1))
    redo = (np.any(np.isinf(mag) | (mag > large), axis=(1, 2)) | np.all(np.isnan(mag), axis=(1, 2))
            | implausible)
    np.testing.assert_array_equal(out[-1], redo)
    return out, _kernels.pol_candidates.py_func(*args)


@pytest.mark.parametrize("pixel_noise", [0.0, 1.0])
def test_pol_candidates_py_func_abs_pol(pixel_noise):
    frames = ap._frames(None)
    (d, m, n, G, W), sig2, scenes = _pol_instances(range(60, 64), 6, pixel_noise)
    for F, steps, weighted, real_only, verify in ((1, 2, True, True, True), (4, 2, True, False, True),
                                                  (4, 0, False, True, False), (1, 3, False, False, True)):
        out, out_p = _pol_candidates_both("abs_pol", d, m, n, G, W, frames[:F], steps, weighted, real_only,
                                          sig2 if verify else None)
        for a, b in zip(out, out_p):  # only loops and sorts differ; all arithmetic is compiled in both
            np.testing.assert_array_equal(a, b)
        R, t, cost, valid, cond, n_real, redo = out
        assert valid[:, 0].all() and np.all(n_real >= 1)
        with np.errstate(invalid="ignore"):  # inf - inf past the valid ones
            assert np.all(np.diff(cost, axis=1)[valid[:, 1:]] >= 0)  # best first
        assert np.all(cost[~valid] == np.inf)
        for b, (lines, obs, pose) in enumerate(scenes):
            for k in np.flatnonzero(valid[b])[:4]:
                _check_pol_candidate(lines, obs, R[b, k], t[b, k], cost[b, k], G[b])
            if pixel_noise == 0 and steps > 0:  # noise free: the best candidate is the truth
                assert np.abs(R[b, 0] - pose.R).max() <= 1e-9
    if pixel_noise > 0:  # 1 px residuals against a claimed noise at the floor (~1e-7 px): chi^2 >> 1000, redo
        _pol_candidates_both("abs_pol", d, m, n, G, W, frames[:1], 2, True, True, np.full(len(d), 1e-26),
                             implausible=True)


def test_pol_candidates_py_func_minimal_and_truth():
    frames = ap._frames(None)
    rows = []
    for seed in range(70, 76):
        lines, obs, pose = _scene(seed, 5, 3)
        pos = np.full(obs.n_slices, -1)
        pos[[0, 2, 4]] = [0, 1, 2]
        rows.append((ap._slice_arrays(lines, obs, pos)[:5], lines, obs.select([0, 2, 4]), pose))
    d, m, n, G, W = (np.stack([r[0][i] for r in rows]) for i in range(5))
    for real_only in (False, True):
        out, out_p = _pol_candidates_both("abs_pol_minimal", d, m, n, G, W, frames, 2, False, real_only)
        for a, b in zip(out, out_p):
            np.testing.assert_array_equal(a, b)
    R, t, cost, valid = out[:4]
    for b, (_, lines, obs, pose) in enumerate(rows):  # noise free: the true pose is one of the candidates
        for k in np.flatnonzero(valid[b]):
            _check_pol_candidate(lines, obs, R[b, k], t[b, k], cost[b, k], G[b])
        err = [np.abs(R[b, k] - pose.R).max() for k in np.flatnonzero(valid[b])]
        k = int(np.argmin(err))
        assert err[k] <= 1e-9 and np.linalg.norm(t[b, k] - pose.t) <= 1e-9 * np.linalg.norm(pose.t)


# ============================================================================ 5. template runtime
CORES = {"abs_pol": (gen_abs_pol, 5), "abs_pol_minimal": (gen_abs_pol_minimal, 3)}


def _template_data(core, S, rng, B):
    n = rng.normal(size=(B, S, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    dd = rng.normal(size=(B, S, 3))
    dd /= np.linalg.norm(dd, axis=-1, keepdims=True)
    return core.pack(n, dd)


def _ref_action_matrix(T, c):
    """The documented construction, in NumPy: ``C0.ravel()[c0_idx] = c[c0_src]`` (likewise C1),
    ``X = C0^-1 C1``, unit rows ``M[unit_rows, unit_cols] = 1`` and ``M[red_rows] = -X[red_x]``."""
    out, conds = [], []
    for cb in c:
        C0 = np.zeros(T.rows * T.c0_cols)
        C0[T.c0_idx] = cb[T.c0_src]
        C1 = np.zeros(T.rows * T.n_solutions)
        C1[T.c1_idx] = cb[T.c1_src]
        C0 = C0.reshape(T.rows, T.c0_cols)
        X = np.linalg.solve(C0, C1.reshape(T.rows, T.n_solutions))
        M = np.zeros((T.n_solutions, T.n_solutions))
        M[T.unit_rows, T.unit_cols] = 1.0
        M[T.red_rows] = -X[T.red_x]
        out.append(M)
        conds.append(np.linalg.cond(C0))
    return np.array(out), np.array(conds)


@pytest.mark.parametrize("name", list(CORES))
def test_template_action_matrix_matches_numpy(name):
    core, S = CORES[name]
    T = core._TEMPLATE
    N = T.n_solutions
    # every action-matrix row is either a unit row or a reducible one
    assert sorted(np.concatenate([T.unit_rows, T.red_rows]).tolist()) == list(range(N))
    rng = np.random.default_rng(81)
    c = np.ascontiguousarray(core.coefficients(_template_data(core, S, rng, 200)))
    M = T.action_matrix(c)
    M_ref, cond = _ref_action_matrix(T, c)
    C0, C1 = T.matrices(c)
    assert np.array_equal(C0.reshape(len(c), -1)[:, T.c0_idx], c[:, T.c0_src])
    # both are LU with partial pivoting of the same C0 (cond(C0) 1e2..1e8 here): they differ by
    # ~cond(C0) EPS |M| at most (measured <= 0.07 cond EPS, <= 3e-13 relative), often not at all
    err = np.abs(M - M_ref).max(axis=(1, 2)) / np.abs(M_ref).max(axis=(1, 2))
    assert np.all(err <= 1e-10), err.max()
    assert np.all(err <= 10 * EPS * cond)
    # the unit rows are exact
    assert np.all(M[:, T.unit_rows, T.unit_cols] == 1.0)
    mask = np.ones((N, N), bool)
    mask[T.unit_rows, T.unit_cols] = False
    assert np.all(M[:, T.unit_rows][:, mask[T.unit_rows]] == 0.0)


@pytest.mark.parametrize("name", list(CORES))
def test_template_singular_instance_gives_nan(name):
    core, S = CORES[name]
    T = core._TEMPLATE
    good = _template_data(core, S, np.random.default_rng(82), 2)
    data = np.concatenate([good[:1], np.zeros((1, T.n_data)), good[1:]])
    c = np.ascontiguousarray(core.coefficients(data))
    M = T.action_matrix(c)  # must not raise
    assert np.all(np.isnan(M[1]))
    assert np.all(np.isfinite(M[[0, 2]]))
    np.testing.assert_array_equal(M[[0, 2]], T.action_matrix(np.ascontiguousarray(c[[0, 2]])))
    with np.errstate(all="ignore"):
        x = core.solve(data)
    assert np.all(np.isnan(x[1])) and np.all(np.isfinite(x[[0, 2]]))


@pytest.mark.parametrize("name", list(CORES))
def test_template_newton_lowers_residual_of_real_roots(name):
    core, S = CORES[name]
    T = core._TEMPLATE
    rng = np.random.default_rng(83)
    data = _template_data(core, S, rng, 100)
    c = np.ascontiguousarray(core.coefficients(data))
    x = core.solve(data)
    real = np.all(x.imag == 0, axis=-1) & np.all(np.isfinite(x), axis=-1)
    assert real.sum() >= 100 and (~real).sum() >= 100  # both kinds present
    xp = x.copy()
    xp[real] += 1e-4 * (1 + np.abs(x[real].real)) * rng.normal(size=(int(real.sum()), 3))
    xp_before = xp.copy()
    y = T.newton(c, xp, 4)
    np.testing.assert_array_equal(xp, xp_before)  # a new array; the input untouched
    np.testing.assert_array_equal(y[~real], xp[~real])  # complex (and NaN) roots unchanged, bit for bit
    assert np.all(y[real].imag == 0)

    def resid(z):
        return np.linalg.norm(core.evaluate(data, z), axis=-1)

    r0, r1 = resid(xp)[real], resid(y)[real]
    # guarded: a step is kept only if it lowers |F| (in the kernel's arithmetic; NumPy's evaluation
    # of |F| may differ by rounding of the terms, ~1e-13 of the coefficient scale here)
    scale = np.abs(c).max(axis=1)[:, None].repeat(x.shape[1], axis=1)[real]
    assert np.all(r1 <= r0 + 1e-13 * scale)
    # Newton converges quadratically from 1e-4: most roots end at rounding level
    assert np.median(r1 / r0) <= 1e-6
    np.testing.assert_array_equal(T.newton(c, xp, 0), xp)  # zero steps: a copy


@pytest.mark.parametrize("name", list(CORES))
def test_template_solve_real_only_matches_full_solve(name):
    """``solve(data, real_tol)`` (eigenvalues + inverse iteration) against ``solve(data)`` (all
    eigenvectors): the same real roots; the selection rule as documented."""
    core, S = CORES[name]
    T = core._TEMPLATE
    data = _template_data(core, S, np.random.default_rng(84), 200)
    x_all, x_real = core.solve(data), core.solve(data, 1e-6)
    M = T.action_matrix(np.ascontiguousarray(core.coefficients(data)))
    checked = 0
    for b in range(len(data)):
        lam = np.linalg.eigvals(M[b])
        n_sel = int(np.sum(np.abs(lam.imag) <= 1e-6 * (1 + np.abs(lam))))
        got = np.all(np.isfinite(x_real[b]), axis=1)
        assert np.all(np.isnan(x_real[b][~got]))  # the others are NaN
        assert np.all(x_real[b][got].imag == 0)
        assert got.sum() == (n_sel if n_sel else 3)  # else the n_fallback = 3 most nearly real
        exact = np.all(x_all[b].imag == 0, axis=1) & np.all(np.isfinite(x_all[b]), axis=1)
        if n_sel == 0 or exact.sum() != n_sel:
            continue
        ra, rr = x_all[b][exact].real, x_real[b][got].real
        if np.linalg.norm(core.evaluate(data[b], ra), axis=-1).max() > 1e-10:
            continue  # an ill-conditioned instance (~6 % of random minimal ones): both are inaccurate
        # inverse iteration vs dgeev's eigenvector, on an instance the full solve gets to |F| <= 1e-10:
        # the same roots (measured <= 3e-11 relative); 1e-9 relative
        dist = np.abs(ra[:, None] - rr[None]).max(axis=-1) / (1 + np.abs(rr).max(axis=-1))
        assert np.all(dist.min(axis=0) <= 1e-9) and np.all(dist.min(axis=1) <= 1e-9)
        checked += 1
    assert checked >= 150


def test_eig_real_and_null_vector():
    rng = np.random.default_rng(85)
    for n in (3, 8, 27):
        work = np.empty(_kernels.eig_work_size(n))
        for _ in range(20):
            A = rng.normal(size=(n, n))
            w, V, info = _kernels.eig_real(A, True, work)
            w0, V0, info0 = _kernels.eig_real(A, False, work)
            assert info == 0 and info0 == 0 and V0.shape == (0, 0)
            scale = np.abs(A).max()
            # the same LAPACK dgeev as numpy.linalg.eig: eigenvalues as numpy's to rounding (Gaussian
            # matrices have well-conditioned eigenvalues), residual of a backward-stable solver
            # ~n EPS |A| (measured <= 22 EPS at n = 27): bound 4 n EPS |A|; unit columns
            np.testing.assert_allclose(np.sort_complex(w), np.sort_complex(np.linalg.eigvals(A)), rtol=0,
                                       atol=1e-12 * scale)
            np.testing.assert_allclose(np.sort_complex(w0), np.sort_complex(w), rtol=0, atol=1e-12 * scale)
            assert np.abs(A @ V - V * w).max() <= 4 * n * EPS * scale
            assert np.abs(np.linalg.norm(V, axis=0) - 1).max() <= 10 * EPS
            # inverse iteration at a real eigenvalue: a unit null vector of A - lambda I to rounding
            for lam in w[w.imag == 0].real[:2]:
                B = A - lam * np.eye(n)
                v = _kernels.null_vector(B)
                assert abs(np.linalg.norm(v) - 1) <= 10 * EPS
                assert np.linalg.norm(B @ v) <= 4 * n * EPS * np.linalg.norm(B)


def test_import_does_not_load_numba():
    """docs/architecture.md: numpy/scipy only at import time; the compiled kernels load on the first solve."""
    import subprocess
    import sys

    code = ("import sys, eventgeom, eventgeom.solvers, eventgeom.experiments, eventgeom.cli; "
            "assert 'numba' not in sys.modules, 'numba imported'; "
            "import numpy as np; from eventgeom.simulate import reference_scene; "
            "sc = reference_scene(np.random.default_rng(0)); "
            "eventgeom.solvers.abs_lin(sc.lines, sc.obs.window(0)); "
            "assert 'numba' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_kernels_cached_after_a_solve():
    """numba writes its cache beside the sources on the first compilation; the demo's first-run
    message relies on finding it (and must not import numba to look)."""
    from eventgeom.simulate import reference_scene
    from eventgeom.solvers import abs_lin, kernels_cached

    sc = reference_scene(np.random.default_rng(0))
    abs_lin(sc.lines, sc.obs.window(0))
    assert kernels_cached() is True


def test_pose_residuals_jacobian_matches_numpy_and_finite_differences():
    """The compiled residuals of refine_pose (also behind _common.pose_residuals) equal an
    independent NumPy evaluation (1e-15 abs, normalised coordinates), and the analytic Jacobian
    matches central differences (step 1e-6: truncation ~1e-12, rounding ~1e-10 relative to the
    largest entry); pose_condition's Jacobian is the same one at phi = 0."""
    from eventgeom.geometry import so3_exp
    from eventgeom.simulate import reference_scene

    rng = np.random.default_rng(31)
    for i in range(8):
        sc = reference_scene(rng, n_lines=int(rng.integers(6, 20)), n_events=5, pixel_noise=1.0)
        o, L = sc.obs.window(0), sc.lines
        R0 = np.ascontiguousarray(sc.pose.R)
        x = np.concatenate([rng.normal(scale=[0.02, 0.3][i % 2], size=3), sc.pose.t + rng.normal(scale=0.05, size=3)])
        args = (L.d, L.m, o.slice_line, o.slice_normal, o.event_slice, o.event_bearing, R0)
        r, J, R = _kernels.pose_residuals_jacobian(*args, x, 0.1)
        np.testing.assert_allclose(R, so3_exp(x[:3]) @ R0, atol=1e-15)
        a = L.d[o.slice_line] @ R.T
        lines_c = (L.m[o.slice_line] @ R.T + np.cross(x[3:], a))[o.event_slice]
        dist = np.sum(o.event_bearing * lines_c, axis=1) / np.hypot(lines_c[:, 0], lines_c[:, 1])
        ref = np.concatenate([dist, 0.1 * np.sum(o.slice_normal * a, axis=1)])
        np.testing.assert_allclose(r, ref, atol=1e-15)
        np.testing.assert_allclose(_common.pose_residuals(L, o, R, x[3:], 0.1), ref, atol=1e-15)
        Jn = np.empty_like(J)
        for k in range(6):
            dx = np.zeros(6)
            dx[k] = 1e-6
            Jn[:, k] = (_kernels.pose_residuals_jacobian(*args, x + dx, 0.1)[0]
                        - _kernels.pose_residuals_jacobian(*args, x - dx, 0.1)[0]) / 2e-6
        assert np.abs(J - Jn).max() <= 1e-8 * np.abs(J).max()


@pytest.mark.parametrize("geometric", [True, False])
def test_velocity_residuals_jacobian_matches_numpy_and_finite_differences(geometric):
    """vel_opt's compiled residuals equal an independent NumPy evaluation of the constant-velocity
    model (Q = exp([omega tau]x) by scipy's Rotation; to rounding of the terms), and the Jacobian matches
    central differences (step 1e-6; ~1e-9 relative to the largest entry)."""
    from scipy.spatial.transform import Rotation

    from eventgeom.simulate import reference_scene

    rng = np.random.default_rng(41)
    for _ in range(4):
        sc = reference_scene(rng, n_lines=8, n_samples=6, n_events=4, max_time=0.05, pixel_noise=1.0)
        o, L, pose = sc.obs, sc.lines, sc.pose
        a0 = L.d[o.slice_line] @ pose.R.T
        m0 = L.m[o.slice_line] @ pose.R.T + np.cross(pose.t, a0)
        x = np.concatenate([sc.velocity.omega * 3 + rng.normal(scale=0.1, size=3), sc.velocity.v])
        args = (a0, m0, o.event_slice, o.event_bearing, o.event_time)
        r, J = _kernels.velocity_residuals_jacobian(*args, x, geometric)
        tau = o.event_time
        Q = Rotation.from_rotvec(x[:3][None] * tau[:, None]).as_matrix()
        Qa = np.einsum("eij,ej->ei", Q, a0[o.event_slice])
        Qm = np.einsum("eij,ej->ei", Q, m0[o.event_slice])
        l = Qm + tau[:, None] * np.cross(x[3:], Qa)
        ref = np.sum(o.event_bearing * l, axis=1)
        if geometric:
            ref = ref / np.hypot(l[:, 0], l[:, 1])
        # h . l cancels (|h . l| << |h| |l|): compare to rounding of the terms, ~10 eps |h| |l|
        scale = np.abs(o.event_bearing).sum(1) * np.abs(l).max(1)
        if geometric:
            scale = scale / np.hypot(l[:, 0], l[:, 1])
        assert np.all(np.abs(r - ref) <= 1e-14 * scale)
        Jn = np.empty_like(J)
        for k in range(6):
            dx = np.zeros(6)
            dx[k] = 1e-6
            Jn[:, k] = (_kernels.velocity_residuals_jacobian(*args, x + dx, geometric)[0]
                        - _kernels.velocity_residuals_jacobian(*args, x - dx, geometric)[0]) / 2e-6
        assert np.abs(J - Jn).max() <= 1e-8 * np.abs(J).max()
