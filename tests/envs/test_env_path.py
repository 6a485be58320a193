"""uwsnake/PathFollowing-v0 and ObstacleAvoidance-v0, the reference policies and evaluate-policy."""

import math

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
import uwsnake.envs  # noqa: E402,F401
from gymnasium.utils.env_checker import check_env  # noqa: E402

from uwsnake.cli import main  # noqa: E402
from uwsnake.envs.core import EnvConfigError  # noqa: E402
from uwsnake.envs.policies import evaluate, make_policy  # noqa: E402

LINES = dict(paths=["line"], episode_steps=300)


@pytest.fixture(scope="module")
def pf():
    env = gym.make("uwsnake/PathFollowing-v0", render_mode="rgb_array", **LINES).unwrapped
    yield env
    env.close()


def test_check_env_path_following(pf):
    check_env(pf, skip_render_check=False)


def test_check_env_obstacle_avoidance():
    check_env(gym.make("uwsnake/ObstacleAvoidance-v0", episode_steps=50).unwrapped)


def test_seeding_bit_for_bit_and_paths_per_episode():
    env = gym.make("uwsnake/PathFollowing-v0", paths=["line", "circle"], episode_steps=40).unwrapped
    acts = np.random.default_rng(2).uniform(-1, 1, size=(25, 2))
    runs = []
    for seed in (7, 7, 8):
        obs, info = env.reset(seed=seed)
        traj = [obs] + [env.step(a)[0] for a in acts]
        runs.append((np.array(traj), info["path"], info["current"]))
    assert np.array_equal(runs[0][0], runs[1][0]) and runs[0][1] == runs[1][1]
    assert runs[0][1] != runs[2][1] and runs[0][2] != runs[2][2]
    kinds = {env.reset(seed=s)[1]["path"]["kind"] for s in range(12)}
    assert kinds == {"line", "circle"}


def test_progress_on_a_line_sums_to_the_along_track_displacement(pf):
    """On a line the tangent (4.7) is constant, so Σ progress·Δt is the CM's along-track
    displacement exactly; the reward is progress − w |e| with e the exact signed distance."""
    obs, info = pf.reset(seed=3)
    t = np.array([math.cos(pf.path.direction), math.sin(pf.path.direction)])
    p0 = pf._measured[1].copy()
    total, w = 0.0, pf.opts["cross_track_weight"]
    for _ in range(40):
        obs, r, term, trunc, inf = pf.step(np.array([0.2, 0.5]))
        total += inf["progress"] * pf.stepper.dt
        assert r == pytest.approx(inf["progress"] - w * abs(inf["cross_track"]), abs=1e-12)
        assert obs[0] == pytest.approx(pf.path.h(pf._measured[1]), abs=1e-12)
    assert total == pytest.approx(float(np.dot(pf._measured[1] - p0, t)), rel=1e-9, abs=1e-12)
    assert total > 0.25         # 4 s from rest at several cm/s, the line up to 30° off the heading


def test_ilos_converges_and_beats_random(pf):
    """ILOS + orientation control (Chapter 3) acting through (φ0, ω) reaches the line (it starts
    up to 1 m off) and earns more than random actions on the same seeded episodes."""
    ilos = make_policy("ilos")
    r_ilos = evaluate(pf, ilos, episodes=2, seed=0)
    final = abs(pf._measured[2])
    r_rand = evaluate(pf, make_policy("random"), episodes=2, seed=0)
    assert final < 0.25
    assert r_ilos.mean() > r_rand.mean()


def test_vhc_converges_through_the_cascade_references():
    """The Chapter 4 controller as a policy (action = "heading_speed"): the vector field
    (4.13)-(4.15) with the current observer (4.10) sets θ_ref and v_ref every 0.1 s for the
    environment's heading (4.5) and speed (4.6) control. In a 3 cm/s current, starting 0.8-1 m off
    a line and a circle, it closes most of the distance within the 60 s episode (what is left is
    the CM's sway with the gait and the approach's overshoot), and earns more than random references."""
    env = gym.make("uwsnake/PathFollowing-v0", action="heading_speed", paths=["line", "circle"],
                   line_offset=(0.8, 1.0), current_speed=(0.03, 0.03)).unwrapped
    check_env(env)                             # the action mode passes Gymnasium's checker too
    vhc = make_policy("vhc")
    kinds, returns = set(), []
    for seed in (0, 2):                        # a circle and a line
        obs, info = env.reset(seed=seed)
        vhc.reset(env, seed=seed)
        kinds.add(info["path"]["kind"])
        errors, total, done = [], 0.0, False
        while not done:
            obs, r, term, trunc, step_info = env.step(vhc(obs))
            errors.append(abs(step_info["cross_track"]))
            total += r
            done = term or trunc
        assert trunc and not term
        assert max(errors[-100:]) < 0.3 * errors[0]
        returns.append(total)
    assert kinds == {"line", "circle"}
    assert np.mean(returns) > evaluate(env, make_policy("random"), episodes=2, seed=0).mean()


