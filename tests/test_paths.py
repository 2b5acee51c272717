"""Data are located through one function with an environment override."""

from pathlib import Path

import pytest

from eventgeom import data_dir, dataset_dir
from eventgeom.paths import DataNotFoundError


def test_env_override(monkeypatch, tmp_path):
    monkeypatch.setenv("EVENTGEOM_DATA", str(tmp_path))
    assert data_dir() == tmp_path.resolve()
    (tmp_path / "ecd_shapes_rotation").mkdir()
    assert dataset_dir() == (tmp_path / "ecd_shapes_rotation").resolve()


def test_default_is_shared_data_beside_the_checkout(monkeypatch):
    monkeypatch.delenv("EVENTGEOM_DATA", raising=False)
    root = Path(__file__).resolve().parent.parent
    assert data_dir() == (root.parent / "shared" / "data").resolve()


def test_missing_dataset_error_says_where_and_how(monkeypatch, tmp_path):
    monkeypatch.setenv("EVENTGEOM_DATA", str(tmp_path))
    with pytest.raises(DataNotFoundError, match="EVENTGEOM_DATA") as exc:
        dataset_dir("nothing_here")
    assert str(tmp_path) in str(exc.value) and isinstance(exc.value, FileNotFoundError)


def test_cache_dir_env_override_and_default(monkeypatch, tmp_path):
    from eventgeom.paths import cache_dir

    monkeypatch.setenv("EVENTGEOM_CACHE", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    assert not (tmp_path / "c").exists()  # created by writers, not by asking
    monkeypatch.delenv("EVENTGEOM_CACHE")
    assert cache_dir() == Path.home() / ".cache" / "eventgeom"
