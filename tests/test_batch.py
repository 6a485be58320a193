"""Batched compiled simulation (uwsnake.batch): many robots of one structure in one compiled call."""

from __future__ import annotations

import numpy as np
import pytest

from uwsnake.batch import expand_grid, simulate_batch
from uwsnake.runner import simulate_scenario
from uwsnake.scenarios import RunScenario, load_scenario_data
from uwsnake.sweep import plot_sweep, run_sweep


def one_by_one(name, overrides):
    _, data = load_scenario_data(name, [f"{k}={v!r}".replace("'", '"') for k, v in overrides.items()])
    return simulate_scenario(RunScenario.from_dict(data, name=name))


@pytest.mark.parametrize("name, grid", [
    ("case2-complex-lateral-undulation", {"duration": [8.0], "gait.phase_shift_deg": [30.0, 50.0],
                                          "current.velocity": [[0.0, 0.0], [0.02, -0.01]]}),
    ("case2-control-oriented-eel-like", {"duration": [8.0], "gait.max_link_angle_deg": [10.0, 25.0, 40.0]}),
    ("ilos-straight-line", {"duration": [15.0], "guidance.lookahead": [0.6, 1.2]}),
])
def test_batch_equals_runs_one_by_one(name, grid):
    """Each robot of the batch takes exactly the steps it takes alone (same compiled integrator,
    its own adaptive step sequence in its own thread): the same trajectory and metrics."""
    ds = simulate_batch(name, grid)
    cells = expand_grid(grid)
    assert ds.sizes["run"] == len(cells)
    for i, cell in enumerate(cells):
        ref = one_by_one(name, cell)
        assert str(ds.status.values[i]) == ref.result.status == "ok"
        np.testing.assert_allclose(ds["p_x"].values[i, :len(ref.result.t)], ref.result["p_x"], rtol=0, atol=1e-12)
        assert float(ds["mean_speed"].values[i]) == pytest.approx(ref.metrics["mean_speed"], rel=1e-12)
        for k, v in cell.items():
            if isinstance(v, float):
                assert float(ds[k].values[i]) == v


def test_dataset_is_labelled():
    ds = simulate_batch("case2-control-oriented-lateral-undulation",
                        {"duration": [4.0], "gait.frequency_deg_s": [60.0, 120.0]})
    assert ds["p_x"].dims == ("run", "time")
    assert ds["mean_speed"].dims == ("run",)
    assert ds["p_x"].attrs["units"] == "m" and ds["time"].attrs["units"] == "s"
    assert list(ds["gait.frequency_deg_s"].values) == [60.0, 120.0]
    # a faster gait swims faster (Section 2.5: v̄ grows with ω)
    assert ds["mean_speed"].values[1] > ds["mean_speed"].values[0]


def test_a_failing_robot_does_not_stop_the_batch():
    """A current of 1e300 m/s overflows the drag at once: that run fails with its message and time;
    the other robots of the same compiled batch are unaffected."""
    grid = [{"duration": 3.0}, {"duration": 3.0, "current.velocity": [1e300, 0.0]}, {"duration": 3.0}]
    ds = simulate_batch("case2-complex-lateral-undulation", grid)
    assert list(ds.status.values) == ["ok", "failed", "ok"]
    assert "non-finite" in str(ds.message.values[1]) and "t = 0" in str(ds.message.values[1])
    assert float(ds.t_end.values[0]) == 3.0 and float(ds.t_end.values[1]) == 0.0
    np.testing.assert_array_equal(ds["p_x"].values[0], ds["p_x"].values[2])
    assert np.isnan(ds["p_x"].values[1, 1:]).all()


def test_bad_grids_are_refused():
    with pytest.raises(TypeError, match="must be a sequence"):
        expand_grid({"duration": 3.0})
    with pytest.raises(TypeError, match="scenario"):
        simulate_batch(None, {"duration": [1.0]})
    with pytest.raises(ValueError, match="no cells"):
        simulate_batch("showcase", [])


def test_sweep_writes_a_netcdf_grid_and_plots_from_it(tmp_path):
    import xarray as xr
    _, data = load_scenario_data("case2-control-oriented-lateral-undulation")
    params = [("duration", [4.0]), ("gait.phase_shift_deg", [30.0, 40.0, 50.0])]
    assert run_sweep(data, "c2", params, tmp_path, metric="mean_speed") == 0
    ds = xr.open_dataset(tmp_path / "sweep.nc", engine="scipy")
    assert ds["mean_speed"].dims == ("duration", "gait.phase_shift_deg")
    assert list(ds["gait.phase_shift_deg"].values) == [30.0, 40.0, 50.0]
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert len(rows) == 4
    out = plot_sweep(tmp_path / "sweep.nc", "distance")
    assert out.exists() and out.stat().st_size > 1000


def test_loops_sharing_a_module_keep_their_own_guard_ranges():
    """Two robots of one structure with different link lengths share a compiled module in a batch;
    their divergence guards (ranges in body lengths per second) are each robot's own."""
    from uwsnake.batch import _fused
    from uwsnake.scenarios import build_loop
    from uwsnake.sim.fuse import fuse
    loops = []
    for length in (None, 0.25):
        _, data = load_scenario_data("case2-complex-lateral-undulation",
                                     [] if length is None else [f"robot.link_length={length}"])
        loops.append(build_loop(RunScenario.from_dict(data, name="x")))
    modules: dict = {}
    a = _fused(loops[0], modules)
    ga = a._guards(20.0)[1]                          # built (and kept) before the second robot's view
    b = _fused(loops[1], modules)
    assert a.module is b.module                      # one structure, one compiled module
    gb = b._guards(20.0)[1]
    np.testing.assert_array_equal(ga, fuse(loops[0])._guards(20.0)[1])
    assert not np.array_equal(ga, gb)                # the longer robot has its own ranges
