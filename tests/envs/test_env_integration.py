"""How the environments integrate a control period (docs/envs.md, "Integration"): the integrator's
state carried from one period to the next, against a tight reference and against a fresh start."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
import uwsnake.envs  # noqa: E402,F401


def _run(env, actions, seed=0, fresh=False):
    """States after each period and the evaluations per period; ``fresh``: nothing carried (as each
    period started a new integration: initial-step selection, a new Jacobian)."""
    env.reset(seed=seed)
    st = env.stepper
    xs, n_rhs = [], []
    for a in actions:
        if fresh:
            st._info[4:] = 0.0
        _, _, term, _, _ = env.step(a)
        assert not term
        xs.append(st.x.copy())
        n_rhs.append(st._info[2])
    return np.array(xs), np.array(n_rhs)


def _errors(env, xs, ref):
    names = env.stepper.loop.state_names
    pos = [names.index("plant.p_x"), names.index("plant.p_y")]
    ang = [i for i, s in enumerate(names) if s.startswith("plant.theta_") and "dot" not in s]
    return np.max(np.hypot(*(xs[:, pos] - ref[:, pos]).T)), np.max(np.abs(xs[:, ang] - ref[:, ang]))


def test_carried_step_saves_evaluations_and_stays_within_the_tolerance():
    """Swim-v0 with offset actions (RK45, rtol = atol = 1e-4): the step carried over the control
    instant (at most the whole period) takes fewer evaluations than an initial-step selection at
    every period, and over 3 s the CM and link angles stay within atol of a 1e-10 reference."""
    actions = np.random.default_rng(3).uniform(-1, 1, size=(30, 9))
    env = gym.make("uwsnake/Swim-v0", action="offsets", episode_steps=30).unwrapped
    tight = gym.make("uwsnake/Swim-v0", action="offsets", episode_steps=30,
                     solver={"rtol": 1e-10, "atol": 1e-10}).unwrapped
    xs, n_carry = _run(env, actions)
    xf, n_fresh = _run(env, actions, fresh=True)
    ref, _ = _run(tight, actions)
    assert n_carry[1:].mean() < n_fresh[1:].mean()
    atol = env.stepper.solver.atol
    for x in (xs, xf):
        dp, da = _errors(env, x, ref)
        assert dp < atol and da < atol, (dp, da)


def test_rosenbrock_keeps_its_jacobian_across_control_instants():
    """PathFollowing-v0 with the cascade's references (action="heading_speed", Table 4.1's
    ε = 0.01 makes the loop stiff: an eigenvalue near −400 1/s): ROS34PW2, a W-method, keeps its
    Jacobian across the control instants, so once the start transient has passed a period costs
    fewer evaluations than the one new Jacobian (n + 1) that a fresh start builds at every period;
    the link angles and the CM stay within 10 atol of a tight RK45 reference over 4 s."""
    actions = np.zeros((40, 2))
    kw = {"action": "heading_speed", "paths": ["line"], "episode_steps": 40}
    env = gym.make("uwsnake/PathFollowing-v0", solver={"method": "ROS34PW2", "rtol": 1e-4, "atol": 1e-4}, **kw).unwrapped
    tight = gym.make("uwsnake/PathFollowing-v0", solver={"rtol": 1e-9, "atol": 1e-9}, **kw).unwrapped
    xs, n_carry = _run(env, actions)
    _, n_fresh = _run(env, actions, fresh=True)
    ref, _ = _run(tight, actions)
    n = len(env.stepper.x)
    assert n_carry[-10:].mean() < n + 1 <= n_fresh.min()
    dp, da = _errors(env, xs, ref)
    assert dp < 10 * 1e-4 and da < 10 * 1e-4, (dp, da)
