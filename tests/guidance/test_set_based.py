"""Set-based path following with obstacle avoidance (thesis Ch. 6)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from uwsnake.cli import main
from uwsnake.guidance import StraightLine
from uwsnake.guidance.set_based import MODE_AVOID, MODE_PATH, Obstacle, SetBasedGuidance, check_layout, smoothing


def _guid(centre, r_s=1.5, r_m=2.5, path=StraightLine()):
    return SetBasedGuidance(path, [Obstacle(centre, r_s, r_m)])


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_switching_logic_on_hand_made_states(side):
    g = _guid((5.0, side * 0.75))
    # outside r_m: path following, wherever the obstacle is
    assert g.decide((1.0, 0.0)) == (MODE_PATH, 0)
    # inside r_m, in front of the obstacle and on the path: Mode 1 would drive towards it
    assert g.decide((3.0, 0.0)) == (MODE_AVOID, 0)
    # inside r_m but past the obstacle: Mode 1 leads away, so it is safe
    assert g.decide((7.0, 0.0)) == (MODE_PATH, 0)
    # on the far side of the obstacle from the path, the Mode-1 field points back across it
    assert g.decide((5.0, side * 0.75 + side * 2.0)) == (MODE_AVOID, 0)


def test_safety_test_is_the_angle_condition():
    """|θ_ref,1 − θ_o| <= π/2 ⇔ μ1 points away from the centre (non-negative radial component)."""
    g = _guid((5.0, 0.3), r_s=1.0, r_m=3.0)
    rng = np.random.default_rng(1)
    for p in rng.uniform([2.5, -2.5], [7.5, 3.0], size=(200, 2)):
        d = p - np.array([5.0, 0.3])
        if not (1.0 < np.linalg.norm(d) < 3.0):
            continue
        mu1 = g._mu(p, MODE_PATH, 0)
        expected = MODE_PATH if mu1 @ d >= 0 else MODE_AVOID
        assert g.decide(p)[0] == expected


@pytest.mark.parametrize("y_o, ccw", [(0.75, True), (-0.75, False), (0.0, False)])
def test_direction_choice_is_the_shorter_way(y_o, ccw):
    """ν of (6.4): obstacle left of the path -> counter-clockwise (pass right of it), else clockwise."""
    g = _guid((5.0, y_o))
    p = np.array([5.0, y_o - 1.5]) if ccw else np.array([5.0, y_o + 1.5])   # on the circle, on the passing side
    mu = g._mu(p, MODE_AVOID, 0)
    assert mu[0] > 0                                   # passing the obstacle in the path direction (+x)
    r = p - np.array([5.0, y_o])
    cross = r[0] * mu[1] - r[1] * mu[0]                # > 0 counter-clockwise
    assert (cross > 0) == ccw


def test_direction_choice_on_a_rotated_path():
    gamma = math.radians(60.0)
    path = StraightLine((1.0, 1.0), gamma)
    left = (1.0 + 4 * math.cos(gamma) - 0.8 * math.sin(gamma), 1.0 + 4 * math.sin(gamma) + 0.8 * math.cos(gamma))
    g = _guid(left, path=path)
    assert g._nu == (-1.0,)


def test_smoothing_function():
    assert smoothing(100.0, 0.0) == pytest.approx(1.0)
    assert smoothing(2.0, 0.0) == pytest.approx(0.5)                          # half-way after the 2 s delay
    assert smoothing(0.0, 0.0) == pytest.approx(0.5 * math.tanh(-1.6) + 0.5)
    ts = np.linspace(0, 10, 101)
    assert np.all(np.diff([smoothing(t, 0.0) for t in ts]) > 0)


def test_switch_keeps_the_output_continuous_and_blends_to_the_new_mode():
    g = _guid((5.0, 0.75))
    x, z = g.initial_state(), g.initial_discrete_state()
    u = {"position": (3.0, 0.0), "theta_head": 0.0}
    before = g.outputs(10.0, x, u, z)["theta_ref"]
    x2 = g.update(10.0, x, u, z)
    assert x2[0] == MODE_AVOID and x2[2] == 10.0 and x2[4] == 1
    assert x2[3] == pytest.approx(before)
    after = g.outputs(10.0, x, u, x2)["theta_ref"]
    target, _ = g.references((3.0, 0.0), MODE_AVOID, 0)
    f = smoothing(10.0, 10.0)
    assert after == pytest.approx(target + (1 - f) * (before - target))
    late = g.outputs(40.0, x, u, x2)["theta_ref"]
    assert late == pytest.approx(target, abs=1e-9)
    assert np.array_equal(g.update(10.1, x, u, x2), x2)                      # no switch: state unchanged


def test_layout_checks_name_the_obstacles():
    obs = [Obstacle((5, 0), 1.5, 2.5), Obstacle((6, 0.5), 1.0, 2.0)]
    with pytest.raises(ValueError, match=r"obstacles\[0\] and guidance.obstacles\[1\]: safe circles overlap"):
        check_layout(obs, (0, 0))
    with pytest.raises(ValueError, match=r"obstacles\[0\].mode_change_radius = 1.5: must be >"):
        check_layout([Obstacle((5, 0), 1.5, 1.5)], (0, 0))
    with pytest.raises(ValueError, match=r"inside the safe circle of guidance.obstacles\[0\]"):
        check_layout([Obstacle((5, 0), 1.5, 2.5)], (4.5, 0.2))


def test_bad_obstacle_input_exits_2(capsys):
    for sets, needle in ((["guidance.obstacles=[]"], "at least one"),
                         (["guidance.obstacles=[{centre=[5,0],radius=0.5,safe_radius=1}]"], "not both"),
                         (["guidance.obstacles=[{centre=[5,0],safe_radius=1,mode_change_radius=0.5}]"],
                          "mode_change_radius = 0.5"),
                         (["guidance.mode_change_radius=1.2"], "mode_change_radius = 1.2: must be > the safe radius")):
        assert main(["run", "obstacle-left", "--set", "duration=1"] + [a for s in sets for a in ("--set", s)]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err


def test_global_mode_change_radius_wins_over_the_margin():
    from uwsnake.scenarios import load_scenario_data
    from uwsnake.scenarios.run import RunScenario
    _, data = load_scenario_data("obstacle-left", ["guidance.mode_change_radius=3.0"])
    sc = RunScenario.from_dict(data)
    assert [o.mode_change_radius for o in sc.guidance.obstacles] == [3.0]


def test_closed_loop_passes_the_obstacle_with_positive_clearance(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "obstacle-on-path", "--out", str(out), "--no-plots"]) == 0
    s = json.loads((out / "summary.json").read_text())
    m = s["metrics"]
    assert m["min_clearance"] > 0                        # the CM never enters the safe circle
    assert m["n_switches"] >= 2 and len(m["switch_times"]) >= 2
    assert abs(m["cross_track_error_final"]) < 0.1      # back on the path
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    for col in ("mode", "theta_ref", "phi0", "cross_track_error", "clearance"):
        assert col in header
