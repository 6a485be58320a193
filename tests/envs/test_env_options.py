"""Every environment option: a bad type or value is one line naming the option (issue 14);
the Gymnasium id in a fresh interpreter; render_mode="human" under a non-interactive backend."""

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
import uwsnake.envs  # noqa: E402,F401
from uwsnake.envs.core import EnvConfigError  # noqa: E402
from uwsnake.envs.path import ObstacleAvoidanceEnv, PathFollowingEnv  # noqa: E402
from uwsnake.envs.swim import SwimEnv  # noqa: E402

#: option -> bad values (a wrong type and a wrong value); every option of every env must be here
BAD = {
    "model": ["mujoco", 3],
    "robot": ["mamba", {"n_links": 1}],
    "gait": [[30.0], {"amplitude_deg": "a"}],
    "joint_control": [3, {"kp": -1.0}],
    "solver": [{"method": "Euler"}, {"rtol": 0.0}, {"method": "LSODA"}],   # LSODA: SciPy's, not compiled
    "action": ["force", 1],
    "render_mode": ["video", 3],
    "control_period": ["0.1", 0.0, math.inf],
    "episode_steps": [True, 1.5, 0],
    "current_speed": [0.05, (0.05, 0.0), (-0.01, 0.0)],
    "current_direction_deg": ["north", (0.0, math.nan)],
    "max_torque": [None, 0.0],
    "max_offset": ["20deg", -0.1],
    "power_cost": [[0.01], -0.01],
    "frequency_range_deg_s": [(0.0, 100.0), (100.0, 30.0)],
    "speed_range": ["fast", (0.1, 0.0)],
    "vhc_control": ["table 4.1", {"k_n": -1.0}, {"heading_ref": 0.0}],
    "paths": ["line", 3, ["square"]],
    "line_offset": [(1.0,), (1.0, -1.0)],
    "line_direction_deg": [None],
    "circle_radius": [(0.0, 1.0)],
    "expressions": ["p_y", ["__import__('os')"]],
    "cross_track_weight": [-1.0],
    "observe_current_estimate": ["yes", 1],
    "observer_gain": [0.0],
    "n_obstacles": [(1.5, 2), (-1, 1)],
    "obstacle_distance": [(-1.0, 2.0)],
    "obstacle_lateral": ["left"],
    "obstacle_radius": [(0.0, 0.5)],
    "clearance_margin": [-0.1],
    "clearance_weight": ["high"],
    "collision_penalty": [math.nan],
}
CASES = [(cls, key, v) for cls in (SwimEnv, PathFollowingEnv, ObstacleAvoidanceEnv) for key in cls.defaults
         for v in BAD.get(key, [None])]


@pytest.mark.parametrize("cls,key,value", CASES, ids=[f"{c.__name__}-{k}-{i}" for i, (c, k, _) in enumerate(CASES)])
def test_every_bad_option_is_one_line_naming_it(cls, key, value):
    assert key in BAD, f"{cls.__name__} option {key!r}: add bad values to BAD"
    kw = {key: value}
    if key == "expressions":
        kw["paths"] = ["implicit"]              # the expressions are checked when implicit paths are drawn
    with pytest.raises(EnvConfigError) as err:
        cls(**kw)                               # every check runs before anything is compiled
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(cls.env_id + ": ")
    assert key in msg or (key in ("robot", "gait", "joint_control", "solver") and
                          any(k in msg for k in ("n_links", "amplitude", "kp", "method", "rtol", "table")))


def test_vector_env_options_are_checked():
    with pytest.raises(EnvConfigError, match=r"^workers = '2': must be an integer >= 1"):
        gym.make_vec("uwsnake/Swim-v0", num_envs=2, vectorization_mode="vector_entry_point", workers="2")


def test_gymnasium_id_in_a_fresh_interpreter():
    """Gymnasium >= 1.0 reads no plugin entry points: ``"uwsnake.envs:uwsnake/Swim-v0"`` (its
    ``module:id`` form) makes the environment without importing uwsnake first; the bare id then
    works in the same process."""
    code = textwrap.dedent("""
        import sys
        import gymnasium as gym
        assert "uwsnake" not in sys.modules
        try:
            gym.make("uwsnake/Swim-v0")
        except gym.error.NamespaceNotFound:
            pass
        else:
            raise SystemExit("the bare id worked without an import: declare the gymnasium.envs entry point")
        env = gym.make("uwsnake.envs:uwsnake/Swim-v0", episode_steps=2)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert gym.make("uwsnake/PathFollowing-v0", episode_steps=2).action_space.shape == (2,)
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("ok")


@pytest.fixture()
def agg():
    import matplotlib
    import matplotlib.pyplot as plt
    old = matplotlib.get_backend()
    plt.close("all")
    plt.switch_backend("Agg")
    yield plt
    plt.close("all")
    plt.switch_backend(old)


def test_human_render_under_agg_warns_once_and_opens_nothing(agg):
    env = SwimEnv(render_mode="human", action="offsets", episode_steps=3)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="cannot open a window") as rec:
        for _ in range(3):
            obs, r, term, trunc, _ = env.step(np.zeros(env.k))
        assert env.render() is None
    assert sum("cannot open a window" in str(w.message) for w in rec) == 1
    assert trunc and np.isfinite(obs).all() and agg.get_fignums() == []
    env.close()


def test_human_render_reuses_one_window(agg, monkeypatch):
    """With a backend that can show windows (faked here: Agg draws but shows nothing), every step
    redraws the same figure, and close() closes it."""
    from uwsnake.envs import render
    monkeypatch.setattr(render, "interactive_backend", lambda: True)
    env = SwimEnv(render_mode="human", action="offsets", episode_steps=3)
    env.metadata = {**env.metadata, "render_fps": 1000}
    env.reset(seed=0)
    frames = []
    for _ in range(2):
        env.step(np.zeros(env.k))
        frames.append(env._image.get_array().copy())
        assert len(agg.get_fignums()) == 1
    assert not np.array_equal(frames[0], frames[1])          # the body moved between the frames
    env.close()
    assert agg.get_fignums() == []
