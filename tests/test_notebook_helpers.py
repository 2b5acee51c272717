"""The notebooks' shared helpers: where results go, cached tables, the paper's claims."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from eventgeom.experiments import notebook, sweeps

TINY = dict(n_lines=8, n_samples=3, n_events=5, max_time=0.05, pixel_noise=1.0, time_noise=1e-3)


def test_study_paths(tmp_path):
    full = notebook.Study(fast=False, root=tmp_path)
    assert full.out == tmp_path / "results" and full.docs == tmp_path / "docs" / "figures"
    fast = notebook.Study(fast=True, root=tmp_path)
    assert fast.out == tmp_path / "results" / "fast" and fast.docs is None
    assert (notebook.project_root() / "eventgeom").is_dir()


def test_study_reuses_the_cache(tmp_path, monkeypatch: pytest.MonkeyPatch):
    sw = sweeps.Sweep("tiny", "n_lines", (6,), "lines", base=TINY, methods=("abs_lin", "vel_lin"), trials=8)
    monkeypatch.setitem(sweeps.SWEEPS, "tiny", sw)
    study = notebook.Study(fast=False, root=tmp_path, jobs=1)
    df = study.get("tiny")  # nothing cached: a fresh run
    assert len(df) == 8 * 2 and (tmp_path / "results" / "tiny" / "trials.csv").exists()
    monkeypatch.setattr(sweeps, "run_sweep", lambda *a, **k: (_ for _ in ()).throw(AssertionError("rerun")))
    again = study.get("tiny")
    pd.testing.assert_frame_equal(df.reset_index(drop=True), again.reset_index(drop=True), check_dtype=False)


def test_paper_claims_on_a_synthetic_table():
    rows = []
    for v, (pol, lin) in {1.0: (0.1, 0.2), 2.0: (0.3, 0.2)}.items():
        for m, e in (("abs_pol_raw", pol), ("abs_lin_ref", lin)):
            rows.append(dict(value=v, method=m, status="ok", rot_deg=e, trans_pct=e, omega_pct=np.nan, v_pct=np.nan))
    c = notebook.paper_claims(pd.DataFrame(rows))
    assert c.loc[1.0, "pol<lin rot"] == 1.0 and c.loc[2.0, "pol<lin rot"] == 0.0
    assert np.isnan(c.loc[1.0, "opt<lin omega"])  # no velocity rows: not decided
