"""The symbolic derivations (derivations/constraints/) and the numeric constraint matrices of
eventgeom.constraints agree.

* every symbolic identity reduces to zero on fully symbolic parameters (Cayley and quaternion
  rotations, generic matrices where the identity holds for any matrix);
* negative controls: the reduction does report non-identities (so a pass means something);
* the numeric rows/residuals of :mod:`eventgeom.constraints` equal the lambdified symbolic ones on
  random scenes, and the rows satisfy their equations at the ground truth.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from derivations import constraints as C
from eventgeom import Observations, Velocity
from eventgeom import constraints as nc
from eventgeom.geometry import skew, so3_exp
from eventgeom.simulate import Scene, async_scene, reference_scene

# ----------------------------------------------------------------------------- symbolic identities
CASES = [(name, kind) for name, (_, kinds) in C.CHECKS.items() for kind in kinds]


@pytest.mark.parametrize(("name", "kind"), CASES, ids=[f"{n}-{k}" for n, k in CASES])
def test_identity_reduces_to_zero(name: str, kind: str) -> None:
    res = C.CHECKS[name][0](kind)
    assert res.name == name and res.rotation == kind
    assert res.residual.shape[0] >= 1
    assert res.passed, f"{name} ({kind}) leaves {[e for e in res.residual if e != 0][:1]}"


@pytest.mark.parametrize("name", ["line_to_camera", "orthogonality", "collinearity_velocity"])
def test_orthogonality_of_R_is_needed(name: str) -> None:
    # With a generic (non-orthonormal) matrix these identities are false: the checks can fail, and
    # the rotation parametrisations are what make them pass.  (collinearity_velocity's Q.)
    assert not C.CHECKS[name][0]("matrix").passed


def test_reduction_detects_wrong_identities() -> None:
    R = C.symbolic_rotation("cayley", "s")
    t, p, d = C.vec3("t"), C.vec3("p"), C.vec3("d")
    _, m_c = C.line_to_camera(R, t, d, C.cross(p, d))
    wrong = R * C.cross(p, d) - C.cross(t, R * d)  # sign of the [t]x term flipped
    assert not C.is_zero(wrong - m_c)
    # a rotation scaled by (1 + s's) is not a rotation: R~'R~ != I
    Rt, c = C.rotation("cayley")
    assert not C.is_zero(Rt.T * Rt - sp.eye(3))
    assert C.is_zero(Rt.T * Rt - c**2 * sp.eye(3))
    # transcendental path: sin^2 + cos^2 - 1 is not reduced by expansion alone -> reported non-zero
    x = sp.Symbol("x")
    assert not C.is_zero(sp.sin(x) + sp.cos(x))


def test_vec_and_kron_match_numpy() -> None:
    rng = np.random.default_rng(3)
    M = rng.normal(size=(3, 3))
    a, b = rng.normal(size=3), rng.normal(size=3)
    Ms = sp.Matrix(M)
    assert np.allclose(np.array(C.vec(Ms), float).ravel(), M.ravel(order="F"), atol=0)
    assert np.allclose(np.array(C.kron(sp.Matrix(a), sp.Matrix(b)), float).ravel(), np.kron(a, b), atol=1e-15)


def test_lambdify_batched_shapes_and_errors() -> None:
    n, d = C.vec3("n"), C.vec3("d")
    f = C.lambdify_batched([n, d], [C.dot(n, d), sp.Integer(2)])
    rng = np.random.default_rng(4)
    N = rng.normal(size=(5, 3))
    out = f(N, np.array([1.0, 0.0, 0.0]))  # second argument shared
    assert out.shape == (5, 2)
    assert np.allclose(out[:, 0], N[:, 0]) and np.all(out[:, 1] == 2)
    with pytest.raises(ValueError, match="arrays"):
        f(N)
    with pytest.raises(ValueError, match=r"arrays\[1\]"):
        f(N, np.zeros((4, 3)))


# ------------------------------------------------------------------------ numeric vs symbolic
def _scene(kind: str, seed: int, pixel_noise: float) -> Scene:
    rng = np.random.default_rng(seed)
    if kind == "reference":
        return reference_scene(rng, n_lines=8, n_samples=5, n_events=4, max_time=0.1, pixel_noise=pixel_noise)
    return async_scene(rng, n_lines=8, n_samples=5, n_events=4, max_time=0.1, pixel_noise=pixel_noise)


SCENES = [("reference", 11, 0.0), ("reference", 12, 1.0), ("async", 13, 0.0), ("async", 14, 1.0)]

# Both sides evaluate the same closed forms in float64 in a different order; entries are O(1..100)
# (bearings ~1, moments ~10 m), so agreement to 1e-12 relative to the largest entry is expected.
RTOL = 1e-12


def _close(a: np.ndarray, b: np.ndarray, scale: float | None = None) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    s = max(1.0, float(np.max(np.abs(b)))) if scale is None else scale
    return bool(np.max(np.abs(a - b)) <= RTOL * s)


@pytest.mark.parametrize(("kind", "seed", "noise"), SCENES)
def test_numeric_rows_equal_symbolic(kind: str, seed: int, noise: float) -> None:
    sc = _scene(kind, seed, noise)
    lines, obs, pose, vel = sc.lines, sc.obs, sc.pose, sc.velocity
    F = C.lambdified()
    d_s, m_s = lines.d[obs.slice_line], lines.m[obs.slice_line]
    es = obs.event_slice
    d_e, m_e, h = d_s[es], m_s[es], obs.event_bearing
    n = obs.slice_normal
    R, t = pose.R, pose.t
    # a perturbed pose too, so residuals are not all ~0
    rng = np.random.default_rng(seed + 100)
    Rp = so3_exp(0.05 * rng.normal(size=3)) @ R
    tp = t + 0.1 * rng.normal(size=3)

    assert _close(nc.orthogonality_rows(lines, obs), F["orthogonality_rows"](n, d_s))
    assert _close(nc.collinearity_rows(lines, obs), F["collinearity_rows"](h, m_e, d_e))
    for RR, tt in ((R, t), (Rp, tp)):
        assert _close(nc.orthogonality_residual(lines, obs, RR), F["orthogonality_residual"](n, d_s, RR)[:, 0])
        assert _close(nc.collinearity_residual(lines, obs, RR, tt),
                      F["collinearity_residual"](h, d_e, m_e, RR, tt)[:, 0])
        assert _close(nc.point_line_distance(lines, obs, RR, tt),
                      F["point_line_distance"](h, d_e, m_e, RR, tt)[:, 0])

    A, b = nc.omega_rows(lines, obs, pose)
    Ab = F["omega_rows"](n, d_s, R, obs.slice_time)
    assert _close(A, Ab[:, :3]) and _close(b, Ab[:, 3])

    A, b = nc.v_rows(lines, obs, pose, vel.omega)
    Ab = F["v_rows"](h, m_e, d_e, R, t, vel.omega, obs.event_time)
    assert _close(A, Ab[:, :3]) and _close(b, Ab[:, 3])

    L = nc.event_image_lines(lines, obs, pose, vel.omega, vel.v)
    assert _close(L, F["event_image_lines"](d_e, m_e, R, t, vel.omega, vel.v, obs.event_time))


@pytest.mark.parametrize("seed", [21, 22])
def test_rows_hold_at_ground_truth(seed: int) -> None:
    # noise-free asynchronous scene: every event generated at its own time from the exact model
    sc = async_scene(np.random.default_rng(seed), n_lines=8, n_samples=5, n_events=4, max_time=0.1)
    lines, obs, pose, vel = sc.lines, sc.obs, sc.pose, sc.velocity
    R, t = pose.R, pose.t
    x = np.concatenate([R.ravel(order="F"), (skew(t) @ R).ravel(order="F")])

    # linear forms reproduce the residuals (any R, t)
    assert _close(nc.orthogonality_rows(lines, obs) @ R.ravel(order="F"), nc.orthogonality_residual(lines, obs, R))
    assert _close(nc.collinearity_rows(lines, obs) @ x, nc.collinearity_residual(lines, obs, R, t))

    # exact velocity model: A v = b up to rounding (|b| ~ 10, so 1e-10 absolute)
    A, b = nc.v_rows(lines, obs, pose, vel.omega)
    assert np.max(np.abs(A @ vel.v - b)) < 1e-10

    # first order in omega: |A w - b| <= |n'(Q - I - tau[w]x) R0 d| <= (|w| tau)^2 / 2 (unit n, d),
    # plus the normal-fit error of events that moved during their window (their own times):
    # bound that by the residual of the exact model at the slice time.
    A, b = nc.omega_rows(lines, obs, pose)
    tau = obs.slice_time
    Q = np.stack([so3_exp(vel.omega * ti) for ti in tau])
    exact = np.einsum("si,sij,sj->s", obs.slice_normal, Q, lines.d[obs.slice_line] @ R.T)
    bound = 0.5 * (np.linalg.norm(vel.omega) * tau) ** 2 + np.abs(exact) + 1e-12
    assert np.all(np.abs(A @ vel.omega - b) <= bound)


def test_omega_rows_first_order_error_is_second_order() -> None:
    # Scene at one instant tau with exact normals: n = m_c(tau)/|m_c(tau)|. Then
    # A w - b = n'(I + tau[w]x - Q) R0 d = O(tau^2): halving tau divides it by ~4.
    sc = reference_scene(np.random.default_rng(31), n_lines=8, n_samples=1, n_events=2)
    lines, pose, vel = sc.lines, sc.pose, sc.velocity
    w = np.array([1.0, -2.0, 0.5])  # large, to see the second-order term above rounding
    errs = []
    for tau in (0.02, 0.01):
        Pt = pose.at(tau, Velocity(w, vel.v))
        l = lines.image_lines(Pt)
        n = l / np.linalg.norm(l, axis=1, keepdims=True)
        dummy = [np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]])] * len(lines)  # normals given: unused
        obs = Observations.from_slices(np.arange(len(lines)), dummy, slice_time=np.full(len(lines), tau),
                                       slice_normal=n)
        A, b = nc.omega_rows(lines, obs, pose)
        errs.append(np.max(np.abs(A @ w - b)))
        assert errs[-1] <= 0.5 * (np.linalg.norm(w) * tau) ** 2
    assert 3.0 < errs[0] / errs[1] < 5.0
