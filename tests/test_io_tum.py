"""TUM trajectories: round trips, conventions, malformed input, fuzzing, and evo on our files."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from eventgeom import Pose
from eventgeom.io import FormatError, read_calib, read_tum, write_tum, write_tum_poses
from eventgeom.paths import DataNotFoundError, dataset_dir

from .fuzzing import garble


def random_trajectory(rng: np.random.Generator, n: int):
    times = np.cumsum(rng.uniform(0.001, 0.01, n)) + rng.uniform(0, 100)
    positions = rng.normal(size=(n, 3))
    quats = Rotation.random(n, rng=rng).as_quat()
    return times, positions, quats


def random_poses(rng: np.random.Generator, n: int) -> list[Pose]:
    return [Pose(R, t) for R, t in zip(Rotation.random(n, rng=rng).as_matrix(), rng.normal(size=(n, 3)))]


# ------------------------------------------------------------------------- round trips
def test_write_read_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(10)
    times, positions, quats = random_trajectory(rng, 200)
    positions[0] = [1e-7, -3e12, 0.0]  # exponents and large values survive too
    p = tmp_path / "traj.txt"
    write_tum(p, times, positions, quats)
    text = p.read_text().splitlines()
    assert text[0].startswith("#") and len(text) == 201 and len(text[1].split()) == 8
    t2, p2, q2 = read_tum(p)
    np.testing.assert_array_equal(t2, times)
    np.testing.assert_array_equal(p2, positions)
    np.testing.assert_array_equal(q2, quats)
    write_tum(p, times, positions, quats, header=False)
    assert not p.read_text().startswith("#")
    np.testing.assert_array_equal(read_tum(p)[1], positions)


def test_write_tum_poses_convention(tmp_path):
    """World-to-camera poses are written as camera-to-world: X_w = R(q) X_c + p."""
    rng = np.random.default_rng(11)
    poses = random_poses(rng, 50)
    times = np.arange(50) * 0.005
    path = tmp_path / "poses.txt"
    write_tum_poses(path, times, poses)
    t, p, q = read_tum(path)
    np.testing.assert_array_equal(t, times)
    X_w = rng.normal(size=3)
    for P, pk, qk in zip(poses, p, q):
        np.testing.assert_allclose(pk, P.center, atol=1e-12)
        R_wc = Rotation.from_quat(qk).as_matrix()
        X_c = P.transform(X_w)
        np.testing.assert_allclose(R_wc @ X_c + pk, X_w, atol=1e-12)
        back = Pose.from_camera_to_world(R_wc, pk)
        np.testing.assert_allclose(back.R, P.R, atol=1e-12)
        np.testing.assert_allclose(back.t, P.t, atol=1e-12)
    assert q[0, 3] >= 0 and np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0)  # continuous signs


def test_hamilton_scalar_last_by_hand(tmp_path):
    """q = (0, 0, sin(a/2), cos(a/2)) is a rotation by +a about z (Hamilton, scalar last)."""
    a = 0.3
    path = tmp_path / "t.txt"
    path.write_text(f"0 1 2 3 0 0 {math.sin(a / 2)!r} {math.cos(a / 2)!r}\n"
                    f"1 1 2 3 0 0 0 1\n")
    _, p, q = read_tum(path)
    R = Rotation.from_quat(q[0]).as_matrix()
    want = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    np.testing.assert_allclose(R, want, atol=1e-15)
    # written back from the world-to-camera pose, the same numbers come out
    write_tum_poses(path, [0.0], [Pose.from_camera_to_world(want, p[0])])
    np.testing.assert_allclose(read_tum(path)[2][0], q[0], atol=1e-15)


def test_write_tum_rejects_bad_input(tmp_path):
    p = tmp_path / "t.txt"
    t, pos, q = random_trajectory(np.random.default_rng(12), 5)
    with pytest.raises(ValueError, match="increase"):
        write_tum(p, t[::-1], pos, q)
    with pytest.raises(ValueError, match="unit"):
        write_tum(p, t, pos, 2 * q)
    with pytest.raises(ValueError, match="shape"):
        write_tum(p, t, pos[:4], q)
    with pytest.raises(ValueError):
        write_tum(p, t, np.full_like(pos, np.nan), q)
    with pytest.raises(ValueError, match="one entry per time"):
        write_tum_poses(p, t, random_poses(np.random.default_rng(0), 4))


# ------------------------------------------------------------------------- malformed input
@pytest.mark.parametrize("text, line, pattern", [
    ("0 1 2 3 0 0 0 1\n1 1 2 3 0 0 1\n", 2, "expected 8 values"),
    ("0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0 1 5\n", 2, "expected 8 values"),
    ("# c\n\n0 1 2 3 0 0 0 1\n1 1 2 x 0 0 0 1\n", 4, "tz is not a decimal number"),
    ("0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0 nan\n", 2, "qw is not a decimal number"),
    ("0 1 2 3 0 0 0 1\n0 1 2 3 0 0 0 1\n", 2, "timestamps must increase"),
    ("0 1 2 3 0 0 0 1\n-1 1 2 3 0 0 0 1\n", 2, "timestamps must increase"),
    ("0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0 0.9\n", 2, "unit norm"),
    ("0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0 0\n", 2, "unit norm"),
])
def test_read_tum_malformed(tmp_path, text, line, pattern):
    p = tmp_path / "gt.txt"
    p.write_text(text)
    with pytest.raises(FormatError, match=pattern) as info:
        read_tum(p)
    assert info.value.line == line and str(p) in str(info.value) and f"line {line}" in str(info.value)


def test_read_tum_accepts_comments_blank_lines_crlf_tabs(tmp_path):
    p = tmp_path / "gt.txt"
    p.write_bytes(b"# header\r\n\r\n0\t1 2  3 0 0 0 1\r\n  1 1 2 3 0 0 0 1")
    t, pos, q = read_tum(p)
    assert t.tolist() == [0.0, 1.0] and pos.shape == (2, 3) and q.shape == (2, 4)
    p.write_bytes(b"# only a header\n")
    t, pos, q = read_tum(p)
    assert t.shape == (0,) and pos.shape == (0, 3) and q.shape == (0, 4)


# ------------------------------------------------------------------------- fuzzing
_NUM = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_WS = re.compile(r"[ \t\x0b\x0c]+")


class RefError(Exception):
    def __init__(self, line: int | None) -> None:
        self.line = line


def ref_lines(data: bytes) -> list[tuple[int, list[str]]]:
    """Independent reading of the small-file grammar: latin-1 text, LF / CRLF / CR lines,
    ASCII-whitespace fields, blank and '#' lines skipped."""
    text = data.decode("latin-1")
    if text.startswith("\xef\xbb\xbf"):
        text = text[3:]
    out = []
    for k, line in enumerate(re.split(r"\r\n|\r|\n", text), start=1):
        fields = [f for f in _WS.split(line) if f]
        if fields and fields[0][0] != "#":
            out.append((k, fields))
    return out


def ref_number(k: int, f: str) -> float:
    if not _NUM.match(f):
        raise RefError(k)
    v = float(f)
    if not math.isfinite(v):
        raise RefError(k)
    return v


def reference_tum(data: bytes) -> np.ndarray:
    rows = []
    for k, fields in ref_lines(data):
        if len(fields) != 8:
            raise RefError(k)
        vals = [ref_number(k, f) for f in fields]
        if rows and vals[0] <= rows[-1][0]:
            raise RefError(k)
        if abs(float(np.linalg.norm(vals[4:])) - 1.0) > 1e-3:
            raise RefError(k)
        rows.append(vals)
    return np.array(rows, dtype=float).reshape(-1, 8)


def reference_calib(data: bytes) -> list[float]:
    rows = ref_lines(data)
    if not rows:
        raise RefError(None)
    if len(rows) > 1:
        raise RefError(rows[1][0])
    k, fields = rows[0]
    if len(fields) not in (4, 9):
        raise RefError(k)
    vals = [ref_number(k, f) for f in fields]
    if vals[0] <= 0 or vals[1] <= 0:
        raise RefError(k)
    return vals + [0.0] * (9 - len(vals))


ALPHABET = list(b"0123456789 .-+eE\n\r\tnaix,#\x0b\x00\xff")


def garbled(base: bytes) -> st.SearchStrategy[bytes]:
    return garble(base, ALPHABET, ops=("truncate", "replace", "insert", "delete", "swap"))


def _tum_base() -> bytes:
    import tempfile

    rng = np.random.default_rng(13)
    t, p, q = random_trajectory(rng, 4)
    t = np.round(t, 3)
    with tempfile.TemporaryDirectory() as d:
        write_tum(Path(d) / "b.txt", t, np.round(p, 4), q)
        return (Path(d) / "b.txt").read_bytes()


TUM_BASE = _tum_base()
CALIB_BASE = b"199.092366542 198.82882047 132.192071378 110.712660011 -0.368436311798 " \
             b"0.150947243557 -0.000296130534385 -0.000759431726241 0.0"


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=garbled(TUM_BASE))
def test_fuzz_read_tum(tmp_path, data):
    path = tmp_path / "t.txt"
    path.write_bytes(data)
    try:
        want = reference_tum(data)
    except RefError as r:
        with pytest.raises(FormatError) as info:
            read_tum(path)
        assert info.value.line == r.line
        return
    t, p, q = read_tum(path)
    np.testing.assert_array_equal(np.concatenate([t[:, None], p, q], axis=1), want)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=garbled(CALIB_BASE + b"\n"))
def test_fuzz_read_calib(tmp_path, data):
    path = tmp_path / "c.txt"
    path.write_bytes(data)
    try:
        want = reference_calib(data)
    except RefError as r:
        with pytest.raises(FormatError) as info:
            read_calib(path)
        assert info.value.line == r.line
        return
    cam = read_calib(path)
    got = [cam.fx, cam.fy, cam.cx, cam.cy, *cam.dist]
    assert got == want


# ------------------------------------------------------------------------- the shipped ground truth
def test_shipped_groundtruth():
    try:
        folder = dataset_dir("ecd_shapes_rotation")
    except DataNotFoundError as e:
        pytest.skip(str(e))
    t, p, q = read_tum(folder / "groundtruth.txt")
    assert t.shape == (11883,) and p.shape == (11883, 3) and q.shape == (11883, 4)
    assert t[0] == pytest.approx(0.021819287) and t[-1] == pytest.approx(59.80741576)
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-9
    np.testing.assert_array_equal(np.concatenate([t[:, None], p, q], axis=1),
                                  reference_tum((folder / "groundtruth.txt").read_bytes()))


# ------------------------------------------------------------------------- evo accepts our files
def _evo_ape(tmp_path: Path, *args: str) -> tuple[subprocess.CompletedProcess, dict[str, float]]:
    exe = Path(sys.executable).parent / "evo_ape"
    if not exe.exists():
        pytest.skip(f"evo_ape not found beside {sys.executable} (install evo from environment.txt)")
    env = dict(os.environ, HOME=str(tmp_path), MPLBACKEND="Agg")  # evo writes ~/.evo/settings.json
    proc = subprocess.run([str(exe), "tum", *args], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=120)
    stats = {m[0]: float(m[1]) for m in re.findall(r"^\s*(\w+)\s+([-+0-9.eE]+)\s*$", proc.stdout,
                                                   flags=re.M)}
    return proc, stats


def test_evo_ape_runs_on_our_files(tmp_path):
    rng = np.random.default_rng(14)
    n = 300
    times = 1.0 + np.arange(n) * 0.005
    tau = times - times[0]
    # a smooth world-to-camera trajectory, written through write_tum_poses
    gt = [Pose.from_camera_to_world(Rotation.from_rotvec([0.3 * s, 0.5 * np.sin(s), 0.1]).as_matrix(),
                                    [0.2 * np.cos(s), 0.1 * s, 1.0]) for s in tau]
    offset = np.array([0.03, -0.04, 0.0])  # 5 cm
    delta = Rotation.from_rotvec(np.radians(2.0) * np.array([0.6, 0.0, 0.8])).as_matrix()  # 2 deg
    est = [Pose.from_camera_to_world(P.inverse().R @ delta, P.center + offset) for P in gt]
    write_tum_poses(tmp_path / "gt.txt", times, gt)
    write_tum_poses(tmp_path / "est.txt", times + rng.uniform(-1e-4, 1e-4, n), est)

    proc, stats = _evo_ape(tmp_path, "gt.txt", "est.txt")
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert stats["rmse"] == pytest.approx(0.05, abs=1e-6)  # the known position offset
    assert stats["max"] == pytest.approx(0.05, abs=1e-6)

    proc, stats = _evo_ape(tmp_path, "gt.txt", "est.txt", "--pose_relation", "angle_deg")
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert stats["rmse"] == pytest.approx(2.0, abs=1e-4)  # the known rotation offset

    # and on the raw writer with a header comment
    t, p, q = read_tum(tmp_path / "gt.txt")
    write_tum(tmp_path / "gt2.txt", t, p, q, header=True)
    proc, stats = _evo_ape(tmp_path, "gt.txt", "gt2.txt")
    assert proc.returncode == 0 and stats["rmse"] == pytest.approx(0.0, abs=1e-9)
