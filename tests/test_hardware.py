"""The hardware-like loop: servos, sampled sensors, sampled control and its real-time interface."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uwsnake.cli import main
from uwsnake.control.filters import ThirdOrderReferenceFilter
from uwsnake.hardware import RealTimeController, SampledController, SampledSensors, ServoJoints
from uwsnake.models import ComplexModel, ControlOrientedModel
from uwsnake.params import PRESETS
from uwsnake.runner import simulate_scenario
from uwsnake.scenarios import load_scenario_data
from uwsnake.scenarios.run import RunScenario, build_controller
from uwsnake.sim import ClosedLoop, SolverOptions, simulate
from uwsnake.sim.blocks import AbstractBlock

MAMBA = PRESETS["mamba"]


def test_servo_is_a_saturated_pd_on_the_joint_angles():
    m = ComplexModel(MAMBA)
    x = m.initial_state()
    x[:m.n] = np.linspace(0, 0.4, m.n)          # joint angles 0.0444 rad each
    x[m.n + 2:2 * m.n + 2] = np.linspace(0, 0.9, m.n)
    servo = ServoJoints(m, gain=10.0, damping=0.5, torque_limit=0.3)
    phi, dphi = m.joint_coordinates(x)
    ref = np.full(m.n - 1, 0.05)
    u = servo.outputs(0, None, {"plant_state": x, "phi_ref": ref})["u"]
    assert u == pytest.approx(np.clip(10.0 * (ref - phi) - 0.5 * dphi, -0.3, 0.3))
    with pytest.raises(ValueError, match="hardware.torque_limit = 0"):
        ServoJoints(m, torque_limit=0.0)


class _Drift(AbstractBlock):
    """A 'plant' moving at constant velocity (for exact velocity estimates)."""

    name = "plant"
    state_names = tuple(ControlOrientedModel(MAMBA).state_names)
    output_names = ("plant_state",)
    feedthrough = False

    def __init__(self, v):
        self.model = ControlOrientedModel(MAMBA)
        self.v = np.asarray(v)
        k = MAMBA.n_links - 1
        self._vt = slice(2 * k + 4, 2 * k + 6)

    def initial_state(self):
        x = self.model.initial_state()
        x[self._vt] = self.v                    # heading 0: body frame = inertial frame
        return x

    def derivatives(self, t, x, u):
        d = np.zeros_like(x)
        k = MAMBA.n_links - 1
        d[k + 1:k + 3] = self.v
        return d

    def outputs(self, t, x, u):
        return {"plant_state": x}


@pytest.mark.parametrize("estimator, tol", [("finite_difference", 1e-9), ("low_pass", 1e-6)])
def test_sampled_velocity_estimates_recover_a_constant_velocity(estimator, tol):
    v = (0.04, -0.015)
    plant = _Drift(v)
    sens = SampledSensors(plant.model, period=0.05, velocity=estimator, interval=1.0, cutoff_hz=0.2,
                          speed="v_t_rel")
    loop = ClosedLoop([sens, plant])
    r = simulate(loop, 60.0, output_step=0.05, solver=SolverOptions("RK45", backend="python"))
    est = r.states[-1, loop.state_slice("sensors")][6:8]
    # finite differences of exact linear motion are exact; the low-pass filter's lag is a constant
    # offset of the position, so its differences converge to v (transient e^{-2π·0.2·60} ~ 1e-33)
    assert est == pytest.approx(v, abs=tol)


def test_noise_is_seeded_and_has_the_requested_size():
    plant = _Drift((0.0, 0.0))
    outs = {}
    for seed in (1, 1, 2):
        sens = SampledSensors(plant.model, period=0.1, position_noise=0.01, angle_noise=0.02, seed=seed)
        loop = ClosedLoop([sens, plant])
        r = simulate(loop, 50.0, output_step=0.1, solver=SolverOptions("RK45", backend="python"))
        outs.setdefault(seed, []).append(r.states[:, loop.state_slice("sensors")][1:, 4])
    assert np.array_equal(outs[1][0], outs[1][1])
    assert not np.array_equal(outs[1][0], outs[2][0])
    assert np.std(outs[1][0]) == pytest.approx(0.01, rel=0.2)     # ~500 samples: ±15 % at 3σ


def test_sampled_controller_holds_its_commands_and_integrates_its_states():
    """A (3.13) filter with constant command, run at 2 Hz: states match the exact solution at the
    samples (RK4, 8 substeps) and the held output is a staircase."""
    filt = ThirdOrderReferenceFilter("f", input="r", outputs=("y", "dy", "ddy"), omega=1.0)

    class _Source(AbstractBlock):
        name = "source"
        output_names = ("r",)
        feedthrough = False

        def outputs(self, t, x, u):
            return {"r": 1.0}

    ctrl = SampledController([filt], period=0.5, probe={"r": 1.0}, substeps=8)
    loop = ClosedLoop([_Source(), ctrl])
    r = simulate(loop, 10.0, output_step=0.05, solver=SolverOptions("RK45", backend="python"))
    from scipy.integrate import solve_ivp
    exact = solve_ivp(lambda t, x: filt.derivatives(t, x, {"r": 1.0}), (0, 10), filt.initial_state(),
                      rtol=1e-11, atol=1e-12, dense_output=True)
    t_s = np.arange(0.5, 10.0, 0.5)
    held = np.interp(t_s + 0.25, r.t, r.states[:, loop.state_names.index("controller.held.y")])
    assert held == pytest.approx(exact.sol(t_s)[0], abs=1e-6)          # y(t_k) held over [t_k, t_k+1)
    ys = r.states[:, loop.state_names.index("controller.held.y")]
    steps = np.flatnonzero(np.abs(np.diff(ys)) > 0)
    assert np.allclose(r.t[steps + 1] % 0.5, 0.0, atol=1e-9) or np.allclose(r.t[steps] % 0.5, 0.0, atol=1e-9)


def test_real_time_controller_replays_the_simulation():
    """Feeding the measurements the simulated controller saw into RealTimeController.step gives the
    commands the simulation held (the same computation, as a robot loop would run it)."""
    name, data = load_scenario_data("heading-experiment", ["duration=6"])
    sc = RunScenario.from_dict(data, name=name)
    out = simulate_scenario(sc)
    r = out.result
    ctrl = RealTimeController(build_controller(sc))
    assert set(ctrl.measurement_names) == {"theta_head", "theta_head_dot"}
    period = ctrl.period
    for k in range(int(round(6.0 / period))):
        t = k * period
        i = int(round(t / sc.output_step))
        # the measurement taken at t_k is what the log holds just after t_k
        j = min(i + 1, len(r.t) - 1)
        meas = {"theta_head": r["measured_theta_head"][j], "theta_head_dot": r["estimated_theta_head_dot"][j]}
        cmd = ctrl.step(t, meas)
        logged = np.array([r[f"phi_ref_{q}"][j] for q in range(1, 10)])
        assert cmd["phi_ref"] == pytest.approx(logged, abs=1e-9)


def test_hardware_run_writes_measured_and_estimated_columns(tmp_path):
    out = tmp_path / "h"
    assert main(["run", "heading-experiment", "--out", str(out), "--no-plots", "--set", "duration=5",
                 "--set", "hardware.angle_noise_deg=0.5"]) == 0
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    for col in ("theta_head", "measured_theta_head", "estimated_theta_head_dot", "phi0", "lambda_dot"):
        assert col in header
    cfg = json.loads((out / "summary.json").read_text())["config"]
    assert cfg["hardware"]["sensor_period"] == 0.1 and cfg["solver"]["method"] == "LSODA"


def test_bad_hardware_input(capsys):
    for sets, needle in ((["hardware.velocity_estimator='kalman'"], "hardware.velocity_estimator"),
                         (["hardware.difference_interval=0.25"], "multiple of the sensor period"),
                         (["hardware.servo_gain=-1"], "hardware.servo_gain = -1")):
        args = ["run", "heading-experiment", "--set", "duration=1"] + [a for s in sets for a in ("--set", s)]
        assert main(args) == 2, sets
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err


def test_compare_hardware(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare-hardware", "case2-complex-lateral-undulation", "--out", str(out),
                 "--set", "duration=12"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok"
    speed = s["metrics"]["mean_speed"]
    assert speed["hardware"] < speed["ideal"]          # lagging servos and held references cost speed
    assert (out / "comparison.md").exists() and (out / "ideal" / "summary.json").exists()
