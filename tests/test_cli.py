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


def test_demo_shows_the_solvers_at_the_reference_protocols_noise(capsys):
    """After the noise-free tables, the same solvers at 1 px / 1 ms on the reference protocol's scene
    size: every pose and velocity solver reports (none fails) with errors the noise explains: rotation
    between 1e-4 and 1 degree, velocity between 0.01 % and 50 % (noise-free they are ~1e-10)."""
    import re

    assert main(["demo", "--repeat", "1", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    head, noisy = out.split("reference protocol's noise")
    assert "1 px, 1 ms; 20 lines, 15 events per line and window, 20 windows over 0.1 s" in noisy
    assert "failed" not in noisy
    rows = {m.group(1).strip(): m for m in re.finditer(
        r"^(abs_\w+(?: \(\w+\))?|vel_\w+ \(\w+ pose\))\s.*?\]\s+\[.*?\]\s+(\S+)\s+(\S+)\s+\S+us$", noisy, re.M)}
    assert len(rows) == 8, rows.keys()
    for name, m in rows.items():
        a, b = float(m.group(2)), float(m.group(3))
        if name.startswith("abs"):
            assert 1e-4 < a < 1.0, (name, a)
        else:
            assert 1e-2 < a < 50 and 1e-2 < b < 50, (name, a, b)


@pytest.mark.parametrize("argv", [
    ["demo", "--repeat", "0"], ["demo", "--repeat", "-3"], ["demo", "--lines", "0"], ["demo", "--events", "x"],
    ["demo", "--seed", "-1"], ["demo", "--max-time", "nan"], ["demo", "--pixel-noise", "-1"],
    ["sweep", "--name", "pixel-noise", "--trials", "0"], ["sweep", "--name", "pixel-noise", "--seed", "-2"],
    ["sweep", "--name", "pixel-noise", "--jobs", "0"],
])
def test_bad_arguments_exit_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err, err


def test_sweep_checks_out_before_running_any_trial(tmp_path, monkeypatch, capsys):
    from eventgeom.experiments import sweep_cli

    def no_trials(*a, **k):
        raise AssertionError("a trial ran before --out was checked")

    monkeypatch.setattr(sweep_cli, "run_sweep", no_trials)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["sweep", "--name", "pixel-noise", "--out", str(blocker / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "not a writable folder" in err
    assert main(["sweep", "--name", "pixel-noise", "--redraw", "--out", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--redraw" in err


def test_missing_data_exits_2_with_one_line(tmp_path):
    env = {**__import__("os").environ, "EVENTGEOM_DATA": str(tmp_path / "nothing")}
    res = subprocess.run([sys.executable, "-m", "eventgeom", "realdata", "map", "--no-cache", "--out",
                          str(tmp_path / "m.txt")], capture_output=True, text=True, timeout=300, env=env,
                         cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "not found" in res.stderr and "Traceback" not in res.stderr


def test_map_sequence_not_fetched_or_incomplete_exits_2(tmp_path, monkeypatch, capsys):
    from eventgeom.realdata.datasets import MARKER

    monkeypatch.setenv("EVENTGEOM_DATA", str(tmp_path))
    assert main(["realdata", "map", "--sequence", "poster_6dof"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not fetched" in err and "data fetch poster_6dof" in err
    folder = tmp_path / "ecd_poster_6dof"  # fetched events only: no frames, no ground truth
    folder.mkdir()
    for f in ("events.txt", "calib.txt", MARKER):
        (folder / f).write_text("")
    assert main(["realdata", "map", "--sequence", "poster_6dof"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "images.txt, groundtruth.txt missing" in err
    with pytest.raises(SystemExit):  # one source at a time
        build_parser().parse_args(["realdata", "map", "--sequence", "x", "--data", "y"])


def test_map_sequence_builds_into_the_sequence_folder(tmp_path, monkeypatch):
    """A fetched sequence's map goes to its own folder (the build itself is the packaged one's)."""
    import eventgeom.realdata.wallmap.build as build
    from eventgeom.realdata.datasets import MARKER

    folder = tmp_path / "ecd_shapes_6dof"
    folder.mkdir()
    for f in ("events.txt", "calib.txt", "images.txt", "groundtruth.txt", MARKER):
        (folder / f).write_text("")
    monkeypatch.setenv("EVENTGEOM_DATA", str(tmp_path))
    seen = {}
    monkeypatch.setattr("eventgeom.io.load_ecd", lambda f: seen.setdefault("folder", f))
    monkeypatch.setattr(build, "build_map", lambda rec, **kw: "MAP")
    monkeypatch.setattr(build, "save_map", lambda out, wmap, source: seen.setdefault("out", out))
    monkeypatch.setattr(build, "validate_map", lambda rec, wmap: None)
    monkeypatch.setattr(build, "format_validation", lambda v: "ok")
    assert main(["realdata", "map", "--sequence", "shapes_6dof"]) == 0
    assert seen["folder"] == folder and seen["out"] == folder / "map.txt"
