"""The hardware-like loop: servos, sampled sensors, sampled control and its real-time interface."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uwsnake.cli import main
from uwsnake.control.filters import ThirdOrderReferenceFilter
from uwsnake.hardware import (RealTimeController, SampledController, SampledSensors, ServoJoints, counter_normal,
                              counter_uniform, py_hypot, sensors_outputs, servo_outputs, splitmix64)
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
    est = r.discrete[-1, loop.discrete_slice("sensors")][6:8]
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
        outs.setdefault(seed, []).append(r.discrete[:, loop.discrete_slice("sensors")][1:, 4])
    assert np.array_equal(outs[1][0], outs[1][1])
    assert not np.array_equal(outs[1][0], outs[2][0])
    assert np.std(outs[1][0]) == pytest.approx(0.01, rel=0.2)     # ~500 samples: ±15 % at 3σ


# ---------------------------------------------------------------- compiled kernels, checked directly


def test_servo_kernel_law_and_saturation_at_hand_computed_points():
    """(2.1) joint angles, u = sat(k_s (φ_cmd − φ) − d_s φ̇, ±u_max) with k_s = 10, d_s = 0.5, u_max = 0.3."""
    m = ComplexModel(MAMBA)                                   # N = 10
    x = np.zeros(2 * m.n + 4)
    x[:m.n] = [0.0, 0.1, 0.1, 0.3, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2]          # θ_1 … θ_10
    x[m.n + 2:2 * m.n + 2] = [0.0, 0.2, 0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]   # θ̇_1 … θ̇_10
    ref = np.array([0.12, 0.05, 0.2, 0.2, 0.0, 0.03, 0.0, -0.03, 0.0])
    servo = ServoJoints(m, gain=10.0, damping=0.5, torque_limit=0.3)
    u = servo.outputs(0.0, None, {"plant_state": x, "phi_ref": ref})["u"]
    # φ = (0.1, 0, 0.2, −0.1, 0, 0, 0, 0, 0), φ̇ = (0.2, 0, 0, −0.2, 0, 0, 0, 0, 1)
    expected = [10 * 0.02 - 0.5 * 0.2,         # 0.1: inside the band
                10 * 0.05,                     # 0.5 → saturated at +0.3
                0.0,                           # on target
                10 * 0.3 + 0.1,                # 3.1 → +0.3
                0.0,
                0.3,                           # exactly at the limit: unchanged
                0.0,
                -0.3,                          # exactly at −u_max
                -0.5]                          # damping alone: −0.5 → −0.3
    assert u == pytest.approx(np.clip(expected, -0.3, 0.3), abs=1e-15)
    # the raw kernel, with its documented parameter layout [kind, N, V_x, V_y, k_s, d_s, u_max]
    y = np.empty(m.n - 1)
    p = np.array([0.0, m.n, 0.0, 0.0, 10.0, 0.5, 100.0])
    servo_outputs(0.0, np.zeros(0), np.zeros(0), np.concatenate([x, ref]), p, y)
    assert y == pytest.approx(expected, abs=1e-15)            # no saturation with u_max = 100
    # NaN passes through the saturation (as np.clip does)
    ref_nan = ref.copy()
    ref_nan[0] = np.nan
    u = servo.outputs(0.0, None, {"plant_state": x, "phi_ref": ref_nan})["u"]
    assert np.isnan(u[0]) and np.all(np.isfinite(u[1:]))


def test_servo_on_the_control_oriented_model_uses_the_prismatic_coordinates():
    m = ControlOrientedModel(MAMBA)
    k = m.n - 1
    x = m.initial_state()
    x[:k] = 0.01 * np.arange(k)                 # φ_i, m
    x[k + 3:2 * k + 3] = -0.02                  # v_φ,i, m/s
    servo = ServoJoints(m, gain=20.0, damping=1.0, torque_limit=0.15)
    u = servo.outputs(0.0, None, {"plant_state": x, "phi_ref": np.full(k, 0.005)})["u"]
    raw = 20.0 * (0.005 - 0.01 * np.arange(k)) + 0.02          # 0.12, −0.08, −0.28, …
    assert u == pytest.approx(np.clip(raw, -0.15, 0.15), abs=1e-15)
    assert u[0] == pytest.approx(0.12) and u[2] == -0.15
    assert servo.output_shapes == {"u": (k,)}


def _co_state(model, theta, p):
    """A control-oriented plant state with orientation θ and CM position p (everything else 0)."""
    x = np.zeros(2 * model.n + 4)
    x[model.n - 1] = theta
    x[model.n:model.n + 2] = p
    return x


def _step_sensors(sens, plant_states):
    """Drive the sensors' discrete update at t_k = kT; return the discrete states and outputs."""
    z = sens.initial_discrete_state()
    zs, ys = [], []
    for k, xp in enumerate(plant_states):
        z = sens.update(k * sens.sample_period, None, {"plant_state": xp}, z)
        zs.append(z)
        ys.append(sens.outputs(k * sens.sample_period, None, {"plant_state": xp}, z))
    return np.array(zs), ys


