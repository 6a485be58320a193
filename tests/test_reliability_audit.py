"""Issue 15, section 2: the runs that cannot succeed end by themselves, as failed, with the time
and the cause, and keep what they computed (the families the audit in docs/reliability.md found
without a test). No wall-time assertion: a run stopped by the pace check has used a small,
deterministic share of its evaluation budget, which is what "ends within seconds" means on
any machine."""

from __future__ import annotations

import math
import re

import pytest

from uwsnake.batch import simulate_batch
from uwsnake.cli import main
from uwsnake.sim.guards import PACE_MARGIN, PACE_MIN_FRACTION


def _one_line(capsys, argv, needle):
    code = main(argv)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in lines[0], lines
    assert needle in lines[0], lines[0]


def test_difference_interval_beyond_the_run_is_one_line(capsys):
    """``hardware.difference_interval = 1e9`` sized a buffer of 1e10 discrete states and never
    returned; it is now refused before any simulation (CLI) or construction (Python API)."""
    _one_line(capsys, ["show", "ilos-experiment-lateral", "--set", "hardware.difference_interval=1e9"],
              "hardware.difference_interval = 1e+09: spans 1e+10 sensor periods of 0.1 s, more than 10000")
    from uwsnake.hardware import MAX_DIFFERENCE_SAMPLES, SampledSensors
    from uwsnake.models import ComplexModel
    from uwsnake.params import PRESETS
    with pytest.raises(ValueError, match="hardware.difference_interval = 1000000000.0: spans 1e.10 sensor periods"):
        SampledSensors(ComplexModel(PRESETS["mamba"]), period=0.1, interval=1e9)
    assert MAX_DIFFERENCE_SAMPLES * 0.1 >= 200.0      # the built-in experiments' 2 s stay far inside


def _failed(run):
    res = run.outcome.result
    assert res.status == "failed", (run.overrides, res.message)
    assert "at t = " in res.message and len(res.t) >= 1 and math.isfinite(res.t[-1]), res.message
    assert res.t[-1] < run.scenario.duration                    # the grid up to the stop is kept
    return res


def _stopped_by_pace(run):
    """Stopped by the pace check, not after the whole budget: between PACE_MIN_FRACTION of the
    budget and half of it used, on a pace to need more than PACE_MARGIN budgets."""
    res = _failed(run)
    m = re.search(r"would need about ([0-9.e+]+) evaluations, more than [0-9.]+ times its budget of (\d+)",
                  res.message)
    assert m, res.message
    need, budget = float(m.group(1)), int(m.group(2))
    assert PACE_MIN_FRACTION * budget <= res.n_rhs < 0.5 * budget, (res.n_rhs, budget)
    assert need > PACE_MARGIN * budget
    return res


def test_chattering_heading_gain_is_stopped_by_its_pace():
    """``control.k_p = 1e9`` on obstacle-left: the saturated PD law (6.8) switches φ0 between ±20°
    at every sign change of the heading error, the right-hand side is discontinuous and the RK45
    steps collapse. It used to crawl towards the whole budget (minutes); the pace check ends it
    once the pace so far would need more than PACE_MARGIN budgets."""
    run, = simulate_batch("obstacle-left", [{"control.k_p": 1e9}], dataset=False)
    res = _stopped_by_pace(run)
    assert "steps became so small" in res.message


def test_stiff_servo_is_stopped_by_its_pace():
    """``hardware.servo_gain = 1e9`` on an experiment: the position servo is a joint mode near
    −1e9/(link inertia) 1/s, far beyond the stability region of RK45."""
    run, = simulate_batch("ilos-experiment-lateral", [{"hardware.servo_gain": 1e9}], dataset=False)
    res = _stopped_by_pace(run)
    assert "method = \"BDF\"" in res.message


def test_absurd_vhc_gains_diverge_at_once_naming_the_quantity():
    """``control.k_lambda = 1e9`` and ``guidance.speed = 1e6`` on vhc-circle: the joint rates
    leave their range within a millisecond; the guard names the rate, its range and the time."""
    runs = simulate_batch("vhc-circle", [{"control.k_lambda": 1e9}, {"guidance.speed": 1e6}], dataset=False)
    for run in runs:
        res = _failed(run)
        assert res.message.startswith("diverged at t = ") and "rad/s left its range" in res.message, res.message
        assert res.t[-1] < 1.0


@pytest.mark.parametrize("override, needle", [
    # the drag of a 1e300 m/s current overflows inside the model: the joint law's torques are the
    # first signal that is not finite
    ("current.velocity=[1e300, 0]", "the signal u is not finite"),
    # 1e-30 kg links: finite but absurd accelerations at the start, then an overflow
    ("robot.link_mass=1e-30", "far beyond any motion of the robot: check the parameters"),
])
def test_non_finite_derivative_says_where_it_came_from(override, needle):
    """Issue 15, section 6: a run whose derivative overflows says what the last accepted state
    shows (the first non-finite signal, or an absurd derivative naming its state), not only
    "the derivative became non-finite"."""
    from uwsnake.runner import simulate_scenario
    from uwsnake.scenarios import RunScenario, load_scenario_data
    _, data = load_scenario_data("showcase", [override, "duration=1"])
    out = simulate_scenario(RunScenario.from_dict(data, name="showcase"))
    assert out.result.status == "failed"
    assert "the derivative became non-finite" in out.result.message and needle in out.result.message, \
        out.result.message
    assert out.result.t[0] == 0.0 and len(out.result.t) >= 1       # what was computed is kept
