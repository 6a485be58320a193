"""Reliability (issue 15): every input error one line with exit 2, honest and atomic files,
Ctrl-C and kills that leave nothing inconsistent."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from uwsnake import io as uio
from uwsnake.cli import main

SMALL = """
model = "control_oriented"
duration = 2.0
output_step = 0.05
[gait]
scaling = "eel_like"
max_link_angle_deg = 20
"""


def _one_line(capsys, argv, needle, code=2):
    got = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert got == code, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert needle in lines[0], lines[0]
    return lines[0]


def _file(tmp_path, data: bytes | str, name="s.toml") -> str:
    p = tmp_path / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return str(p)


# ---------------------------------------------------------------- item 1: one line, exit 2
@pytest.mark.parametrize("data, needle", [
    ('model = "complex" # caf\xe9\n'.encode("latin-1"), "not UTF-8"),
    ("model = 1\n".encode("utf-16"), "UTF-16 text, not UTF-8"),
    (b"\xff\xfe\xfd", "not UTF-8"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary file"),
    (b"\x1f\x8b\x08\x00\x00\x00\x00\x00\x00\x03", "binary file"),
    (b"a = " + b"[" * 600 + b"]" * 600, "nested too deeply"),
    (b"a = " + b"{b=" * 600 + b"1" + b"}" * 600, "nested too deeply"),
    (b"a = " + b"[" * 40 + b"]" * 40, "nested too deeply"),
    (("[" + ".".join(["a"] * 600) + "]\n").encode(), "nested too deeply"),
    (b"[gait]\nmax_link_angle_deg = 20\n[robot]\nn_links = 1e20\n", "robot.n_links"),
    (b"[gait]\nmax_link_angle_deg = 20\n[robot]\nn_links = 1180591620717411303424\n", "robot.n_links"),
    (b"[gait]\nmax_link_angle_deg = 20\n[robot]\nn_links = 1000\n", "robot.n_links"),
    (b"[gait]\nmax_link_angle_deg = 20\r[robot]\n", "lone carriage return at line 2"),
    (b"[gait]\nmax_link_angle_deg = 20\nscaling = 5\n", "gait.scaling = 5"),
    (b"[gait]\nmax_link_angle_deg = 20\nscaling = {a = 1}\n", "gait.scaling"),
    (b'[gait]\nmax_link_angle_deg = 20\nscaling = ["a","b","c","d","e","f","g","h","i"]\n', "gait.scaling"),
    (b'[gait]\nmax_link_angle_deg = 20\n[robot]\npreset = ["mamba"]\n', "robot.preset"),
    (b"duration = 1e9\n[gait]\nmax_link_angle_deg = 20\n", "duration = 1e+09, output_step = 0.01"),
    (b"output_step = 1e-300\n[gait]\nmax_link_angle_deg = 20\n", "output_step = 1e-300"),
    (b"#" * ((1 << 20) + 1), "larger than"),
])
def test_malformed_file_is_one_line(tmp_path, capsys, data, needle):
    _one_line(capsys, ["show", _file(tmp_path, data)], needle)


def test_crlf_and_bom_are_accepted(tmp_path, capsys):
    text = SMALL.replace("\n", "\r\n").encode()
    assert main(["show", _file(tmp_path, b"\xef\xbb\xbf" + text)]) == 0


@pytest.mark.parametrize("override, needle", [
    ("robot.n_links=1e20", "robot.n_links"),
    ("robot.n_links=1180591620717411303424", "robot.n_links"),
    ("output_step=1e-9", "output_step"),
    ("gait.scaling=5", "gait.scaling"),
    ("robot.preset=[1]", "robot.preset"),
    ("a=" + "[" * 2000 + "]" * 2000, "nested too deeply"),
])
def test_malformed_override_is_one_line(tmp_path, capsys, override, needle):
    _one_line(capsys, ["show", _file(tmp_path, SMALL), "--set", override], needle)


@pytest.mark.parametrize("scenario, override, needle", [
    ("speed-experiment", "hardware.sensor_period=1e9", "hardware.sensor_period = 1e+09: must be <= duration"),
    ("speed-experiment", "hardware.control_period=1e-6", "hardware.control_period = 1e-06"),
    ("speed-experiment", "hardware.substeps=1e6", "hardware.substeps"),
    ("obstacle-left", "guidance.sample_period=1e-6", "guidance.sample_period"),
    ("showcase", "control.kind=0", "control.kind = 0: must be a string"),
    ("showcase", "control.kind=vhcc", "did you mean 'vhc'"),
])
def test_problem_size_and_kind_errors(capsys, scenario, override, needle):
    _one_line(capsys, ["show", scenario, "--set", override], needle)


def test_schedule_too_long(tmp_path, capsys):
    text = SMALL + "".join(f"[[gait.offset_schedule]]\nstart = {i}.0\nend = {i}.5\nvalue = 0.0\n" for i in range(1001))
    _one_line(capsys, ["show", _file(tmp_path, text)], "gait.offset_schedule")


def test_scenario_path_too_long(capsys):
    _one_line(capsys, ["show", "a" * 5000 + ".toml"], "cannot open")
    _one_line(capsys, ["show", "a/" * 3000 + "x.toml"], "cannot open")


def test_scenario_is_a_directory(tmp_path, capsys):
    _one_line(capsys, ["show", str(tmp_path)], "a directory")


@pytest.mark.parametrize("make, needle", [
    (lambda d: (d / "f").write_text("x") and d / "f", "is an existing file"),
    (lambda d: (d / "f").write_text("x") and d / "f" / "sub", "lies under the file"),
])
def test_bad_out_is_checked_before_simulating(tmp_path, capsys, monkeypatch, make, needle):
    import uwsnake.runner as runner
    monkeypatch.setattr(runner, "simulate", lambda *a, **k: pytest.fail("simulated before checking --out"))
    out = make(tmp_path)
    _one_line(capsys, ["run", _file(tmp_path, SMALL, "s.toml"), "--out", str(out)], needle)


def test_unwritable_out(tmp_path, capsys, monkeypatch):
    real_open = os.open

    def deny(path, *a, **k):
        if uio.TMP_PREFIX in str(path):
            raise PermissionError(13, "Permission denied")
        return real_open(path, *a, **k)
    monkeypatch.setattr(uio.os, "open", deny)
    _one_line(capsys, ["run", _file(tmp_path, SMALL), "--out", str(tmp_path / "o")], "not writable")


def test_unexpected_exception_is_one_line_and_debug_shows_it(tmp_path, capsys, monkeypatch):
    import uwsnake.cli as cli
    monkeypatch.setattr(cli, "_cmd_show", lambda args: 1 / 0)
    line = _one_line(capsys, ["show", "showcase"], "--debug", code=3)
    assert "ZeroDivisionError" in line
    with pytest.raises(ZeroDivisionError):
        main(["show", "showcase", "--debug"])


# ---------------------------------------------------------------- item 2: honest, atomic files
def _run(tmp_path, out, *extra):
    return main(["run", _file(tmp_path, SMALL), "--out", str(out), *extra])


def test_rerun_replaces_old_files_and_never_follows_symlinks(tmp_path, capsys):
    out = tmp_path / "o"
    assert _run(tmp_path, out) == 0
    assert (out / "overview.png").exists()
    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    (out / "summary.json").unlink()
    (out / "summary.json").symlink_to(target)
    (out / "old.gif").write_text("from an old run")
    (out / "notes.txt").write_text("the user's")
    assert _run(tmp_path, out, "--no-plots") == 0
    assert target.read_text() == "keep me"
    assert not (out / "summary.json").is_symlink()
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    assert not (out / "overview.png").exists() and not (out / "old.gif").exists()
    assert (out / "notes.txt").read_text() == "the user's"
    assert not [p for p in out.iterdir() if p.name.startswith(uio.TMP_PREFIX)]
    assert (out / uio.RUN_MARKER).exists()


def test_clear_outputs_spares_pictures_in_a_directory_never_used(tmp_path):
    (tmp_path / "holiday.png").write_text("mine")
    (tmp_path / "timeseries.csv").write_text("old")
    assert uio.clear_outputs(tmp_path) == ["timeseries.csv"]
    assert (tmp_path / "holiday.png").exists() and (tmp_path / uio.RUN_MARKER).exists()
    (tmp_path / "overview.png").write_text("a run's")
    assert sorted(uio.clear_outputs(tmp_path)) == ["holiday.png", "overview.png"]   # now a run's directory


def test_atomic_path_leaves_nothing_on_error(tmp_path):
    path = tmp_path / "timeseries.csv"
    path.write_text("old")
    with pytest.raises(RuntimeError):
        with uio.atomic_path(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["timeseries.csv"]


def test_failed_post_processing_never_raises(tmp_path, capsys, monkeypatch):
    import uwsnake.runner as runner

    def broken(*a, **k):
        raise IndexError("a broken logger")
    monkeypatch.setattr(runner, "log_signals", broken)
    out = tmp_path / "o"
    assert _run(tmp_path, out) == 1
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "failed" and "a broken logger" in doc["message"]
    assert (out / "timeseries.csv").exists()


def test_broken_figure_is_named_and_the_rest_written(tmp_path, capsys, monkeypatch):
    from uwsnake import plotting

    def broken(res):
        raise ValueError("no axes today")
    monkeypatch.setattr(plotting, "overview_figure", broken)
    out = tmp_path / "o"
    assert _run(tmp_path, out) == 1
    doc = json.loads((out / "summary.json").read_text())
    assert any("overview.png" in e for e in doc["post_processing_errors"])
    assert (out / "timeseries.csv").exists()


def _consistent(out: Path) -> None:
    """No complete-looking file that lies: a summary (if any) parses and matches the CSV."""
    names = [p.name for p in out.iterdir()] if out.exists() else []
    assert "old-marker.png" not in names                       # the old run's files are gone
    if "summary.json" in names:
        doc = json.loads((out / "summary.json").read_text())
        assert doc["status"] in ("ok", "failed", "interrupted")
        assert doc["config"]["duration"] == LONG_DURATION
    if "timeseries.csv" in names:
        with open(out / "timeseries.csv") as fh:
            rows = list(csv.reader(fh))
        assert len({len(r) for r in rows}) == 1                # no truncated last row


LONG_DURATION = 20000.0


def _start_long_run(tmp_path, out, backend, sigint_default):
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps({"status": "ok", "config": {"duration": 1.0}}))
    (out / "old-marker.png").write_text("old")
    scen = _file(tmp_path, SMALL.replace("duration = 2.0", f"duration = {LONG_DURATION}")
                 .replace("output_step = 0.05", "output_step = 0.5"))
    cmd = [sys.executable, "-c", "import sys; from uwsnake.cli import main; sys.exit(main())",
           "run", scen, "--out", str(out), "--no-plots", "--set", f"solver.backend={backend}"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint_default)


def _wait_until_cleared(proc, out, timeout=60.0):
    t0 = time.time()
    while (out / "old-marker.png").exists():
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.05)
    time.sleep(1.0)                                            # well into the simulation


def test_sigint_ends_the_run_cleanly(tmp_path, interrupt, sigint_default):
    out = tmp_path / "o"
    proc = _start_long_run(tmp_path, out, "python", sigint_default)
    _wait_until_cleared(proc, out)
    err = interrupt(proc)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "interrupted" and "Ctrl-C" in doc["message"]
    _consistent(out)
    with open(out / "timeseries.csv") as fh:
        assert len(list(csv.reader(fh))) > 2                   # what was computed is kept


@pytest.mark.parametrize("delay", [0.0, 1.0, 3.0])
def test_sigkill_leaves_nothing_inconsistent(tmp_path, delay, sigint_default):
    out = tmp_path / "o"
    proc = _start_long_run(tmp_path, out, "python", sigint_default)
    _wait_until_cleared(proc, out)
    time.sleep(delay)
    proc.kill()
    proc.communicate(timeout=60)
    _consistent(out)
    assert "summary.json" not in [p.name for p in out.iterdir()]   # the run never ended


# ---------------------------------------------------------------- item 3: Python API argument checks
@pytest.fixture(scope="module")
def small():
    from uwsnake.scenarios import RunScenario, build_loop
    sc = RunScenario.from_dict({"model": "control_oriented", "duration": 1.0, "gait": {"max_link_angle_deg": 20}})
    return sc, build_loop(sc)


@pytest.mark.parametrize("bad", [None, "showcase.toml", 3])
def test_from_dict_needs_a_mapping(bad):
    from uwsnake.scenarios import RunScenario
    with pytest.raises(TypeError, match="data must be a mapping"):
        RunScenario.from_dict(bad)


@pytest.mark.parametrize("bad", [None, "showcase", {"model": "complex"}])
def test_scenario_arguments_are_checked(bad, tmp_path):
    from uwsnake.runner import execute_run, simulate_scenario
    from uwsnake.scenarios import build_loop
    for fn, args in ((build_loop, (bad,)), (simulate_scenario, (bad,)), (execute_run, (bad, tmp_path))):
        with pytest.raises(TypeError, match="sc must be a RunScenario"):
            fn(*args)


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"t_final": math.inf}, ValueError, "t_final = inf: must be finite"),
    ({"t_final": math.nan}, ValueError, "t_final = nan"),
    ({"t_final": "10"}, TypeError, "t_final must be a real number"),
    ({"output_step": None}, TypeError, "output_step must be a real number"),
    ({"solver": None}, TypeError, "solver must be a SolverOptions"),
    ({"solver": "RK45"}, TypeError, "solver must be a SolverOptions"),
    ({"solver": {"method": "RK45"}}, TypeError, r"SolverOptions\(\*\*options\)"),
    ({"x0": [0.0, 0.0, 0.0]}, ValueError, r"x0 has shape \(3,\)"),
    ({"x0": "abc"}, TypeError, "x0 must be an array"),
    ({"t_final": 1e9, "output_step": 1e-6}, ValueError, "output points need"),
])
def test_simulate_checks_its_arguments(small, kwargs, exc, match):
    from uwsnake.sim import simulate
    args = {"t_final": 1.0, **kwargs}
    t_final = args.pop("t_final")
    with pytest.raises(exc, match=match):
        simulate(small[1], t_final, **args)


def test_wrong_length_state_on_the_python_backend(small):
    from uwsnake.sim import simulate
    from uwsnake.sim.simulate import SolverOptions
    loop = small[1]
    with pytest.raises(ValueError, match=r"x0 has shape \(2,\)"):
        simulate(loop, 1.0, x0=np.zeros(2), solver=SolverOptions(backend="python"))
    for call in (loop.derivatives, loop.outputs):            # a compiled kernel would write out of bounds
        with pytest.raises(ValueError, match=r"x has shape \(3,\)"):
            call(0.0, np.zeros(3))


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"method": ["RK45"]}, ValueError, "solver.method"),
    ({"backend": None}, ValueError, "solver.backend"),
    ({"rtol": math.nan}, ValueError, "solver.rtol"),
    ({"rtol": True}, ValueError, "solver.rtol"),
    ({"max_evaluations": 1.5}, ValueError, "solver.max_evaluations"),
])
def test_solver_options_are_checked(kwargs, exc, match):
    from uwsnake.sim.simulate import SolverOptions
    with pytest.raises(exc, match=match):
        SolverOptions(**kwargs)


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"amplitude": math.nan}, ValueError, "amplitude = nan: must be finite"),
    ({"amplitude": -0.1}, ValueError, "amplitude = -0.1: must be >= 0"),
    ({"amplitude": "0.1"}, TypeError, "amplitude = '0.1': must be a real number"),
    ({"phase_shift": math.inf}, ValueError, "phase_shift = inf"),
    ({"profile": [1.0, math.nan]}, ValueError, "profile"),
    ({"profile": "abc"}, TypeError, "profile"),
])
def test_gait_amplitudes_are_checked(kwargs, exc, match):
    from uwsnake.control.vhc import VHCGait
    from uwsnake.gaits import SinusoidalGait
    args = {"amplitude": 0.1, "profile": np.ones(3), "frequency": 1.0, "phase_shift": 0.5, **kwargs}
    with pytest.raises(exc, match=match):
        SinusoidalGait(**args)
    args.pop("frequency")
    with pytest.raises(exc, match=match):
        VHCGait(args.pop("amplitude"), args.pop("profile"), args.pop("phase_shift"))
