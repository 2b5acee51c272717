"""LineMap: validation, geometry, subsets, planarity and the text format (round trip, wall map, errors)."""

from pathlib import Path

import numpy as np
import pytest

from eventgeom import DegenerateError, Lines3D
from eventgeom.linemap import LineMap

WALL_MAP = Path(__file__).resolve().parent.parent / "eventgeom" / "data" / "ecd_shapes_rotation_map.txt"


def _random_map(rng, n=12, labels=True, planar=False):
    seg = rng.uniform(-1, 1, (n, 2, 3))
    if planar:
        seg[..., 2] = 0.3 * seg[..., 0] - 0.2 * seg[..., 1] + 2.0
    ids = rng.permutation(1000)[:n]
    lab = tuple(f"edge_{i}" for i in ids) if labels else None
    cols = {"support": rng.integers(0, 500, n), "score": rng.normal(size=n)}
    return LineMap(seg, ids, lab, {"frame": "world (m)", "source": "test\nsecond line"}, cols)


def test_lines_lengths_and_readonly():
    rng = np.random.default_rng(0)
    m = _random_map(rng)
    P, Q = m.endpoints
    ref = Lines3D.from_endpoints(P, Q)
    np.testing.assert_allclose(m.lines.d, ref.d, atol=1e-15)
    np.testing.assert_allclose(m.lines.m, ref.m, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(m.lines.d, axis=1), 1.0, atol=1e-15)
    # every endpoint is on its Plücker line: p x d = m
    np.testing.assert_allclose(np.cross(Q, m.lines.d), m.lines.m, atol=1e-14)
    np.testing.assert_allclose(m.lengths(), np.linalg.norm(Q - P, axis=1))
    with pytest.raises(ValueError):
        m.segments[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        m.columns["support"][0] = 1
    with pytest.raises(TypeError):
        m.meta["x"] = "y"  # type: ignore[index]
    seg = rng.normal(size=(3, 2, 3))
    m2 = LineMap(seg)
    seg[0, 0, 0] = 99.0  # the map holds its own copy
    assert m2.segments[0, 0, 0] != 99.0
    np.testing.assert_array_equal(m2.ids, [0, 1, 2])


def test_validation_errors():
    rng = np.random.default_rng(1)
    seg = rng.normal(size=(4, 2, 3))
    with pytest.raises(ValueError, match="segments must have shape"):
        LineMap(seg[:, 0])
    bad = seg.copy()
    bad[2, 1] = bad[2, 0]
    with pytest.raises(DegenerateError, match="zero-length.*2"):
        LineMap(bad)
    bad = seg.copy()
    bad[1, 0, 2] = np.nan
    with pytest.raises(DegenerateError, match="non-finite"):
        LineMap(bad)
    with pytest.raises(ValueError, match="unique.*7"):
        LineMap(seg, [7, 1, 7, 2])
    with pytest.raises(ValueError, match=r"ids must have shape \(4,\)"):
        LineMap(seg, [1, 2, 3])
    with pytest.raises(ValueError, match="integers"):
        LineMap(seg, [1.5, 2, 3, 4])
    with pytest.raises(ValueError, match="labels\\[1\\]"):
        LineMap(seg, labels=("a", "b c", "d", "e"))
    with pytest.raises(ValueError, match="4 entries"):
        LineMap(seg, labels=("a", "b"))
    with pytest.raises(ValueError, match=r"columns\['w'\] must have shape"):
        LineMap(seg, columns={"w": np.ones(3)})
    with pytest.raises(ValueError, match="columns: names"):
        LineMap(seg, columns={"x0": np.ones(4)})
    with pytest.raises(ValueError, match="meta: keys"):
        LineMap(seg, meta={"bad key": "v"})


def test_subset_and_index_of():
    rng = np.random.default_rng(2)
    m = _random_map(rng)
    idx = np.array([5, 0, 3])
    s = m.subset(idx)
    np.testing.assert_array_equal(s.segments, m.segments[idx])
    np.testing.assert_array_equal(s.ids, m.ids[idx])
    assert s.labels == tuple(m.labels[i] for i in idx)
    np.testing.assert_array_equal(s.columns["support"], m.columns["support"][idx])
    np.testing.assert_array_equal(m.index_of(s.ids), idx)
    mask = np.zeros(len(m), bool)
    mask[[1, 4]] = True
    np.testing.assert_array_equal(m.subset(mask).ids, m.ids[[1, 4]])
    with pytest.raises(ValueError, match=r"\[-12, 12\)"):
        m.subset([0, 12])
    with pytest.raises(ValueError, match="mask"):
        m.subset(np.ones(3, bool))
    with pytest.raises(ValueError, match="not in the map"):
        m.index_of([-5])


@pytest.mark.parametrize("seed", range(5))
def test_plane_fit(seed):
    rng = np.random.default_rng(seed)
    m = _random_map(rng, planar=True)
    n, d, rms = m.plane()
    n_true = np.array([0.3, -0.2, -1.0])
    d_true = -2.0
    k = np.linalg.norm(n_true)
    n_true, d_true = -n_true / k, -d_true / k  # sign with d >= 0
    np.testing.assert_allclose(n, n_true, atol=1e-12)
    assert d == pytest.approx(d_true, abs=1e-12)
    assert rms < 1e-12 and m.is_planar() and m.is_planar(0.0 + 1e-12)
    # 1 mm Gaussian scatter about the plane: the RMS distance estimates it (2 L = 24 points, 3 dof fitted)
    seg = m.segments + rng.normal(0, 1e-3, (len(m), 2, 1)) * n
    noisy = LineMap(seg)
    assert 0.5e-3 < noisy.plane().rms < 1.5e-3
    assert noisy.is_planar(3e-3) and not noisy.is_planar(1e-4)
    assert not _random_map(rng).is_planar(1e-2)  # uniform in a cube: far from a plane


def test_plane_degenerate():
    seg = np.array([[[0, 0, 0], [1, 0, 0]], [[2, 0, 0], [3, 0, 0]]], float)
    with pytest.raises(DegenerateError, match="one line"):
        LineMap(seg).plane()
    assert LineMap(seg).is_planar()
    with pytest.raises(DegenerateError, match="at least 2"):
        LineMap(seg[:1]).plane()


@pytest.mark.parametrize("seed", range(4))
def test_round_trip(tmp_path, seed):
    rng = np.random.default_rng(seed)
    m = _random_map(rng, labels=seed % 2 == 0)
    p = tmp_path / "map.txt"
    m.write(p)
    back = LineMap.read(p)
    assert back == m  # exact: shortest round-trip float text
    assert back.columns["support"].dtype == np.int64 and back.columns["score"].dtype == np.float64
    assert back.meta["source"] == "test\nsecond line"
    m.write(p, precision=4)
    approx = LineMap.read(p)
    np.testing.assert_allclose(approx.segments, m.segments, atol=5e-5)


def test_plain_rows_without_columns_header(tmp_path):
    p = tmp_path / "plain.txt"
    p.write_text("# hand-made map\n# unit: m\n\n10 0 0 1 1 0 1 left\n20 0 1 1 1 1 1 top\n")
    m = LineMap.read(p)
    np.testing.assert_array_equal(m.ids, [10, 20])
    assert m.labels == ("left", "top") and m.meta["unit"] == "m" and m.meta["title"] == "hand-made map"
    p.write_text("0 0 0 1 1 0 1\n1 0 1 1 1 1 1\n")
    m = LineMap.read(p)
    assert m.labels is None and len(m) == 2 and not m.columns


def test_committed_wall_map():
    m = LineMap.read(WALL_MAP)
    rows = np.array([[float(v) for v in line.split()] for line in WALL_MAP.read_text().splitlines()
                     if line.strip() and not line.startswith("#")])
    assert len(m) == rows.shape[0] > 10
    np.testing.assert_array_equal(m.segments.reshape(-1, 6), rows[:, :6])
    np.testing.assert_array_equal(m.ids, np.arange(len(m)))
    assert set(m.columns) == {"n_frames", "support"}
    np.testing.assert_array_equal(m.columns["support"], rows[:, 7].astype(np.int64))
    assert m.meta["plane"].startswith("n . X_w = d") and "camera_offset" in m.meta
    assert "n_frames: frames" in m.meta["column_notes"]
    # a wall: the endpoints lie on the header's plane (the map builder projects them onto it)
    tok = m.meta["plane"].split("n =")[1].split()
    n_hdr = np.array([float(t) for t in tok[:3]])
    d_hdr = float(m.meta["plane"].split("d =")[1].split()[0])
    fit = m.plane()
    assert m.is_planar(1e-6)
    assert abs(abs(fit.n @ n_hdr) - 1) < 1e-8 and abs(abs(fit.d) - abs(d_hdr)) < 1e-6
    from eventgeom.realdata.wallmap import load_map

    np.testing.assert_array_equal(load_map(WALL_MAP).segments, m.segments)


@pytest.mark.parametrize("text, match", [
    ("0 0 0 0 1 1 1 a\n1 0 0 0 1 1\n", r":2: expected 8 fields"),
    ("0 0 0 0 1 1 1\n1 0 0 x 1 1 1\n", r":2: column 'z0' must be a number, found 'x'"),
    ("# note\n0 0 0 0 1 1 1\n0 1 0 0 1 1 1\n", r":3: id 0 repeats the id of line 2"),
    ("0 0 0 0 0 0 0\n", r":1: zero-length"),
    ("0 0 0 0 1 1 nan\n", r":1: column 'z1' is not finite"),
    ("# columns: x0 y0 z0 x1 y1\n", r":1: .*lacks the endpoint column"),
    ("# columns: id label x0 y0 z0 x1 y1 z1\n", r":1: 'label' must be the last"),
    ("# columns: x0 y0 z0 x1 y1 z1 w\n0 0 0 1 1 1 2.5\n# columns: x0 y0 z0 x1 y1 z1\n", r":3: a second"),
    ("# unit: m\n# unit: mm\n", r":2: header key 'unit' given twice"),
    ("# columns: x0 y0 z0 x1 y1 z1 w\n0 0 0 1 1 1 abc\n", r":2: column 'w' must be a number"),
    ("1.5 0 0 0 1 1 1\n", r":1: column 'id' must be an integer"),
])
def test_malformed_files(tmp_path, text, match):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        LineMap.read(p)
    assert str(p) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        LineMap.read(tmp_path / "nope.txt")
