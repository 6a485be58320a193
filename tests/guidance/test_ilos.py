"""Integral LOS path following (thesis Ch. 3): guidance equilibrium, controller algebra, convergence."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from uwsnake.cli import main
from uwsnake.control.orientation import ModelBasedOrientationController
from uwsnake.guidance import IntegralLOSGuidance, StraightLine, crab_angle
from uwsnake.guidance.ilos import ilos_equilibrium
from uwsnake.params import PRESETS
from uwsnake.runner import simulate_scenario
from uwsnake.scenarios import load_scenario_data
from uwsnake.scenarios.run import RunScenario

MAMBA = PRESETS["mamba"]


@pytest.mark.parametrize("v_y", [0.05, -0.03, 0.0])
def test_guidance_equilibrium_3_17_is_an_equilibrium_of_3_16(v_y):
    """At ȳ = 0 and y_int = (3.17), θ_ref equals the crab angle (3.15) and ȳ, y_int are at rest."""
    v, d, sigma = 0.1, 0.9, 0.02
    g = IntegralLOSGuidance(StraightLine(), lookahead=d, integral_gain=sigma)
    y_eq = ilos_equilibrium(v, v_y, lookahead=d, integral_gain=sigma)
    out = g.outputs(0.0, np.array([y_eq]), {"guidance_position": (3.0, 0.0)})
    theta_eq = crab_angle(v, v_y)
    assert out["theta_ref_cmd"] == pytest.approx(theta_eq, abs=1e-14)
    assert g.derivatives(0.0, np.array([y_eq]), {"guidance_position": (3.0, 0.0)})[0] == 0.0
    # (3.16): ṗ_y = v sin θ + v̄_n,rel cos θ + V_y = 0 with v̄_n,rel = 0 at θ = θ_eq
    assert v * math.sin(theta_eq) + v_y == pytest.approx(0.0, abs=1e-15)


def test_guidance_on_a_rotated_path_is_the_rotated_guidance():
    gamma = math.radians(35.0)
    path = StraightLine((1.0, -2.0), gamma)
    g0 = IntegralLOSGuidance(StraightLine(), lookahead=1.5, integral_gain=0.03)
    g1 = IntegralLOSGuidance(path, lookahead=1.5, integral_gain=0.03)
    p_local = np.array([4.0, 0.7])
    c, s = math.cos(gamma), math.sin(gamma)
    p_world = np.array([1.0, -2.0]) + np.array([c * p_local[0] - s * p_local[1], s * p_local[0] + c * p_local[1]])
    x = np.array([2.0])
    o0 = g0.outputs(0, x, {"guidance_position": p_local})
    o1 = g1.outputs(0, x, {"guidance_position": p_world})
    assert o1["cross_track_error"] == pytest.approx(0.7)
    assert o1["theta_ref_cmd"] == pytest.approx(o0["theta_ref_cmd"] + gamma)
    assert g1.derivatives(0, x, {"guidance_position": p_world})[0] == pytest.approx(
        g0.derivatives(0, x, {"guidance_position": p_local})[0])


@pytest.mark.parametrize("scaling", ["lateral_undulation", "eel_like"])
def test_orientation_controller_gives_error_dynamics_3_12(scaling):
    """With φ = φ_ref(φ0 of (3.11)) + φ̃ in (2.33f): θ̃̈ + λ1 θ̃̇ + kθ θ̃ = λ2/(N−1) v_t,rel ēᵀφ̃."""
    from uwsnake.gaits import amplitude_profile
    rng = np.random.default_rng(3)
    n = MAMBA.n_links
    prof = amplitude_profile(scaling, n)
    amp, w, d = 0.07, math.radians(120), math.radians(40)
    k_theta = 0.5
    ctrl = ModelBasedOrientationController(k_theta=k_theta, lambda_1=MAMBA.lambda_1, lambda_2=MAMBA.lambda_2,
                                           amplitude=amp, profile=prof, frequency=w, phase_shift=d, start_time=0.0)
    for _ in range(5):
        t = rng.uniform(0, 50)
        theta, v_theta, v_rel = rng.normal(0, 0.5), rng.normal(0, 0.1), rng.uniform(0.05, 0.15)
        th_ref, dth_ref, ddth_ref = rng.normal(0, 0.5), rng.normal(0, 0.05), rng.normal(0, 0.01)
        phi0 = ctrl.outputs(t, np.zeros(0), {"theta": theta, "speed_forward_rel": v_rel, "theta_ref": th_ref,
                                             "dtheta_ref": dth_ref, "ddtheta_ref": ddth_ref})["phi0_cmd"]
        phi_ref = amp * prof * np.sin(w * t + np.arange(n - 1) * d) + phi0
        phi_err = rng.normal(0, 0.01, n - 1)
        dv_theta = -MAMBA.lambda_1 * v_theta + MAMBA.lambda_2 / (n - 1) * v_rel * np.sum(phi_ref + phi_err)  # (2.33f)
        lhs = (dv_theta - ddth_ref) + MAMBA.lambda_1 * (v_theta - dth_ref) + k_theta * (theta - th_ref)
        assert lhs == pytest.approx(MAMBA.lambda_2 / (n - 1) * v_rel * phi_err.sum(), rel=1e-9, abs=1e-12)


def _run_ilos(name, **sets):
    _, data = load_scenario_data(name, [f"{k}={v}" for k, v in sets.items()])
    sc = RunScenario.from_dict(data, name=name)
    return sc, simulate_scenario(sc)


@pytest.mark.parametrize("v_y", [0.05, -0.05])
def test_control_oriented_ilos_converges_with_the_crab_angle(v_y):
    # 320 s: with V_y < 0 the current carries the robot across the path first and it settles later
    sc, out = _run_ilos("ilos-straight-line", **{"current.velocity": f"[-0.05,{v_y}]", "duration": 320})
    r, m = out.result, out.metrics
    assert r.ok
    # the controlled point settles on the path: a few millimetres here (no body oscillation in (2.33))
    assert m["cross_track_error_max_abs"] < 0.01
    assert math.copysign(1.0, m["crab_angle_achieved"]) == -math.copysign(1.0, v_y)
    assert m["crab_angle_achieved"] == pytest.approx(m["crab_angle_predicted"], abs=math.radians(1.0))
    # the integral state approaches its equilibrium (3.17) computed with the measured speed
    y_eq = ilos_equilibrium(m["forward_speed_rel_mean"], v_y, lookahead=0.9, integral_gain=0.02)
    assert r["y_int"][-1] == pytest.approx(y_eq, rel=0.05)


def test_complex_model_ilos_converges():
    sc, out = _run_ilos("ilos-complex-lateral")
    m = out.metrics
    assert out.result.ok
    assert abs(m["cross_track_error_mean"]) < 0.05          # oscillations of a few cm about zero
    assert m["crab_angle_achieved"] < 0                      # V_y > 0 pushes left: the robot crabs to the right


def test_check_ilos_reproduces_the_section_3_5_bound(capsys):
    assert main(["check-ilos", "ilos-straight-line", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    for key in ("v_min", "v_max", "v_c_max", "sigma_max", "delta_min", "conditions_hold", "crab_angle"):
        assert key in rep
    assert rep["delta_min"] == pytest.approx(3.9, abs=0.05)   # "Δ > 3.9 m there" (DESIGN.md errata)
    assert rep["conditions_hold"] is False
    assert main(["check-ilos", "ilos-straight-line", "--json", "--set", "guidance.lookahead=4.0"]) == 0
    assert json.loads(capsys.readouterr().out)["conditions_hold"] is True
    assert main(["check-ilos", "ilos-straight-line", "--json", "--set", "guidance.integral_gain=0.04"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["sigma_ok"] is False and rep["delta_min"] is None   # no finite bound (JSON null)


@pytest.mark.parametrize("key, value, needle", [
    ("guidance.lookahead", "0", "guidance.lookahead = 0"),
    ("guidance.integral_gain", "-0.1", "guidance.integral_gain = -0.1"),
    ("guidance.kind", '"pure_pursuit"', "guidance.kind = 'pure_pursuit'"),
    ("gait.offset", "0.01", "gait.offset"),
])
def test_bad_guidance_input(capsys, key, value, needle):
    assert main(["run", "ilos-straight-line", "--set", f"{key}={value}", "--set", "duration=1"]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_hopeless_current_warns_but_runs(tmp_path, capsys):
    assert main(["run", "ilos-straight-line", "--out", str(tmp_path / "o"), "--no-plots", "--set", "duration=2",
                 "--set", "current.velocity=[-0.2,0.0]"]) == 0
    err = capsys.readouterr().err
    assert "Assumption 9" in err
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["warnings"]
