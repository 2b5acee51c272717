"""ruff is part of the test suite: the code base stays lint clean (config in pyproject.toml)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_ruff_clean():
    ruff = Path(sys.executable).with_name("ruff")
    exe = str(ruff) if ruff.exists() else shutil.which("ruff")
    if exe is None:
        pytest.skip("ruff is not installed (it is pinned in environment.txt)")
    res = subprocess.run([exe, "check", "eventgeom", "derivations", "tests", "benchmarks"], cwd=ROOT,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def _readme_block(marker: str) -> str:
    text = (ROOT / "README.md").read_text()
    block = text.split(f"<!-- {marker} -->", 1)[1].split(f"<!-- /{marker} -->", 1)[0]
    return block.split("```sh", 1)[1].split("```", 1)[0].strip()


def test_ci_runs_exactly_the_readme_commands():
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    for marker in ("setup-command", "test-command"):
        cmd = _readme_block(marker)
        assert cmd and cmd in ci, f"the README's {marker} is not a line of .ci/run: {cmd!r}"
    assert "pytest" in _readme_block("test-command")