def test_sensors_have_only_discrete_states():
    m = ControlOrientedModel(MAMBA)
    sens = SampledSensors(m, period=0.1, interval=2.0)
    assert sens.state_names == () and len(sens.discrete_state_names) == 10 + 2 * 20
    assert sens.initial_discrete_state().shape == (50,) and not sens.initial_discrete_state().any()
    assert sum(int(np.prod(s)) for s in sens.output_shapes.values()) == 10
    assert sens.derivatives(0.0, np.zeros(0), {}).shape == (0,)


@pytest.mark.parametrize("interval", [0.05, 0.5, 1.0])
def test_finite_difference_of_constant_velocity_is_exact(interval):
    m = ControlOrientedModel(MAMBA)
    T, v, p0 = 0.05, np.array([0.04, -0.015]), np.array([1.0, -2.0])
    sens = SampledSensors(m, period=T, velocity="finite_difference", interval=interval, speed="v_t_rel")
    zs, ys = _step_sensors(sens, [_co_state(m, 0.0, p0 + v * k * T) for k in range(60)])
    assert zs[0, 6:8].tolist() == [0.0, 0.0]                  # no estimate at the first sample
    assert zs[1:, 6:8] == pytest.approx(np.tile(v, (59, 1)), abs=1e-12)
    assert zs[:, 0].tolist() == list(range(1, 61))            # the counter k
    assert np.array([y["v_rel"] for y in ys[1:]]) == pytest.approx(np.tile(v, (59, 1)), abs=1e-12)


def test_finite_difference_uses_the_interval():
    """p = a t²: the difference over m samples, (p_k − p_{k−m}) / (mT) = a (2 t_k − mT) once k ≥ m,
    and (p_k − p_0) / (kT) = a t_k before."""
    m = ControlOrientedModel(MAMBA)
    T, a, mm = 0.1, np.array([0.02, 0.01]), 5
    sens = SampledSensors(m, period=T, velocity="finite_difference", interval=mm * T)
    n = 40
    zs, _ = _step_sensors(sens, [_co_state(m, 0.0, a * (k * T) ** 2) for k in range(n)])
    for k in range(1, n):
        t = k * T
        expected = a * (2 * t - mm * T) if k >= mm else a * t
        assert zs[k, 6:8] == pytest.approx(expected, rel=1e-12, abs=1e-15), k


def test_low_pass_velocity_of_constant_velocity_matches_its_closed_form():
    """For p_k = p_0 + v kT, the filter p̄_k = p̄_{k−1} + α (p_k − p̄_{k−1}) gives the estimate
    (p̄_k − p̄_{k−1})/T = v (1 − (1 − α)^k)."""
    m = ControlOrientedModel(MAMBA)
    T, fc, v, p0 = 0.05, 0.2, np.array([0.04, -0.015]), np.array([0.3, 0.7])
    sens = SampledSensors(m, period=T, velocity="low_pass", cutoff_hz=fc)
    alpha = 1.0 - np.exp(-2 * np.pi * fc * T)
    assert sens.alpha == pytest.approx(alpha, rel=1e-15)
    n = 1200                                                  # 60 s
    zs, _ = _step_sensors(sens, [_co_state(m, 0.0, p0 + v * k * T) for k in range(n)])
    k = np.arange(n)[:, None]
    assert zs[:, 6:8] == pytest.approx(v * (1 - (1 - alpha) ** k), rel=1e-9, abs=1e-15)
    assert zs[-1, 6:8] == pytest.approx(v, abs=1e-12)         # after the transient (e^{−2π·0.2·60})
    # the filter state lags the position by the constant vT(1 − α)/α
    assert zs[-1, 8:10] == pytest.approx(p0 + v * (n - 1) * T - v * T * (1 - alpha) / alpha, abs=1e-12)


