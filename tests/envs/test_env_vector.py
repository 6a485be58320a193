"""The vector environment: one batched compiled call, the same trajectories as single environments."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
import uwsnake.envs  # noqa: E402,F401
from uwsnake.envs.vector import UWSnakeVectorEnv  # noqa: E402


@pytest.mark.parametrize("env_id, n_act, opts", [
    ("uwsnake/Swim-v0", 9, {"action": "offsets"}),    # the learning example's (its batched module compiled once)
    ("uwsnake/PathFollowing-v0", 2, {"paths": ["line", "circle"]}),
    # the batched rows of every path kind (the expression path evaluated for its robots together), the
    # cascade's references and the observer's estimate; obstacles and their clearance
    ("uwsnake/PathFollowing-v0", 2, {"paths": ["implicit", "circle", "line"], "action": "heading_speed",
                                     "observe_current_estimate": True}),
    ("uwsnake/ObstacleAvoidance-v0", 2, {"obstacle_distance": (0.9, 1.4), "obstacle_lateral": (-0.6, 0.6)}),
    # torques large enough to end episodes at the divergence guard: a failed period's observation and reward
    ("uwsnake/Swim-v0", 9, {"action": "torque", "max_torque": 20.0}),
])
def test_vector_equals_single_envs_and_autoresets(env_id, n_act, opts):
    """Robot i of a vector env reset with seed s follows, bit for bit, a single env reset with
    seed s + i (same actions); after its last step it starts a new episode (NEXT_STEP autoreset)."""
    steps = 12
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", episode_steps=steps,
                       workers=2, **opts)
    singles = [gym.make(env_id, episode_steps=steps, **opts).unwrapped for _ in range(3)]
    acts = np.random.default_rng(1).uniform(-1, 1, size=(steps + 2, 3, n_act)).astype(np.float32)
    ov, _ = vec.reset(seed=20)
    infos = [e.reset(seed=20 + i)[1] for i, e in enumerate(singles)]
    single = singles[1]
    o1 = single.reset(seed=21)[0]
    assert np.array_equal(ov[1], o1)
    if "Path" in env_id and "implicit" in opts["paths"]:     # robots on different kinds of path
        assert len({info["path"]["kind"] for info in infos}) > 1
    done = np.zeros(3, dtype=bool)
    failed = np.zeros(3, dtype=bool)
    for k in range(steps):
        ov, rv, tv, trv, _ = vec.step(acts[k])
        for i, e in enumerate(singles):
            if not done[i]:
                o1, r1, t1, tr1, _ = e.step(acts[k, i])
                assert np.array_equal(ov[i], o1) and rv[i] == r1 and tv[i] == t1 and trv[i] == tr1
        failed |= tv & ~done
        done |= tv | trv
    if opts.get("action") == "torque":                # failed integrations ended episodes, as in the single envs
        assert failed.any() and done.all()
        vec.close()
        return
    if "Obstacle" in env_id:                          # the clearance penalty was active (c < margin = 0.5 m)
        assert 0 < ov[:, 10].min() < 0.5 and done.all()
        vec.close()
        return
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


def test_batch_pieces_cover_the_robots_by_cost_and_change_no_result():
    """BatchStepper.advance with two threads: contiguous pieces that cover every robot once, cut at
    about equal predicted cost (previous right-hand-side counts; skipped robots cost nothing), and
    the same states as one thread integrating all robots from the same start."""
    vec = UWSnakeVectorEnv("uwsnake/Swim-v0", 8, workers=2, action="offsets")
    b = vec.batch
    vec.reset(seed=3)
    b._info[:, 2] = [40, 1, 1, 1, 1, 1, 1, 40]
    b.skip[:] = [False] * 7 + [True]
    pieces = b.pieces()
    assert pieces[0][0] == 0 and pieces[-1][1] == 8
    assert all(p[1] == q[0] for p, q in zip(pieces[:-1], pieces[1:]))
    assert pieces[0] == (0, 1) and pieces[-1][0] < 7       # robot 0 is over half the cost, robot 7 (skipped) none
    b.skip[:] = False
    assert b.pieces()[-1] == (7, 8)                          # robot 7 is over a quarter: a piece of its own
    start = [a.copy() for a in (b.x, b.z, b.t, b._info)]
    b.advance()
    threaded = b.x.copy(), b.codes.copy()
    for a, s in zip((b.x, b.z, b.t, b._info), start):
        a[:] = s
    b._run(0, b.B)
    assert np.array_equal(b.x, threaded[0]) and np.array_equal(b.codes, threaded[1])
    vec.close()
