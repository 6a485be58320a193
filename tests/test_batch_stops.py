"""What stops a batch (issues 13 and 15, docs/batch.md): a SIGKILL of a sweep and a Ctrl-C (a real
SIGINT to a subprocess) in a sweep, a simulated gait map and a study leave every finished cell
readable and nothing that looks complete but is not; running the same command again resumes."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from uwsnake.cli import main

CO = "case2-control-oriented-lateral-undulation"
#: 24 cells of ~0.05 s each, two a chunk: chunks reach the disk one after the other for a second or more
SWEEP = ["sweep", CO, "--param", "gait.frequency_deg_s=60:140:24", "--set", "duration=80",
         "--set", "output_step=0.5", "--chunk-size", "2"]
STUDY = """
study = "model_comparison"
duration = 40.0
output_step = 0.05
[comparison]
cases = [1, 2, 3, 4, 5]
gaits = ["lateral_undulation"]
average_window = [5.0, 20.0]
offset_windows = [[20.0, 25.0]]
figures = false
[joint_control]
kp = 20
kd = 5
"""


def _cli(args, preexec):
    cmd = [sys.executable, "-c", "import sys; from uwsnake.cli import main; sys.exit(main())", "--quiet", *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec)


def _wait_for_chunks(proc, store, n=1, timeout=90.0):
    """Poll until ``n`` finished chunks are on disk (the process must still be running)."""
    t0 = time.time()
    while len(list(store.glob("chunk-*.nc"))) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout, "no chunk reached the disk"
        time.sleep(0.01)


def _chunk_cells(store):
    """cell hash of every cell in the chunks of ``store`` (each file must open: none is half-written)."""
    import xarray as xr
    cells = []
    for f in sorted(store.glob("chunk-*.nc")):
        with xr.open_dataset(f, engine="scipy") as ds:
            assert set(ds["status"].values) == {"ok"}, f            # only finished cells are kept
            assert np.all(np.isfinite(ds["mean_speed"].values))
            cells += [str(h) for h in ds["cell_hash"].values]
    return cells


def _grid(path):
    import xarray as xr
    with xr.open_dataset(path, engine="scipy") as ds:
        return ds.drop_vars(["wall_time_s"]).drop_attrs().load()


def _files(store):
    return {f.name: (f.stat().st_ino, f.stat().st_mtime_ns) for f in store.glob("chunk-*.nc")}


def test_killed_sweep_resumes_to_the_uninterrupted_dataset_without_recomputing(tmp_path, sigint_default):
    """SIGKILL once a chunk is on disk: every chunk file left is complete, nothing else of the run
    looks finished (no sweep.nc, sweep.csv or summary.json); the same command again skips the
    stored cells (their files untouched) and gives the Dataset of an uninterrupted run bit for bit
    (each cell is one deterministic compiled integration, wherever and whenever it runs)."""
    whole = tmp_path / "whole"
    assert main(["--quiet", *SWEEP, "--out", str(whole)]) == 0       # uninterrupted (and warms the cache)
    out = tmp_path / "killed"
    proc = _cli([*SWEEP, "--out", str(out)], sigint_default)
    _wait_for_chunks(proc, out / "chunks")
    proc.kill()
    proc.communicate(timeout=60)
    left = sorted(p.name for p in out.iterdir())
    assert left == ["chunks"], left                                   # no result file, no summary
    kept = _chunk_cells(out / "chunks")
    assert 2 <= len(kept) < 24
    before = _files(out / "chunks")
    assert main(["--quiet", *SWEEP, "--out", str(out)]) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "ok" and doc["metrics"]["reused_cells"] == len(set(kept))
    after = _files(out / "chunks")
    assert all(after[name] == stamp for name, stamp in before.items())  # stored chunks not rewritten
    assert _grid(out / "sweep.nc").identical(_grid(whole / "sweep.nc"))


@pytest.mark.parametrize("command", ["sweep", "gait-map", "study"])
def test_ctrl_c_in_a_batch_keeps_the_finished_cells_and_a_rerun_completes(command, tmp_path, interrupt,
                                                                           sigint_default):
    """A real SIGINT once a chunk is on disk: exit 130 with one line and no traceback, summary.json
    says "interrupted" and how many cells it kept, the kept chunks open and hold only finished
    cells; the same command again finishes with status ok, reusing them."""
    out = tmp_path / command
    if command == "sweep":
        args = [*SWEEP, "--out", str(out)]
    elif command == "gait-map":
        args = ["gait-map", CO, "--x", "amplitude=0.03:0.05:3", "--y", "phase_shift_deg=30,50", "--simulate",
                "--set", "duration=40", "--set", "output_step=0.5", "--chunk-size", "2", "--out", str(out)]
    else:
        study = tmp_path / "study.toml"
        study.write_text(STUDY)
        args = ["run", str(study), "--chunk-size", "2", "--out", str(out)]
    proc = _cli(args, sigint_default)
    _wait_for_chunks(proc, out / "chunks")
    err = interrupt(proc)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "interrupted (Ctrl-C)" in err and "run the same command again to resume" in err
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "interrupted", doc
    kept = _chunk_cells(out / "chunks")
    assert doc["metrics"]["finished_cells"] == len(set(kept)) >= 1
    assert doc["metrics"]["finished_cells"] < doc["metrics"]["total_cells"]
    assert main(["--quiet", *args]) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "ok"
    if command == "sweep":
        assert doc["metrics"]["reused_cells"] == len(set(kept))


def test_ctrl_c_in_optimize_keeps_the_generations_evaluated(tmp_path, monkeypatch, capsys):
    """Ctrl-C in the second generation: optimize.json holds the first generation's evaluations and
    its best, summary.json says "interrupted", exit 130 with one line."""
    import uwsnake.engine as engine
    calls = []
    real = engine.run_dataset

    def second_is_interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(engine, "run_dataset", second_is_interrupted)
    out = tmp_path / "opt"
    rc = main(["--quiet", "optimize", CO, "--param", "gait.phase_shift_deg=20:60", "--set", "duration=3",
               "--budget", "12", "--popsize", "4", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 130 and "interrupted (Ctrl-C) after 4 evaluations" in err and len(err.strip().splitlines()) == 1
    res = json.loads((out / "optimize.json").read_text())
    assert res["interrupted"] and res["evaluations"] == 4 and res["best"] is not None
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
