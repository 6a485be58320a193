"""Batched commands (issue 13): progress, chunks and resume, Dask, gait-map --simulate, optimize."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from uwsnake.batch import simulate_batch
from uwsnake.cli import main
from uwsnake.progress import Progress, progress, set_quiet

CO = "case2-control-oriented-lateral-undulation"
GRID = {"duration": [4.0], "gait.frequency_deg_s": [60.0, 80.0, 100.0, 120.0, 140.0]}


def _results(ds):
    """The simulated content of a batch Dataset (the wall time of each run is not a result)."""
    return ds.drop_vars(["wall_time_s"]).drop_attrs()


# ---------------------------------------------------------------- progress
def test_progress_counts_to_the_total_and_draws_only_when_shown():
    buf = io.StringIO()
    with progress(7, "cells", show=True, file=buf) as bar:
        for _ in range(7):
            bar.update()
        assert bar.shown
    assert bar.n == bar.total == 7
    assert "7/7" in buf.getvalue()                        # tqdm's counter reached the total
    quiet = io.StringIO()                                 # not a terminal: counts, writes nothing
    with progress(3, "cells", file=quiet) as bar:
        bar.update(3)
    assert bar.n == 3 and not bar.shown and quiet.getvalue() == ""
    set_quiet(True)                                       # --quiet wins even over show=True
    try:
        p = Progress(2, "x", show=True, file=quiet)
        p.update(2)
        p.close()
        assert p.n == 2 and quiet.getvalue() == ""
    finally:
        set_quiet(False)


def test_every_batched_command_shows_progress_with_an_eta_on_a_terminal(tmp_path, monkeypatch):
    """sweep, gait-map --simulate, two studies (named after their files) and optimize each draw one bar
    on a terminal, counting to their number of runs with the time left (tqdm's ``[elapsed<remaining]``)."""
    import re
    import sys

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.delenv("UWSNAKE_QUIET", raising=False)
    study = tmp_path / "study.toml"
    study.write_text('study = "model_comparison"\nduration = 4.0\noutput_step = 0.05\n[comparison]\n'
                     'cases = [2]\ngaits = ["lateral_undulation"]\naverage_window = [1.0, 3.0]\n'
                     'offset_windows = [[3.0, 3.5]]\nfigures = false\n')
    added = tmp_path / "added.toml"
    added.write_text('study = "added_mass"\nduration = 3.0\noutput_step = 0.02\n[added_mass]\ncases = [2]\n'
                     'gaits = ["lateral_undulation"]\nmu_scale = [1.0]\naverage_window = [1.0, 3.0]\n')
    commands = {"sweep": (["sweep", CO, "--param", "gait.frequency_deg_s=60:120:3", "--set", "duration=3"], 3),
                "gait map": (["gait-map", CO, "--x", "amplitude=0.03,0.05", "--y", "phase_shift_deg=30,50",
                              "--simulate", "--set", "duration=3", "--set", "metrics.average_from=1"], 8),
                "study": (["run", str(study)], 4),
                "added": (["run", str(added)], 2),
                "optimize": (["optimize", CO, "--param", "gait.phase_shift_deg=20:60", "--set", "duration=3",
                              "--budget", "8", "--popsize", "4"], 8)}
    for label, (argv, n) in commands.items():
        term = Terminal()
        monkeypatch.setattr(sys, "stderr", term)
        assert main([*argv, "--out", str(tmp_path / label.replace(" ", "-"))]) == 0, term.getvalue()
        text = term.getvalue()
        assert re.search(rf"{label}.*{n}/{n} \[\d\d:\d\d<\d\d:\d\d", text), (label, text)


# ---------------------------------------------------------------- chunks and resume
def test_an_interrupted_batch_resumes_from_its_chunks_and_equals_an_uninterrupted_one(tmp_path):
    """Chunks of 2 cells are written as they finish; Ctrl-C (KeyboardInterrupt from the chunk
    callback) after the first chunk leaves it readable; the re-run simulates only the 3 cells that
    are missing and gives the same Dataset as a run that was never interrupted; --fresh reruns all."""
    from uwsnake.engine import run_dataset
    from uwsnake.batch import _cell, _scenario_data
    name, data = _scenario_data(CO)
    cells = [dict(duration=4.0, **{"gait.frequency_deg_s": f}) for f in GRID["gait.frequency_deg_s"]]
    scenarios = [_cell(data, name, c) for c in cells]
    store = tmp_path / "chunks"

    def stop_after_first(done, total):
        raise KeyboardInterrupt

    from uwsnake.engine import execution
    with execution(chunk_size=2), pytest.raises(KeyboardInterrupt):
        run_dataset(scenarios, store=store, signals=["p_x"], labels=cells, on_chunk=stop_after_first)
    assert len(list(store.glob("chunk-*.nc"))) == 1
    with execution(chunk_size=2):
        resumed = run_dataset(scenarios, store=store, signals=["p_x"], labels=cells)
    assert resumed.attrs["reused_cells"] == 2
    whole = simulate_batch(CO, GRID, signals=["p_x"])                  # never interrupted, no store
    assert list(resumed["gait.frequency_deg_s"].values) == GRID["gait.frequency_deg_s"]
    assert _results(resumed).drop_vars("cell_hash").identical(_results(whole).drop_vars("cell_hash"))
    with execution(chunk_size=2, fresh=True):
        again = run_dataset(scenarios, store=store, signals=["p_x"], labels=cells)
    assert again.attrs["reused_cells"] == 0


def test_chunks_written_only_on_interrupt_keep_what_finished(tmp_path):
    """write_chunks="interrupted" (a study's phases): a batch that ends writes nothing; one that
    Ctrl-C interrupts after its first chunk writes the finished cells, which a re-run reuses."""
    from uwsnake.batch import _cell, _scenario_data
    from uwsnake.engine import execution, run_dataset
    name, data = _scenario_data(CO)
    scenarios = [_cell(data, name, {"duration": 3.0, "gait.frequency_deg_s": f}) for f in (60.0, 80.0, 100.0)]
    store = tmp_path / "chunks"
    run_dataset(scenarios, store=store, signals=[], write_chunks="interrupted")
    assert list(store.glob("*")) == []

    def stop(done, total):
        raise KeyboardInterrupt

    with execution(chunk_size=2), pytest.raises(KeyboardInterrupt):
        run_dataset(scenarios, store=store, signals=[], write_chunks="interrupted", on_chunk=stop)
    assert len(list(store.glob("chunk-*.nc"))) == 1
    again = run_dataset(scenarios, store=store, signals=[], write_chunks="interrupted")
    assert again.attrs["reused_cells"] == 2


def test_a_changed_cell_is_not_taken_from_the_store(tmp_path):
    """Cells are recognised by the hash of their resolved configuration: a sweep with one value
    changed reuses the unchanged cells only."""
    ds = simulate_batch(CO, {"duration": [3.0], "gait.frequency_deg_s": [60.0, 90.0]}, store=tmp_path, signals=[])
    assert ds.attrs["reused_cells"] == 0
    ds2 = simulate_batch(CO, {"duration": [3.0], "gait.frequency_deg_s": [60.0, 100.0]}, store=tmp_path, signals=[])
    assert ds2.attrs["reused_cells"] == 1
    assert float(ds2["mean_speed"].values[0]) == float(ds["mean_speed"].values[0])
    assert float(ds2["mean_speed"].values[1]) > float(ds["mean_speed"].values[1])   # v grows with omega


# ---------------------------------------------------------------- dask
def test_dask_cluster_gives_the_local_results():
    distributed = pytest.importorskip("dask.distributed")
    local = simulate_batch(CO, GRID, signals=["p_x"])
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        try:
            remote = simulate_batch(CO, GRID, signals=["p_x"], scheduler=cluster.scheduler_address, chunk_size=2)
        finally:
            from uwsnake.engine import _close_clients
            _close_clients()
    assert remote.attrs["scheduler"] == cluster.scheduler_address
    assert _results(remote).identical(_results(local))


def test_dask_worker_processes_give_the_local_results(tmp_path, monkeypatch):
    """Two worker processes (each imports uwsnake and loads the compiled loop from the cache the
    environment names), the API and `uwsnake sweep --scheduler tcp://...`: the same Dataset as a
    local run, bit for bit (each cell is one deterministic compiled integration)."""
    distributed = pytest.importorskip("dask.distributed")
    from uwsnake.engine import _close_clients
    from uwsnake.sim.kernel import cache_dir
    monkeypatch.setenv("UWSNAKE_CACHE_DIR", str(cache_dir()))   # the workers find the compiled loops
    sweep = ["--quiet", "sweep", CO, "--param", "gait.frequency_deg_s=60:140:5", "--set", "duration=4"]
    assert main([*sweep, "--out", str(tmp_path / "local")]) == 0
    local = simulate_batch(CO, GRID, signals=["p_x"])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster:
        try:
            remote = simulate_batch(CO, GRID, signals=["p_x"], scheduler=cluster.scheduler_address, chunk_size=2)
            assert main([*sweep, "--scheduler", cluster.scheduler_address, "--chunk-size", "2",
                         "--out", str(tmp_path / "remote")]) == 0
            workers = {w["id"] for w in cluster.scheduler_info["workers"].values()}
        finally:
            _close_clients()
    assert len(workers) == 2
    assert remote.attrs["scheduler"] == cluster.scheduler_address
    assert _results(remote).identical(_results(local))
    import xarray as xr
    grids = []
    for d in ("local", "remote"):
        with xr.open_dataset(tmp_path / d / "sweep.nc", engine="scipy") as ds:
            grids.append(ds.drop_vars("wall_time_s").drop_attrs().load())
    assert grids[0].identical(grids[1])
    doc = json.loads((tmp_path / "remote" / "summary.json").read_text())
    assert doc["config"]["scheduler"] == cluster.scheduler_address


def test_bad_scheduler_is_one_line():
    from uwsnake.scenarios import ScenarioError
    with pytest.raises(ScenarioError, match=r"--scheduler = 'thread'.*threads, processes, dask"):
        simulate_batch(CO, GRID, scheduler="thread")


# ---------------------------------------------------------------- gait-map --simulate
def test_gait_map_simulate_writes_the_grid_as_netcdf(tmp_path, capsys):
    import xarray as xr
    out = tmp_path / "map"
    rc = main(["--quiet", "gait-map", CO, "--x", "amplitude=0.03,0.05", "--y", "phase_shift_deg=30,50",
               "--simulate", "--set", "duration=12", "--set", "metrics.average_from=4", "--out", str(out)])
    assert rc == 0
    assert capsys.readouterr().err == ""                  # --quiet: no progress bar
    with xr.open_dataset(out / "gait_map.nc", engine="scipy") as ds:
        ds = ds.load()
    assert ds["simulated_complex"].dims == ("phase_shift_deg", "amplitude")
    assert list(ds["amplitude"].values) == [0.03, 0.05] and ds["simulated_control_oriented"].attrs["units"] == "m/s"
    sim, pred = ds["simulated_control_oriented"].values, ds["predicted_v_t_rel"].values
    # (2.63): v_t,rel grows as alpha^2; the control-oriented model follows the prediction
    assert np.all(sim[:, 1] > sim[:, 0]) and np.all(pred[:, 1] > pred[:, 0])
    np.testing.assert_allclose(sim, pred, rtol=0.1)
    csv = (out / "gait_map.csv").read_text().splitlines()
    assert float(csv[1].split(",")[3]) == pytest.approx(float(sim[0, 0]), rel=1e-9)
    assert main(["plot-sweep", str(out / "gait_map.nc"), "--metric", "simulated_complex"]) == 0
    assert (out / "simulated_complex.png").is_file()


def test_sweep_cli_resumes_and_fresh_recomputes(tmp_path):
    out = tmp_path / "sw"
    args = ["--quiet", "sweep", CO, "--param", "gait.frequency_deg_s=60:120:3", "--set", "duration=3",
            "--out", str(out)]
    assert main(args) == 0
    first = json.loads((out / "summary.json").read_text())
    assert main(args) == 0
    second = json.loads((out / "summary.json").read_text())
    assert first["metrics"]["reused_cells"] == 0 and second["metrics"]["reused_cells"] == 3
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    assert strip(first["metrics"]["rows"]) == strip(second["metrics"]["rows"])
    assert main(args + ["--fresh"]) == 0
    assert json.loads((out / "summary.json").read_text())["metrics"]["reused_cells"] == 0


# ---------------------------------------------------------------- optimize
@pytest.mark.parametrize("method", ["cma", "de"])
def test_optimize_finds_the_phase_shift_of_the_averaging_theory(tmp_path, method):
    """At a fixed joint amplitude the control-oriented model's forward speed is proportional to
    k_delta (2.63)-(2.64), so the optimiser's phase shift must lie where k_delta is within the
    1 % by which the simulation follows (2.63) (Section 2.5.3) of its maximum (2.64)."""
    from uwsnake.analysis.averaging import k_delta, optimal_phase_shift
    scenario = tmp_path / "fixed-amplitude.toml"
    scenario.write_text('model = "control_oriented"\nduration = 20.0\n[gait]\nscaling = "lateral_undulation"\n'
                        'amplitude = 0.05\nfrequency_deg_s = 120\nphase_shift_deg = 40\n')
    out = tmp_path / method
    rc = main(["--quiet", "optimize", str(scenario), "--param", "gait.phase_shift_deg=10:120", "--metric",
               "mean_v_t_rel", "--method", method, "--budget", "24", "--out", str(out)])
    assert rc == 0
    res = json.loads((out / "optimize.json").read_text())
    assert res["evaluations"] <= 24 and len(res["history"]) == res["generations"] >= 2
    best_seen = [g["best_so_far"] for g in res["history"]]
    assert best_seen == sorted(best_seen)                                   # best so far never drops
    profile = np.ones(9)
    d_star, k_star = optimal_phase_shift(profile)
    d_best = math.radians(res["best"]["gait.phase_shift_deg"])
    assert k_delta(profile, d_best) >= 0.98 * k_star, (math.degrees(d_best), math.degrees(d_star))
    assert (out / "convergence.png").is_file()
