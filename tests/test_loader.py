"""The compiled kernels load from a read-only install: a per-user cache, or none with one warning; a failed
import is retried cleanly; kernels_cached() tells the truth. Each case runs the package copied to a
temporary folder made read-only (a read-only bind mount when running as root), in a subprocess."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import eventgeom

SOLVE = """
import warnings, numpy as np
warnings.simplefilter("always")
import eventgeom, eventgeom.solvers as s
print("PKG", eventgeom.__file__)
print("CACHED_BEFORE", s.kernels_cached())
from eventgeom.simulate import reference_scene
from eventgeom.metrics import rotation_error_deg
sc = reference_scene(np.random.default_rng(0))
p = s.abs_lin(sc.lines, sc.obs.window(0))[0]
print("ERR", rotation_error_deg(sc.pose.R, p.R))
print("CACHED_AFTER", s.kernels_cached())
"""

SMALL = """
import os, tempfile
tempfile.tempdir = os.environ["TMPDIR"]  # no fallback to /tmp: the temporary folder is read-only too
import warnings, numpy as np
import eventgeom, eventgeom.solvers as s
from eventgeom.solvers._common import _kernels
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    print("SV", _kernels.svals3(np.diag([3.0, 2.0, 1.0])).tolist())
    print("SV", _kernels.svals3(np.eye(3)).tolist())
print("WARNINGS", len(w), [str(x.message) for x in w])
print("CACHED", s.kernels_cached())
"""

FAIL = """
import eventgeom.solvers as s
from eventgeom.solvers._common import _kernels
from eventgeom.solvers._loader import KernelLoadError
msgs = []
for _ in range(2):
    try:
        _kernels.svals3
    except KernelLoadError as exc:
        msgs.append(str(exc))
print("SAME", len(msgs) == 2 and msgs[0] == msgs[1])
print("MSG", msgs[0] if msgs else "")
import sys
print("HALF", "eventgeom.solvers._kernels" in sys.modules)
"""


def _copy_package(root: Path) -> Path:
    site = root / "site"
    shutil.copytree(Path(eventgeom.__file__).parent, site / "eventgeom",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc", "*.pyc"))
    return site


def _run(code: str, ro: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    """Run ``code`` with folder ``ro`` read-only (bind mount as root, file modes otherwise)."""
    if os.geteuid() == 0:
        if shutil.which("unshare") is None:
            pytest.skip("running as root without unshare: cannot make a folder read-only")
        probe = subprocess.run(["unshare", "-m", "sh", "-c", f"mount --bind {ro} {ro} && mount -o remount,ro,bind "
                                f"{ro} {ro} && ! touch {ro}/probe 2>/dev/null"], capture_output=True)
        if probe.returncode != 0:
            pytest.skip("cannot make a read-only bind mount here")
        script = (f"mount --bind {ro} {ro} && mount -o remount,ro,bind {ro} {ro} && "
                  f'exec "{sys.executable}" -c "$CODE"')
        return subprocess.run(["unshare", "-m", "sh", "-c", script], env={**env, "CODE": code}, cwd=env["TMPDIR"],
                              capture_output=True, text=True, timeout=600)
    for p in [ro, *ro.rglob("*")]:
        p.chmod(p.stat().st_mode & ~0o222)
    try:
        return subprocess.run([sys.executable, "-c", code], env=env, cwd=env["TMPDIR"], capture_output=True,
                              text=True, timeout=600)
    finally:
        for p in [ro, *ro.rglob("*")]:
            p.chmod(p.stat().st_mode | 0o200)


def _env(tmp: Path, home: Path, site: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "XDG_", "EVENTGEOM_"))}
    env.update(PYTHONPATH=str(site), HOME=str(home), TMPDIR=str(tmp), **extra)
    return env


def _values(out: str) -> dict[str, str]:
    return {line.split(" ", 1)[0]: line.split(" ", 1)[1] for line in out.splitlines() if " " in line}


def test_read_only_install_caches_per_user(tmp_path):
    """Package folder read-only, HOME writable: the first solve compiles into ~/.cache/eventgeom/numba,
    kernels_cached() says False then True; a second process finds that cache before solving."""
    ro = tmp_path / "ro"
    site = _copy_package(ro)
    home, tmp = tmp_path / "home", tmp_path / "tmp"
    home.mkdir()
    tmp.mkdir()
    env = _env(tmp, home, site)
    res = _run(SOLVE, ro, env)
    assert res.returncode == 0, res.stderr[-3000:]
    v = _values(res.stdout)
    assert v["PKG"].startswith(str(site))
    assert v["CACHED_BEFORE"] == "False" and v["CACHED_AFTER"] == "True"
    assert float(v["ERR"]) < 1e-6
    cached = list((home / ".cache" / "eventgeom" / "numba").rglob("pose.abs_lin_solve-*.nbi"))
    assert cached, "no cache in the per-user folder"
    assert not list(site.rglob("*.nbi")), "wrote into the read-only package"
    res = _run(SOLVE, ro, env)
    assert res.returncode == 0, res.stderr[-3000:]
    assert _values(res.stdout)["CACHED_BEFORE"] == "True"


def test_no_writable_cache_compiles_in_memory_with_one_warning(tmp_path):
    """Package, HOME and the temporary folder all read-only: the kernels still run (compiled in memory),
    with one warning, and kernels_cached() is False."""
    ro = tmp_path / "ro"
    site = _copy_package(ro)
    home, tmp = ro / "home", ro / "tmp"
    home.mkdir()
    tmp.mkdir()
    res = _run(SMALL, ro, _env(tmp, home, site))
    assert res.returncode == 0, res.stderr[-3000:]
    v = _values(res.stdout)
    assert v["SV"] == "[1.0, 1.0, 1.0]"
    assert v["WARNINGS"].startswith("1 ") and "no writable cache folder" in v["WARNINGS"]
    assert v["CACHED"] == "False"


def test_failed_import_raises_the_same_clear_error_every_time(tmp_path):
    """NUMBA_CACHE_DIR forced to a read-only folder and no other writable cache: numba cannot cache; the
    kernels raise KernelLoadError on every access (no AttributeError on a half-loaded module)."""
    ro = tmp_path / "ro"
    site = _copy_package(ro)
    home, tmp, forced = ro / "home", ro / "tmp", ro / "numba"
    for p in (home, tmp, forced):
        p.mkdir()
    res = _run(FAIL, ro, _env(tmp, home, site, NUMBA_CACHE_DIR=str(forced)))
    assert res.returncode == 0, res.stderr[-3000:]
    v = _values(res.stdout)
    assert v["SAME"] == "True"
    assert "cannot load the compiled solver kernels" in v["MSG"]
    assert v["HALF"] == "False"
