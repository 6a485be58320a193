"""Gaits (1.3)/(2.44), amplitude profiles g(i), offset schedules, and the mappings of Props. 2.1 and 2.2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwsnake.gaits import (OffsetSchedule, SinusoidalGait, amplitude_profile, joint_amplitude_complex,
                           joint_amplitude_control_oriented)

# Table 2.4, as printed: (case, θ_max deg, α_comp deg, α_simp cm, ω deg/s, δ deg).
# α_comp is printed with 3 significant digits except 6.84 and 10.35; compare to the printed decimals.
TABLE_2_4 = [
    (1, 10, "6.84", "2.94", 120, 40),
    (2, 20, "13.7", "5.79", 120, 40),
    (3, 30, "20.5", "8.46", 120, 40),
    (4, 20, "13.7", "5.79", 80, 40),
    (5, 20, "13.7", "5.79", 100, 40),
    (6, 20, "10.35", "5.95", 120, 30),
    (7, 20, "16.9", "5.58", 120, 50),
]
L_MAMBA = 0.18  # m, Table 2.3


def _decimals(printed: str) -> int:
    return len(printed.split(".")[1])


@pytest.mark.parametrize("case, theta_max, a_comp, a_simp, omega, delta", TABLE_2_4, ids=[f"case{c[0]}" for c in TABLE_2_4])
def test_amplitude_mappings_reproduce_table_2_4(case, theta_max, a_comp, a_simp, omega, delta):
    """Prop. 2.1 (2.37) α = 2 sin(δ/2) θ_max and Prop. 2.2 (2.43) a = 2l cos(δ/2) sin θ_max, rounded
    like the table (ω does not enter)."""
    alpha = joint_amplitude_complex(math.radians(theta_max), math.radians(delta))
    a = joint_amplitude_control_oriented(math.radians(theta_max), math.radians(delta), L_MAMBA)
    assert f"{math.degrees(alpha):.{_decimals(a_comp)}f}" == a_comp
    assert f"{100 * a:.{_decimals(a_simp)}f}" == a_simp


@pytest.mark.parametrize("theta_max_deg, delta_deg", [(10, 40), (20, 30), (35, 50)])
def test_prop_2_1_is_the_exact_joint_amplitude_of_the_serpenoid(theta_max_deg, delta_deg):
    """For link angles θ_i = θ_max sin(Ωt + (i−1)Δ) (2.34), the joint angles φ_i = θ_{i+1} − θ_i (2.1)
    oscillate with exactly the amplitude (2.37). Sampled over one period on a fine grid (10^5 points,
    so the sampled maximum is within ~1e-9 relative of the true one)."""
    th, dl = math.radians(theta_max_deg), math.radians(delta_deg)
    t = np.linspace(0.0, 2 * math.pi, 100_001)
    phi = th * np.sin(t + dl) - th * np.sin(t)
    assert phi.max() == pytest.approx(joint_amplitude_complex(th, dl), rel=1e-8)


@pytest.mark.parametrize("theta_max_deg, rel", [(10, 1e-3), (20, 3e-3), (45, 2e-2)])
def test_prop_2_2_approximates_the_prismatic_joint_amplitude(theta_max_deg, rel):
    """The exact joint distance (2.39) l sin θ_{i+1} + l sin θ_i has nearly the amplitude (2.43); the
    approximation is good below 20° and degrades gracefully up to 45° (Remark 2.8)."""
    th, dl, l = math.radians(theta_max_deg), math.radians(40.0), L_MAMBA / 2
    t = np.linspace(0.0, 2 * math.pi, 100_001)
    phi = l * np.sin(th * np.sin(t + dl)) + l * np.sin(th * np.sin(t))
    a = joint_amplitude_control_oriented(th, dl, L_MAMBA)
    assert phi.max() == pytest.approx(a, rel=rel)
    assert phi.max() >= a  # (2.41) underestimates the composed sine slightly


# --------------------------------------------------------------------------- profiles g(i)
def test_named_amplitude_profiles():
    n = 10
    i = np.arange(1, n)
    np.testing.assert_array_equal(amplitude_profile("lateral_undulation", n), np.ones(n - 1))
    np.testing.assert_allclose(amplitude_profile("eel_like", n), (n - i) / (n + 1))
    np.testing.assert_allclose(amplitude_profile("eel_like", n)[[0, -1]], [9 / 11, 1 / 11])
    np.testing.assert_allclose(amplitude_profile("exponential", n), np.exp(-0.11 * i))
    assert amplitude_profile("eel_like", 3).shape == (2,)


def test_custom_profile_list():
    g = amplitude_profile([1.0, 0.5, 0.25], 4)
    np.testing.assert_array_equal(g, [1.0, 0.5, 0.25])
    assert g.dtype == float


@pytest.mark.parametrize("bad", [[1.0, 0.5], [1.0] * 4, [[1.0, 0.5, 0.2]]])
def test_custom_profile_of_wrong_length_raises(bad):
    with pytest.raises(ValueError, match=r"gait\.scaling = .*a list must have N-1 = 3 finite numbers"):
        amplitude_profile(bad, 4)


def test_custom_profile_with_nan_raises():
    with pytest.raises(ValueError, match=r"gait\.scaling .*finite"):
        amplitude_profile([1.0, math.nan, 0.2], 4)


def test_unknown_profile_name_raises():
    with pytest.raises(ValueError, match=r"gait\.scaling = 'serpentine': must be one of lateral_undulation, "
                                         r"eel_like, exponential or a list of 9 numbers"):
        amplitude_profile("serpentine", 10)


# --------------------------------------------------------------------------- gait block
def make_gait(offset=OffsetSchedule()):
    return SinusoidalGait(0.3, amplitude_profile("eel_like", 6), 2.1, 0.6, offset=offset)


def test_gait_references_follow_1_3():
    gait = make_gait(OffsetSchedule(0.05))
    t = 1.37
    out = gait.outputs(t, np.zeros(0), {})
    i = np.arange(1, 6)
    g = (6 - i) / 7
    np.testing.assert_allclose(out["phi_ref"], 0.3 * g * np.sin(2.1 * t + (i - 1) * 0.6) + 0.05, atol=1e-15)
    np.testing.assert_allclose(gait.references(np.array([t]))[0], out["phi_ref"], atol=1e-15)


def test_gait_rates_are_derivatives_of_the_reference():
    """(2.49): φ̇_ref and φ̈_ref are the time derivatives of φ_ref (central differences, h = 1e-5,
    truncation error ~h²·ω³α ≈ 1e-10, rounding ~1e-11)."""
    gait = make_gait(OffsetSchedule(-0.1))
    h = 1e-5
    for t in (0.0, 0.8, 3.3):
        o = gait.outputs(t, np.zeros(0), {})
        om, op = gait.outputs(t - h, np.zeros(0), {}), gait.outputs(t + h, np.zeros(0), {})
        np.testing.assert_allclose((op["phi_ref"] - om["phi_ref"]) / (2 * h), o["dphi_ref"], atol=1e-8)
        np.testing.assert_allclose((op["dphi_ref"] - om["dphi_ref"]) / (2 * h), o["ddphi_ref"], atol=1e-8)


def test_wave_travels_from_head_to_tail():
    """Phase convention (1.3): joint i+1 leads joint i by δ, so joint i repeats joint i+1's motion δ/ω
    later — the wave runs towards the tail (link 1), which makes the robot swim head first."""
    gait = SinusoidalGait(0.3, np.ones(5), 2.0, 0.5)
    t = np.linspace(0.0, 4.0, 41)
    ref = gait.references(t)
    later = gait.references(t + 0.5 / 2.0)
    np.testing.assert_allclose(later[:, :-1], ref[:, 1:], atol=1e-14)


def test_offset_schedule_and_breakpoints():
    sched = OffsetSchedule(0.0, ((40.0, 70.0, 0.04), (130.0, 160.0, -0.04), (60.0, 65.0, 0.1)))
    assert sched(10.0) == 0.0
    assert sched(40.0) == 0.04                  # start included
    assert sched(62.0) == 0.1                   # later segments win where they overlap
    assert sched(70.0) == 0.0                   # end excluded
    assert sched(150.0) == -0.04
    np.testing.assert_array_equal(sched.values(np.array([10.0, 40.0, 62.0, 70.0, 150.0])),
                                  [0.0, 0.04, 0.1, 0.0, -0.04])
    assert sched.switch_times() == [40.0, 60.0, 65.0, 70.0, 130.0, 160.0]
    gait = make_gait(sched)
    assert gait.breakpoints(0.0, 100.0) == [40.0, 60.0, 65.0, 70.0]
    assert gait.breakpoints(40.0, 70.0) == [60.0, 65.0]   # open interval
    # the offset shifts φ_ref only; the rates (2.49) assume piecewise-constant φ0
    o0, o1 = make_gait().outputs(62.0, np.zeros(0), {}), gait.outputs(62.0, np.zeros(0), {})
    np.testing.assert_allclose(o1["phi_ref"] - o0["phi_ref"], 0.1, atol=1e-15)
    np.testing.assert_array_equal(o1["dphi_ref"], o0["dphi_ref"])
    np.testing.assert_array_equal(o1["ddphi_ref"], o0["ddphi_ref"])
