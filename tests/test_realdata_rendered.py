"""The tracker on rendered events along the real trajectory (``eventgeom.realdata.rendered``)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from eventgeom.realdata.rendered import RENDERED_LABEL, read_rendered, speed_bins


def _folder(tmp_path, **meta):
    (tmp_path / "events.txt").write_text("0.1 10 10 1\n0.2 11 10 0\n")
    (tmp_path / "events.json").write_text(json.dumps(meta))
    return tmp_path


def test_read_rendered_refuses_unlabelled_or_foreign_streams(tmp_path):
    wmap = SimpleNamespace(camera_offset=np.array([0.0, 0.01, 0.02]))
    with pytest.raises(FileNotFoundError, match="realdata render"):
        read_rendered(tmp_path, None, wmap)
    _folder(tmp_path, label="real events")
    with pytest.raises(ValueError, match="refusing"):
        read_rendered(tmp_path, None, wmap)
    _folder(tmp_path, label=RENDERED_LABEL, camera_offset_m=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="not the same map"):
        read_rendered(tmp_path, None, wmap)


def test_speed_bins_counts_and_medians():
    import pandas as pd

    tab = pd.DataFrame(dict(speed_deg_s=[10.0, 20.0, 30.0, 120.0, 130.0], status=["tracked"] * 4 + ["lost"],
                            method=["local", "local", "prediction", "robust", "none"],
                            rot_deg=[0.1, 0.3, 6.0, 0.2, np.nan], centre_cm=[1.0, 2.0, 3.0, 0.5, np.nan],
                            omega_pct=[1.0, 2.0, 3.0, 4.0, np.nan], v_pct=[5.0, 6.0, 7.0, 8.0, np.nan]))
    b = speed_bins(tab)
    assert list(b.index) == ["0-50", "100-200"]
    assert b.loc["0-50", "windows"] == 3 and b.loc["0-50", "rot_deg"] == 0.3
    assert b.loc["0-50", "gross"] == pytest.approx(1 / 3) and b.loc["0-50", "measured"] == pytest.approx(2 / 3)
    assert b.loc["100-200", "tracked"] == 0.5 and b.loc["100-200", "rot_deg"] == 0.2