def test_set_based_passes_an_obstacle_on_the_path_where_ilos_collides():
    """Algorithm 1 (Chapter 6) as a policy: with an obstacle of radius 0.3 m on the line 2 m ahead,
    the set-based reference policy swims past it without a link touching it (its safe circle is the
    rim plus clearance_margin); ILOS, which has no avoidance, runs into it."""
    env = gym.make("uwsnake/ObstacleAvoidance-v0", line_offset=(0, 0), line_direction_deg=(0, 0),
                   n_obstacles=(1, 1), obstacle_distance=(2.0, 2.0), obstacle_lateral=(0, 0),
                   obstacle_radius=(0.3, 0.3), current_speed=(0, 0), episode_steps=500).unwrapped
    outcome = {}
    for name in ("set_based", "ilos"):
        policy = make_policy(name)
        obs, _ = env.reset(seed=0)
        policy.reset(env, seed=0)
        clearance, done = [], False
        while not done:
            obs, r, term, trunc, info = env.step(policy(obs))
            clearance.append(info["clearance"])
            done = term or trunc
        outcome[name] = (term, min(clearance), env._measured[1][0])
    term, c_min, x_end = outcome["set_based"]
    assert not term and c_min > 0 and x_end > 2.0 + 0.3 + 1.0       # past the obstacle, never touching it
    assert outcome["ilos"][0] and outcome["ilos"][1] < 0


def test_collision_ends_the_episode():
    env = gym.make("uwsnake/ObstacleAvoidance-v0", line_offset=(0, 0), line_direction_deg=(0, 0),
                   n_obstacles=(1, 1), obstacle_distance=(1.2, 1.2), obstacle_lateral=(0, 0),
                   obstacle_radius=(0.4, 0.4), episode_steps=400).unwrapped
    env.reset(seed=0)
    for _ in range(400):
        obs, r, term, trunc, info = env.step(np.array([0.0, 1.0]))
        if term or trunc:
            break
    assert term and info.get("collision") and info["clearance"] < 0
    assert r < -env.opts["collision_penalty"] + 1.0


def test_policy_errors_are_one_line(pf):
    pf_circle = gym.make("uwsnake/PathFollowing-v0", paths=["circle"]).unwrapped
    pf_circle.reset(seed=0)
    with pytest.raises(EnvConfigError, match="needs straight paths"):
        make_policy("ilos").reset(pf_circle)
    with pytest.raises(EnvConfigError, match="policy 'gait' is the thesis gait in uwsnake/Swim-v0"):
        make_policy("gait").reset(pf)
    with pytest.raises(EnvConfigError, match="policy 'vhc' gives the heading and speed references .* "
                                             "action = 'heading_speed'"):
        make_policy("vhc").reset(pf)
    with pytest.raises(EnvConfigError, match="POLICY = 'pid'"):
        make_policy("pid")
    with pytest.raises(EnvConfigError, match="paths = 'line'"):
        gym.make("uwsnake/PathFollowing-v0", paths="line")


def test_evaluate_policy_cli(capsys, tmp_path):
    assert main(["evaluate-policy", "PathFollowing", "random", "--episodes", "2", "--seed", "4",
                 "--option", "episode_steps=20", "--option", 'paths=["line"]']) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("uwsnake/PathFollowing-v0 random: mean return") and "±" in last
    assert main(["evaluate-policy", "Sw1m", "random"]) == 2
    assert "ENV = 'Sw1m'" in capsys.readouterr().err
    # a saved linear policy acts through the same action space
    from uwsnake.envs.policies import LinearPolicy
    f = LinearPolicy(np.zeros((2, 8)), np.array([0.0, 0.5])).save(tmp_path / "p.npz")
    assert main(["evaluate-policy", "PathFollowing", str(f), "--episodes", "1", "--option", "episode_steps=10",
                 "--option", 'paths=["circle"]']) == 0
    assert "mean return" in capsys.readouterr().out.strip().splitlines()[-1]
