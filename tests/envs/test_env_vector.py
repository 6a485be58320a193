"""The vector environment: one batched compiled call, the same trajectories as single environments."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
import uwsnake.envs  # noqa: E402,F401
from uwsnake.envs.vector import UWSnakeVectorEnv  # noqa: E402


@pytest.mark.parametrize("env_id, n_act", [("uwsnake/Swim-v0", 9), ("uwsnake/PathFollowing-v0", 2)])
def test_vector_equals_single_envs_and_autoresets(env_id, n_act):
    """Robot i of a vector env reset with seed s follows, bit for bit, a single env reset with
    seed s + i (same actions); after its last step it starts a new episode (NEXT_STEP autoreset)."""
    steps = 12
    # Swim with the action of the learning example (its batched module is compiled once for both)
    opts = {"paths": ["line", "circle"]} if "Path" in env_id else {"action": "offsets"}
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", episode_steps=steps,
                       workers=2, **opts)
    single = gym.make(env_id, episode_steps=steps, **opts).unwrapped
    acts = np.random.default_rng(1).uniform(-1, 1, size=(steps + 2, 3, n_act)).astype(np.float32)
    ov, _ = vec.reset(seed=20)
    o1, _ = single.reset(seed=21)
    assert np.array_equal(ov[1], o1)
    for k in range(steps):
        ov, rv, tv, trv, _ = vec.step(acts[k])
        o1, r1, t1, tr1, _ = single.step(acts[k, 1])
        assert np.array_equal(ov[1], o1) and rv[1] == r1 and tv[1] == t1 and trv[1] == tr1
    assert trv.all()                                  # every episode truncated at episode_steps
    ov, rv, tv, trv, _ = vec.step(acts[steps])        # the autoreset step
    assert np.all(rv == 0) and not tv.any() and not trv.any()
    first, _ = single.reset()                         # a reset continues the env's random stream
    assert ov.shape == (3, single.observation_space.shape[0]) and np.isfinite(ov).all()
    assert np.array_equal(ov[1], first)
    ov2, rv2, *_ = vec.step(acts[steps + 1])
    assert np.all(rv2 != 0)
    o1, r1, *_ = single.step(acts[steps + 1, 1])      # the new episode starts afresh (nothing carried over)
    assert np.array_equal(ov2[1], o1) and rv2[1] == r1
    vec.close()


def test_vector_rejects_bad_sizes():
    from uwsnake.envs.core import EnvConfigError
    with pytest.raises(EnvConfigError, match="num_envs = 0"):
        UWSnakeVectorEnv("uwsnake/Swim-v0", 0)
