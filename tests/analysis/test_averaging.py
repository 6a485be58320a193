"""Averaging theory of Section 2.5 against numerics and against the control-oriented model."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from uwsnake.analysis.averaging import (averaged_eigenvalues, averaged_matrices, k_delta, offset_bound,
                                        optimal_phase_shift, relative_forward_speed, steady_state)
from uwsnake.cli import main
from uwsnake.gaits import amplitude_profile, joint_amplitude_control_oriented
from uwsnake.metrics import time_average
from uwsnake.models.chain import chain_matrices
from uwsnake.params import PRESETS
from uwsnake.runner import simulate_scenario
from uwsnake.scenarios import RunScenario

MAMBA = PRESETS["mamba"]
OTHER = MAMBA.with_(n_links=7, c_n=25.0, link_mass=0.9, lambda_1=3.0, lambda_2=60.0)
TABLE_2_4 = {1: (10, 120, 40), 2: (20, 120, 40), 3: (30, 120, 40), 4: (20, 80, 40), 5: (20, 100, 40),
             6: (20, 120, 30), 7: (20, 120, 50)}


def _gait(robot, scaling="lateral_undulation", theta_max=20, omega=120, delta=40):
    d = math.radians(delta)
    return dict(amplitude=joint_amplitude_control_oriented(math.radians(theta_max), d, robot.link_length),
                frequency=math.radians(omega), profile=amplitude_profile(scaling, robot.n_links), phase_shift=d)


@pytest.mark.parametrize("robot", [MAMBA, OTHER], ids=["mamba", "7-link"])
@pytest.mark.parametrize("frac", [0.0, 0.3, -0.7, 0.99])
def test_closed_form_eigenvalues_match_numerical(robot, frac):
    phi0 = frac * offset_bound(robot)
    A, _ = averaged_matrices(robot, phi0, **_gait(robot))
    num = np.sort(np.linalg.eigvals(A).real)
    assert np.allclose(np.sort(averaged_eigenvalues(robot, phi0)), num, rtol=1e-12, atol=1e-12)
    assert np.all(num < 0)                                  # (2.60) holds for |frac| < 1


def test_offset_bound_is_where_stability_is_lost():
    b = offset_bound(MAMBA)
    assert max(averaged_eigenvalues(MAMBA, 0.999 * b)) < 0
    assert max(averaged_eigenvalues(MAMBA, 1.001 * b)) > 0
    assert averaged_eigenvalues(MAMBA, b)[2] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match=r"\|phi0\| must be <"):
        steady_state(MAMBA, offset=1.01 * b, **_gait(MAMBA))


@pytest.mark.parametrize("scaling", ["lateral_undulation", "eel_like", "exponential"])
@pytest.mark.parametrize("phi0", [0.0, 0.02, -0.05])
def test_closed_form_steady_state_matches_linear_solve(scaling, phi0):
    g = _gait(MAMBA, scaling)
    cur = (-0.013, 0.021)
    A, B = averaged_matrices(MAMBA, phi0, current_body=cur, **g)
    v_num = -np.linalg.solve(A, B)
    ss = steady_state(MAMBA, offset=phi0, current_body=cur, **g)
    assert np.allclose([ss.v_t, ss.v_n, ss.v_theta], v_num, rtol=1e-11, atol=1e-14)
    assert ss.v_t_rel == pytest.approx(ss.v_t - cur[0], abs=1e-15)


def test_current_shifts_the_steady_state_but_not_the_eigenvalues():
    g = _gait(MAMBA)
    A0, B0 = averaged_matrices(MAMBA, 0.03, **g)
    A1, B1 = averaged_matrices(MAMBA, 0.03, current_body=(0.02, -0.01), **g)
    assert np.array_equal(A0, A1)                            # Remark 2.11
    shift = -np.linalg.solve(A1, B1) + np.linalg.solve(A0, B0)
    assert np.allclose(shift, [0.02, -0.01, 0.0], atol=1e-15)


@pytest.mark.parametrize("scaling", ["lateral_undulation", "eel_like"])
@pytest.mark.parametrize("delta_deg", [25.0, 40.0, 70.0])
def test_k_delta_is_the_period_average_of_f2(scaling, delta_deg):
    """(2.54): (1/2π)∫ f2 dτ = −½ α² ω k_δ, with f2 of (2.52) integrated by quadrature (φ0 = 0)."""
    n = 10
    g = amplitude_profile(scaling, n)
    d = math.radians(delta_deg)
    a = chain_matrices(n).AD_bar
    alpha, omega = 0.05, 2.0
    i = np.arange(n - 1)

    def f2(tau):
        phi = alpha * g * np.sin(tau + i * d)
        dphi = alpha * g * omega * np.cos(tau + i * d)
        return phi @ a @ dphi

    avg = quad(f2, 0, 2 * math.pi, limit=200)[0] / (2 * math.pi)
    assert avg == pytest.approx(-0.5 * alpha ** 2 * omega * k_delta(g, d), rel=1e-9)


@pytest.mark.parametrize("scaling", ["lateral_undulation", "eel_like", "exponential"])
def test_optimal_phase_shift_maximises_k_delta(scaling):
    g = amplitude_profile(scaling, 10)
    best, kbest = optimal_phase_shift(g)
    grid = np.linspace(1e-3, math.pi - 1e-3, 20001)
    assert kbest >= k_delta(g, grid).max() - 1e-9
    h = 1e-5
    assert (k_delta(g, best + h) - k_delta(g, best - h)) / (2 * h) == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("case", list(TABLE_2_4))
@pytest.mark.parametrize("scaling", ["lateral_undulation", "eel_like"])
def test_2_63_against_simulated_control_oriented_model(case, scaling):
    """Averaged relative forward speed (2.63) vs the time mean of v_t,rel over [10 s, 40 s] (current included)."""
    th, w, d = TABLE_2_4[case]
    sc = RunScenario.from_dict({"model": "control_oriented", "duration": 40.0, "output_step": 0.01,
                                "current": {"velocity": [-0.01, 0.005]},
                                "gait": {"scaling": scaling, "max_link_angle_deg": th, "frequency_deg_s": w,
                                         "phase_shift_deg": d},
                                "solver": {"method": "RK45", "rtol": 1e-8, "atol": 1e-9}})
    r = simulate_scenario(sc, block_outputs=False).result
    sim = time_average(r.t, r["v_t_rel"], 10.0, 40.0)
    g = sc.gait
    pred = relative_forward_speed(MAMBA, amplitude=g.amplitude, frequency=g.frequency, profile=g.profile,
                                  phase_shift=g.phase_shift)
    assert sim == pytest.approx(pred, rel=0.01)


def test_analyze_json(capsys):
    assert main(["analyze", "case2-control-oriented-eel-like", "--json",
                 "--set", "current.velocity=[-0.01,0.0]"]) == 0
    rep = json.loads(capsys.readouterr().out)
    for key in ("k_delta", "steady_state", "eigenvalues", "phi0_bound", "optimal_phase_shift"):
        assert key in rep
    assert len(rep["eigenvalues"]) == 3
    ss = rep["steady_state"]
    assert ss["v_t"] == pytest.approx(ss["v_t_rel"] - 0.01)
    assert ss["v_n"] == pytest.approx(0.0, abs=1e-15) and ss["v_theta"] == pytest.approx(0.0, abs=1e-15)


def test_analyze_maps_complex_joint_amplitude_through_both_propositions(tmp_path, capsys):
    # a complex-model gait given as a joint amplitude: alpha = 2 sin(delta/2) theta_max (Prop. 2.1)
    alpha = 2 * math.sin(math.radians(20)) * 20
    assert main(["analyze", "showcase", "--json"]) == 0
    by_theta = json.loads(capsys.readouterr().out)["gait"]["amplitude"]
    text = ("model = 'complex'\n[gait]\namplitude_deg = %r\nfrequency_deg_s = 120\nphase_shift_deg = 40\n" % alpha)
    p = tmp_path / "c.toml"
    p.write_text(text)
    assert main(["analyze", str(p), "--json"]) == 0
    by_alpha = json.loads(capsys.readouterr().out)["gait"]["amplitude"]
    assert by_alpha == pytest.approx(by_theta, rel=1e-12)


def test_gait_map_predicted_and_simulated(tmp_path, capsys):
    out = tmp_path / "gm"
    code = main(["gait-map", "case2-control-oriented-lateral-undulation", "--x", "amplitude=0.03,0.05",
                 "--y", "frequency_deg_s=90,120", "--simulate", "--jobs", "1", "--out", str(out),
                 "--set", "duration=20"])
    assert code == 0
    rows = (out / "gait_map.csv").read_text().splitlines()
    assert rows[0].split(",") == ["amplitude", "frequency_deg_s", "predicted_v_t_rel", "simulated_control_oriented",
                                  "simulated_complex"]
    vals = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    assert vals.shape == (4, 5)
    # the prediction scales as alpha^2 omega (Corollary 2.4)
    pred = vals[:, 2]                                        # written with 10 significant digits
    assert pred / (vals[:, 0] ** 2 * vals[:, 1]) == pytest.approx(np.full(4, pred[0] / (0.03 ** 2 * 90)), rel=1e-8)
    assert vals[:, 3] == pytest.approx(pred, rel=0.02)       # control-oriented model close to (2.63)
    assert (out / "gait_map.png").stat().st_size > 0
    assert main(["gait-map", "showcase", "--x", "amplitud=0.1:0.2:3"]) == 2
    assert "did you mean 'amplitude'" in capsys.readouterr().err
