"""Stage 10: numerical check of the generated solver (log10 residual histograms)."""

from __future__ import annotations

import time

import numpy as np
import sympy as sp

from .loader import load_module
from .result import GeneratorResult

__all__ = ["residuals", "check", "histogram_text"]


def residuals(res: GeneratorResult, solve, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Residuals of ``solve`` on ``n`` random noise-free instances of the problem.

    Returns
    -------
    dict with
        ``"true"`` (n,) : log10 of ``min_j |x_j - x_true| / max(1, |x_true|)``;
        ``"equations"`` (n * N_SOLUTIONS,) : log10 of the relative equation residual of every
        finite root, ``max_i |f_i(x)| / sum |terms of f_i(x)|``.
    """
    prob = res.problem
    samples = [prob.sample(rng) for _ in range(n)]
    data = np.array([s[0] for s in samples])
    x_true = np.array([s[1] for s in samples])
    x = solve(data)  # (n, N, nv)
    err = np.linalg.norm(x - x_true[:, None, :], axis=-1)
    err = np.nanmin(np.where(np.isfinite(err), err, np.inf), axis=1)
    err = err / np.maximum(1.0, np.linalg.norm(x_true, axis=1))
    rel = np.zeros(x.shape[:2])
    for sym in res.sym_coeffs:
        monos = sorted(sym)
        f = sp.lambdify([prob.data], [sym[m] for m in monos], "numpy")
        c = np.array([np.broadcast_to(v, (n,)) for v in f(data.T)]).T  # (n, T)
        E = np.array(monos)  # (T, nv)
        mv = np.prod(x[:, :, None, :] ** E[None, None], axis=-1)  # (n, N, T)
        terms = c[:, None, :] * mv
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.abs(terms.sum(-1)) / np.abs(terms).sum(-1)
        rel = np.maximum(rel, r)
    rel = rel[np.isfinite(rel)]
    with np.errstate(divide="ignore"):
        return {"true": np.log10(np.maximum(err, 1e-300)),
                "equations": np.log10(np.maximum(rel, 1e-300))}


def histogram_text(values: np.ndarray, lo: int = -16, hi: int = 0, width: int = 50) -> str:
    """A text histogram of log10 values in unit bins ``[lo, hi]`` (clipped)."""
    v = np.clip(values[np.isfinite(values)], lo, hi - 1e-9)
    counts, edges = np.histogram(v, bins=np.arange(lo, hi + 1))
    top = max(1, counts.max())
    return "\n".join(f"  [{int(a):4d},{int(b):4d}) {c:7d} {'#' * int(round(width * c / top))}"
                     for a, b, c in zip(edges[:-1], edges[1:], counts))


def check(res: GeneratorResult) -> GeneratorResult:
    """Import the generated code, run it on ``options.n_check`` instances, summarise the residuals."""
    t0 = time.perf_counter()
    mod = load_module(res.code, res.problem.name)
    rng = np.random.default_rng(res.options.check_seed)
    res.residuals = residuals(res, mod.solve, res.options.n_check, rng)
    t, e = res.residuals["true"], res.residuals["equations"]
    nrows, nc0, nb = res.template_shape
    lines = [
        f"{res.problem.name}: {res.n_solutions} solutions, template {nrows} x {nc0} + {nrows} x {nb} "
        f"(from {res.initial_shape[0]} x {res.initial_shape[1]}, degree {res.degree}), "
        f"action {res.problem.unknowns[res.action]}",
        f"  true-solution error over {len(t)} instances: median log10 {np.median(t):.2f}, "
        f"90% {np.percentile(t, 90):.2f}, 99% {np.percentile(t, 99):.2f}, "
        f"> 1e-6: {100 * np.mean(t > -6):.2f} %",
        histogram_text(t),
        f"  equation residual of all roots: median log10 {np.median(e):.2f}, "
        f"90% {np.percentile(e, 90):.2f}",
        histogram_text(e),
        "  timings [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in res.timings.items()),
    ]
    res.summary = "\n".join(lines)
    res.timings["check"] = time.perf_counter() - t0
    return res
