"""The Dask distributed backend gives the same per-trial results as the serial one."""

from __future__ import annotations

import pandas as pd
import pytest

from eventgeom.experiments import sweeps

distributed = pytest.importorskip("distributed")

TINY = dict(n_lines=10, n_samples=4, n_events=6, max_time=0.05, pixel_noise=1.0, time_noise=1e-3)
SWEEP = sweeps.Sweep("tiny-dask", "n_events", (4, 8), "events per line", base=TINY)
METHODS = ["abs_lin_raw", "abs_lin", "plucker_dlt", "poselib_pnpl", "vel_lin", "vel_opt", "vel_opt@est"]


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    # bit-identical for our solvers; PoseLib varies in the last digits between identical calls
    cols = [c for c in sweeps.COLUMNS if c != "time_us"]
    pl = a["method"].str.startswith("poselib").to_numpy()
    pd.testing.assert_frame_equal(a.loc[~pl, cols], b.loc[~pl, cols], check_exact=True)
    pd.testing.assert_frame_equal(a.loc[pl, cols], b.loc[pl, cols], check_exact=False, rtol=1e-6)


@pytest.mark.filterwarnings("ignore:sweep .*methods not available")
@pytest.mark.parametrize("processes", [False, True])
def test_dask_backend_matches_serial(processes: bool, tmp_path) -> None:
    serial = sweeps.run_sweep(SWEEP, 2, backend="serial", methods=METHODS, progress=False)
    assert (serial["status"] == "ok").sum() >= len(serial) // 2
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=processes,
                                  dashboard_address=None) as cluster:
        # through the scheduler address, as `--backend dask --scheduler ADDR` does
        via_addr = sweeps.run_sweep(SWEEP, 2, backend="dask", scheduler=cluster.scheduler_address,
                                    methods=METHODS, progress=False, chunk=1, out=tmp_path)
        with distributed.Client(cluster) as client:
            via_client = sweeps.run_sweep(SWEEP, 2, backend="dask", client=client, methods=METHODS,
                                          progress=False, chunk=3, force=True)
    _same(serial, via_addr)
    _same(serial, via_client)
    assert (tmp_path / SWEEP.name / "trials.csv").exists()
