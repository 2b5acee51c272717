"""The command line: the demo runs every solver and exits 0; sub-commands are wired in."""

import subprocess
import sys

import pytest

from eventgeom.cli import build_parser, main


def test_demo_runs_every_solver(capsys):
    assert main(["demo", "--repeat", "1", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    for name in ("ground truth", "abs_lin (linear)", "abs_lin (refined)", "abs_pol", "vel_lin (true pose)",
                 "vel_opt (estimated pose)"):
        assert name in out
    assert "failed" not in out


def test_demo_reference_configuration_and_async(capsys):
    assert main(["demo", "--repeat", "1", "--plucker", "reference", "--normal-fit", "reference",
                 "--pixel-noise", "1", "--time-noise", "0.001"]) == 0
    assert main(["demo", "--repeat", "1", "--scene", "async", "--events", "6"]) == 0
    assert "async scene" in capsys.readouterr().out


def test_demo_reports_solver_errors_instead_of_crashing(capsys):
    # 5 lines: below abs_lin's minimum -> a clear message, exit status still 0
    assert main(["demo", "--repeat", "1", "--lines", "5"]) == 0
    out = capsys.readouterr().out
    assert "abs_lin (linear)     failed: abs_lin needs at least 6 distinct lines" in out


def test_subcommands_are_registered():
    parser = build_parser()
    for argv in (["sweep", "--name", "pixel-noise"], ["realdata", "map"], ["realdata", "render", "--out", "x"]):
        args = parser.parse_args(argv)
        assert callable(args.func)
    with pytest.raises(SystemExit):
        parser.parse_args(["nonsense"])


def test_module_entry_point():
    res = subprocess.run([sys.executable, "-m", "eventgeom", "demo", "--repeat", "1"], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "Velocity" in res.stdout