def test_heading_rate_is_a_wrapped_difference_and_outputs_follow_the_definitions():
    m = ControlOrientedModel(MAMBA)
    T, w = 0.1, 1.3                                           # rad/s, crossing ±π
    sens = SampledSensors(m, period=T, velocity="finite_difference", interval=0.1, speed="relative_speed",
                          current=(0.01, 0.005), epsilon=0.1)
    raw = 2.9 + w * T * np.arange(20)
    wrapped = (raw + np.pi) % (2 * np.pi) - np.pi             # the plant reports a wrapped angle
    zs, ys = _step_sensors(sens, [_co_state(m, th, (0.0, 0.0)) for th in wrapped])
    assert zs[0, 3] == 0.0
    assert zs[1:, 3] == pytest.approx(np.full(19, w), rel=1e-12)
    # outputs at θ = θ_N = π/2, ṗ = (0.04, −0.015), v_c = (0.01, 0.005): ṗ − v_c = (0.03, −0.02)
    z = np.zeros(len(sens.discrete_state_names))
    z[1] = z[2] = np.pi / 2
    z[4:6] = (1.0, 2.0)
    z[6:8] = (0.04, -0.015)
    u = {"plant_state": _co_state(m, 0.0, (0.0, 0.0))}
    y = sens.outputs(0.0, None, u, z)
    assert y["speed_forward_rel"] == pytest.approx(np.sqrt(0.0013), rel=1e-15)        # (4.17)
    assert y["v_rel"] == pytest.approx([-0.02, -0.03], abs=1e-15)                     # R_θNᵀ(ṗ − v_c)
    assert y["guidance_position"] == pytest.approx([1.0, 2.1], abs=1e-15)             # (3.2)
    assert y["position"].tolist() == [1.0, 2.0] and y["theta_head"] == np.pi / 2
    def held(b):                                 # the same measurements in another block's (longer) state
        zb = np.zeros(len(b.discrete_state_names))
        zb[:10] = z[:10]
        return zb
    fwd_s = SampledSensors(m, speed="v_t_rel", current=(0.01, 0.005))
    fwd = fwd_s.outputs(0.0, None, u, held(fwd_s))
    assert fwd["speed_forward_rel"] == pytest.approx(-0.02, abs=1e-15)               # [cos θ, sin θ]·(ṗ − v_c)
    head_s = SampledSensors(m, head_frame_speed=True, current=(0.01, 0.005))
    head = head_s.outputs(0.0, None, u, held(head_s))
    assert head["v_rel"] == pytest.approx([np.sqrt(0.0013), 0.0], abs=1e-15)          # (4.16)/(4.17)
    # the raw kernel writes the outputs concatenated in output_names order
    y = np.empty(10)
    sensors_outputs(0.0, np.zeros(0), z, np.zeros(0), sens.compiled().params, y)
    assert y[6:8].tolist() == [1.0, 2.0] and y[5] == 0.0


# ------------------------------------------------------------ the counter-based generator
_M64 = (1 << 64) - 1


def _splitmix64_reference(state, n):
    """Vigna's splitmix64.c in Python integers: the n-th output from ``state``."""
    z = (state + n * 0x9E3779B97F4A7C15) & _M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
    return z ^ (z >> 31)


def test_splitmix64_matches_the_published_reference_outputs():
    published = {1234567: [6457827717110365317, 3203168211198807973, 9817491932198370423,
                           4593380528125082431, 16408922859458223821],
                 0: [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]}
    for seed, outs in published.items():
        assert [_splitmix64_reference(seed, n) for n in range(1, len(outs) + 1)] == outs
        assert [int(splitmix64(np.uint64(seed), np.uint64(n))) for n in range(1, len(outs) + 1)] == outs


@pytest.mark.parametrize("seed", [0, 7, 2 ** 40 + 3, 2 ** 64 - 1])
def test_counter_uniform_is_the_documented_hash(seed):
    for k, j in ((0, 0), (1, 0), (0, 1), (123456, 3), (2 ** 33, 2)):
        h = _splitmix64_reference(_splitmix64_reference(_splitmix64_reference(seed, 1), k + 1), j + 1)
        assert counter_uniform(np.uint64(seed), k, j) == ((h >> 11) + 0.5) * 2.0 ** -53


