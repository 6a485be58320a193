"""One source of truth for units (issue 12): every logged signal has an SI unit, every figure axis
names its unit, angles are drawn in degrees."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from uwsnake import plotting
from uwsnake.metrics import metric_unit
from uwsnake.runner import simulate_scenario
from uwsnake.scenarios import builtin_scenarios, load_scenario_data
from uwsnake.scenarios.run import RunScenario
from uwsnake.sim.logging import signal_unit
from uwsnake.sim.simulate import SOLVERS

SINGLE_RUNS = [n for n in builtin_scenarios() if "study" not in load_scenario_data(n)[1]]

#: a few built-ins that between them draw every figure kind (overview, path following, manoeuvring,
#: obstacle avoidance, adaptive), ideal and hardware-like, complex and control-oriented
FIGURE_SCENARIOS = ["showcase", "case2-control-oriented-eel-like", "ilos-straight-line", "vhc-circle",
                    "speed-experiment", "obstacle-experiment-left", "adaptive-delta50"]

_UNIT = re.compile(r"\[([^\]]+)\]")

#: block by block: the same signals as the fused loop (checked below), without compiling a fused
#: module per stack, which would make these short runs cost minutes
PYTHON = "solver.backend='python'"


def _run(name: str, duration: float, *, backend: str = PYTHON):
    _, data = load_scenario_data(name, [f"duration={duration}", backend])
    if backend == PYTHON and data.get("solver", {}).get("method") not in (None, *SOLVERS):
        data["solver"]["method"] = "Radau"           # a compiled-only method (RADAU5): SciPy's twin
    return simulate_scenario(RunScenario.from_dict(data, name=name))


@pytest.mark.parametrize("name", SINGLE_RUNS)
def test_every_logged_signal_of_every_builtin_has_a_unit(name):
    out = _run(name, 0.3)
    assert out.ok, out.result.message
    res = out.result
    missing = sorted(k for k in res.signals if not res.units.get(k))
    assert not missing, f"{name}: signals without a unit: {missing}"
    assert set(res.units) >= set(res.signals)


def test_guided_runs_log_orientation_in_radians_with_either_backend():
    res = _run("ilos-straight-line", 0.3, backend="solver.backend='auto'").result
    assert res.units["theta"] == "rad" and res.units["theta_head"] == "rad"
    assert res.units["theta_ref"] == "rad" and res.units["phi0"] == "m"     # control-oriented joints
    assert res.units == _run("ilos-straight-line", 0.3).result.units


def test_signal_unit_lookup_rules():
    assert signal_unit("phi0", joint_unit="rad") == "rad"
    assert signal_unit("phi0", joint_unit="m") == "m"
    assert signal_unit("u_3", joint_unit="rad") == "N m"
    assert signal_unit("u_3", joint_unit="m") == "N"
    assert signal_unit("measured_theta_head") == "rad"              # sampled sensors
    assert signal_unit("current_estimate_x") == "m/s"               # vector column
    assert signal_unit("theta_ref_filter_ddot") == "rad/s^2"
    assert signal_unit("no_such_signal") == ""
    assert signal_unit("no_such_signal", extra={"no_such_signal": "kg"}) == "kg"   # block declarations


def test_metric_units():
    assert metric_unit("mean_speed") == "m/s"
    assert metric_unit("joint_error_rms", joint_unit="m") == "m"
    assert metric_unit("crab_angle_predicted") == "rad"
    assert metric_unit("path_error_rms") == "m"
    assert metric_unit("orientation_error_final_deg") == "deg"
    assert metric_unit("min_clearance_time") == "s"


def _figures(name: str):
    out = _run(name, 2.0)
    res = out.result
    sc = RunScenario.from_dict(load_scenario_data(name, ["duration=2.0", PYTHON])[1], name=name)
    figs = [("overview.png", plotting.overview_figure(res))]
    if sc.stack_entry.figures is not None:
        figs += list(sc.stack_entry.figures(sc, res, out.metrics))
    return res, figs


def _assert_axes_have_units(fig, where: str) -> None:
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            label = ax.get_ylabel() or ax.get_xlabel()
            assert _UNIT.search(label), f"{where}: colour bar label {label!r} has no [unit]"
            continue
        for axis, label in (("x", ax.get_xlabel()), ("y", ax.get_ylabel())):
            m = _UNIT.search(label)
            assert m and m.group(1).strip(), f"{where}: {ax.get_title(loc='left')!r} {axis} label {label!r} has no [unit]"
            assert "rad" not in m.group(1), f"{where}: {label!r}: angles are drawn in degrees"


@pytest.mark.parametrize("name", FIGURE_SCENARIOS)
def test_every_axis_of_every_figure_names_its_unit(name):
    _, figs = _figures(name)
    for filename, fig in figs:
        _assert_axes_have_units(fig, f"{name}/{filename}")


def test_guided_overview_draws_orientation_in_degrees():
    res, figs = _figures("ilos-straight-line")
    ax = dict(figs)["overview.png"].axes[1]
    assert ax.get_ylabel() == "orientation [deg]"
    np.testing.assert_allclose(ax.lines[0].get_ydata(), np.degrees(res["theta"]))


def test_hardware_comparison_draws_both_runs_in_degrees(tmp_path):
    """The bug of issue 12: the ideal run's orientation was drawn in radians on a degree axis."""
    from uwsnake.compare import compare_hardware
    _, data = load_scenario_data("obstacle-experiment-left", ["duration=2.0", PYTHON])
    status, table = compare_hardware(data, "obstacle-experiment-left", tmp_path)
    assert status == 0
    assert all(row["unit"] and "or" not in row["unit"] for row in table.values())
    assert table["joint_error_rms"]["unit"] == "deg"
    assert "[deg]" in (tmp_path / "comparison.md").read_text()
    runs = {}
    for label in ("ideal", "hardware"):
        _, d = load_scenario_data("obstacle-experiment-left",
                                  ["duration=2.0", PYTHON, f"hardware.enabled={str(label == 'hardware').lower()}"])
        runs[label] = simulate_scenario(RunScenario.from_dict(d, name=label)).result
    fig = plotting.comparison_figure(runs)
    _assert_axes_have_units(fig, "comparison.png")
    ax_th = fig.axes[1]
    for line, res in zip(ax_th.lines, runs.values()):
        np.testing.assert_allclose(line.get_ydata(), np.degrees(res["theta"]))
    assert math.isclose(np.max(np.abs(ax_th.lines[0].get_ydata())), np.max(np.abs(np.degrees(runs["ideal"]["theta"]))))
