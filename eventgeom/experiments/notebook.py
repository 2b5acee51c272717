"""What the study notebooks share: cached-or-fresh sweep tables, showing and saving figures, the paper's claims.

``study = Study()`` reads :func:`~eventgeom.experiments.sweeps.fast_mode`: under ``EVENTGEOM_FAST=1`` a few
trials run into ``results/fast/``; otherwise the cache of ``python -m eventgeom sweep --out results/`` is used
when present and figures are also saved to ``docs/figures/``. :func:`paper_claims` checks the paper's
comparisons on the medians of a sweep's table.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import figures, sweeps

__all__ = ["Study", "project_root", "medians", "paper_claims"]


def project_root() -> Path:
    """The checkout that holds this package (``results/`` and ``docs/`` live there)."""
    return Path(__file__).resolve().parents[2]


class Study:
    """Where a notebook's sweep tables and figures go (see the module docstring).

    Parameters
    ----------
    fast : bool, optional
        Default :func:`~eventgeom.experiments.sweeps.fast_mode`.
    root : path, optional
        Default :func:`project_root`.
    jobs : int
        Worker processes of fresh runs.
    """

    def __init__(self, fast: bool | None = None, root: str | Path | None = None, jobs: int = 2) -> None:
        self.fast = sweeps.fast_mode() if fast is None else bool(fast)
        root = project_root() if root is None else Path(root)
        self.out = root / "results" / ("fast" if self.fast else "")
        self.docs = None if self.fast else root / "docs" / "figures"
        self.jobs = int(jobs)

    def __repr__(self) -> str:
        return f"Study({'FAST' if self.fast else 'full'}, results in {self.out})"

    def get(self, name: str) -> Any:
        """The cached table of sweep ``name`` (full runs, any trial count), or a fresh run (FAST, or no cache)."""
        if not self.fast:
            try:
                return sweeps.load_results(self.out, name)
            except FileNotFoundError:
                pass
        return sweeps.run_sweep(name, out=self.out, jobs=self.jobs, progress=False)

    def show(self, fig: Any, name: str) -> None:
        """Display ``fig`` in the notebook and save it as ``<name>.png`` (and into ``docs/figures`` for full runs)."""
        from IPython.display import display

        display(fig)
        figures.save(fig, self.out / f"{name}.png")
        if self.docs is not None:
            figures.save(fig, self.docs / f"{name}.png")


def medians(df: Any) -> Any:
    """Median errors per setting and method over the successful trials."""
    ok = df[df["status"] == "ok"]
    return ok.groupby(["value", "method"])[["rot_deg", "trans_pct", "omega_pct", "v_pct"]].median()


#: The paper's comparisons (and ours against PoseLib): (label, method a, method b, error column): a <= b?
CLAIMS = (
    ("pol<lin rot", "abs_pol_raw", "abs_lin_ref", "rot_deg"),
    ("pol<lin trans", "abs_pol_raw", "abs_lin_ref", "trans_pct"),
    ("pol<conditioned lin rot", "abs_pol_raw", "abs_lin_raw", "rot_deg"),
    ("pol<conditioned lin trans", "abs_pol_raw", "abs_lin_raw", "trans_pct"),
    ("opt<lin omega", "vel_opt", "vel_lin", "omega_pct"),
    ("opt<lin v", "vel_opt", "vel_lin", "v_pct"),
    ("opt<lin omega (est pose)", "vel_opt@est", "vel_lin@est", "omega_pct"),
    ("opt<lin v (est pose)", "vel_opt@est", "vel_lin@est", "v_pct"),
    ("abs_pol<=PoseLib rot", "abs_pol", "poselib_pnpl", "rot_deg"),
    ("abs_pol<=PoseLib trans", "abs_pol", "poselib_pnpl", "trans_pct"),
)


def paper_claims(df: Any) -> Any:
    """Per setting of one sweep's table, whether each of :data:`CLAIMS` holds on the medians.

    Returns
    -------
    DataFrame
        Index: the setting's value; one column per claim: 1 (holds), 0 (contradicted), NaN (a method has no
        successful trial there).
    """
    import pandas as pd

    m = medians(df)

    def get(v: float, meth: str, col: str) -> float:
        try:
            return float(m.loc[(v, meth), col])
        except KeyError:
            return np.nan

    rows = []
    for v in sorted(df["value"].unique()):
        r: dict[str, float] = {"value": v}
        for label, a, b, col in CLAIMS:
            x, y = get(v, a, col), get(v, b, col)
            r[label] = np.nan if np.isnan(x) or np.isnan(y) else float(x <= y)
        rows.append(r)
    return pd.DataFrame(rows).set_index("value")