def test_counter_normal_statistics_and_reproducibility():
    seed = np.uint64(2017)
    n = 50_000
    draws = np.array([[counter_normal(seed, k, j) for j in range(4)] for k in range(n)])
    flat = draws.ravel()
    assert abs(flat.mean()) < 5 / np.sqrt(flat.size)                       # 5σ
    assert flat.var() == pytest.approx(1.0, abs=5 * np.sqrt(2 / flat.size))
    assert np.mean(np.abs(flat) < 1.0) == pytest.approx(0.682689, abs=0.005)
    assert abs(np.mean(flat ** 3)) < 5 * np.sqrt(15 / flat.size)          # symmetric
    corr = np.corrcoef(draws.T)                                             # components (incl. a Box–Muller pair)
    assert np.max(np.abs(corr - np.eye(4))) < 5 / np.sqrt(n)
    lag = np.corrcoef(draws[1:, 0], draws[:-1, 0])[0, 1]                   # successive samples
    assert abs(lag) < 5 / np.sqrt(n)
    u = np.array([counter_uniform(seed, k, 0) for k in range(n)])
    assert 0.0 < u.min() and u.max() < 1.0
    assert u.mean() == pytest.approx(0.5, abs=5 * np.sqrt(1 / 12 / n))
    assert u.var() == pytest.approx(1 / 12, abs=5 * np.sqrt(1 / 180 / n))
    # a pure function of (seed, k, j): the same numbers in any order, different for another seed
    assert [counter_normal(seed, k, 1) for k in (99, 3, 99)] == [draws[99, 1], draws[3, 1], draws[99, 1]]
    assert counter_normal(np.uint64(2018), 5, 0) != draws[5, 0]


def test_sensor_noise_is_the_counter_normal_of_seed_and_sample():
    """p_x += σ_p n₀, p_y += σ_p n₁, θ += σ_θ n₂, θ_N += σ_θ n₃ with n_j = counter_normal(seed, k, j),
    whatever happened before (no hidden state); negative seeds are taken modulo 2⁶⁴."""
    m = ControlOrientedModel(MAMBA)
    sp, sa = 0.01, 0.02
    states = [_co_state(m, 0.1 * k, (0.5 * k, -0.2 * k)) for k in range(30)]
    for seed in (3, -1):
        sens = SampledSensors(m, period=0.1, position_noise=sp, angle_noise=sa, seed=seed)
        zs, _ = _step_sensors(sens, states)
        s64 = np.uint64(seed % 2 ** 64)
        for k, z in enumerate(zs):
            n = [counter_normal(s64, k, j) for j in range(4)]
            assert z[4] == 0.5 * k + sp * n[0] and z[5] == -0.2 * k + sp * n[1]
            assert z[1] == 0.1 * k + sa * n[2] and z[2] == 0.1 * k + sa * n[3]
    # sample k's noise does not depend on the history: restart from a state taken at k = 7
    sens = SampledSensors(m, period=0.1, position_noise=sp, angle_noise=sa, seed=3)
    zs, _ = _step_sensors(sens, states)
    z = sens.update(0.0, None, {"plant_state": states[7]}, zs[6])
    assert np.array_equal(z, zs[7])
    noiseless = SampledSensors(m, period=0.1)
    assert _step_sensors(noiseless, states[:3])[0][2, 4] == 1.0


def test_py_hypot_is_pythons_math_hypot_bit_for_bit():
    import math
    rng = np.random.default_rng(3)
    a = rng.normal(size=20_000) * 10.0 ** rng.uniform(-200, 200, 20_000)
    b = rng.normal(size=20_000) * 10.0 ** rng.uniform(-200, 200, 20_000)
    small = rng.normal(size=(20_000, 2)) * 0.03
    for x, y in list(zip(a, b)) + [tuple(r) for r in small]:
        assert py_hypot(x, y) == math.hypot(x, y)
    specials = [0.0, -0.0, 5e-324, 1e-310, 3.0, 1.7e308, math.inf, -math.inf, math.nan]
    for x in specials:
        for y in specials:
            r, e = py_hypot(x, y), math.hypot(x, y)
            assert r == e or (math.isnan(r) and math.isnan(e)), (x, y)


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
    held = np.interp(t_s + 0.25, r.t, r.discrete[:, loop.discrete_state_names.index("controller.held.y")])
    assert held == pytest.approx(exact.sol(t_s)[0], abs=1e-6)          # y(t_k) held over [t_k, t_k+1)
    ys = r.discrete[:, loop.discrete_state_names.index("controller.held.y")]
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
    assert cfg["hardware"]["sensor_period"] == 0.1 and cfg["solver"]["method"] == "RK45"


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
