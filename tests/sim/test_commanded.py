"""Commanded accelerations (uwsnake.sim.kernel.Command; docs/kernels.md, "Commanded accelerations"):
where a feedback-linearising joint law drives the very model it was built for, the fused
right-hand side takes the model's closed form of the law's accelerations instead of solving the
model for the law's torques. It must equal the block-by-block evaluation to round-off, keep the
logged torques, and be off wherever the cancellation is not exact."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from uwsnake.control.joint import FeedbackLinearizingJointController  # noqa: E402
from uwsnake.envs.blocks import RewardMeter  # noqa: E402
from uwsnake.gaits import SinusoidalGait, amplitude_profile  # noqa: E402
from uwsnake.models import ComplexModel, ControlOrientedModel  # noqa: E402
from uwsnake.models.complex import complex_terms_dense  # noqa: E402
from uwsnake.models.hydrodynamics import FluidModel  # noqa: E402
from uwsnake.params import PRESETS  # noqa: E402
from uwsnake.sensors import IdealSensors  # noqa: E402
from uwsnake.sim import ClosedLoop  # noqa: E402
from uwsnake.sim.fuse import fuse  # noqa: E402

P = PRESETS["mamba"]
PAIR = (("joint_control", "plant"),)


def _loop(plant, believed=None, extra=()):
    gait = SinusoidalGait(0.3, amplitude_profile("lateral_undulation", P.n_links), 2.0, 0.7)
    return ClosedLoop([gait, FeedbackLinearizingJointController(believed or plant), plant, *extra])


def _states(loop, rng, k=4):
    x0 = loop.initial_state()
    for _ in range(k):
        yield x0 + rng.normal(0.0, 0.4, x0.size)


def _close(a, b):
    """Equal to round-off: the two forms differ by the order of a few O(N) sums."""
    scale = max(1.0, float(np.abs(b).max()))
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale)


MODELS = {
    "complex, O(N) terms": lambda: ComplexModel(P, current=(0.03, -0.02)),
    "complex, dense terms (added mass)": lambda: ComplexModel(P, current=(0.03, -0.02),
                                                              fluid=FluidModel(added_mass=True)),
    "control-oriented": lambda: ControlOrientedModel(P, current=(0.03, -0.02)),
}


@pytest.mark.parametrize("kind", list(MODELS))
def test_commanded_rhs_equals_the_blocks_and_keeps_the_torques(kind):
    rng = np.random.default_rng(11)
    plant = MODELS[kind]()
    if isinstance(plant, ComplexModel):          # both forms of the shared term are exercised
        assert bool(complex_terms_dense(plant.kernel().params)) == ("dense" in kind)
    loop = _loop(plant)
    f = fuse(loop)
    assert f.layout.commanded == PAIR
    assert "commanded accelerations for plant" in f.source
    for x in _states(loop, rng):
        _close(f.derivatives(0.8, x), loop.derivatives(0.8, x))
        # the signals (logging, observations) still carry the law's torques, bit for bit
        np.testing.assert_array_equal(f.signals(0.8, x)["u"], loop.signals(0.8, x)["u"])


@pytest.mark.parametrize("kind", ["complex, O(N) terms", "control-oriented"])
def test_commanded_joint_accelerations_follow_the_pd_law(kind):
    """The closed form makes φ̈ = ū of (2.47) exactly, as (2.45)/(2.46) intend."""
    rng = np.random.default_rng(2)
    plant = MODELS[kind]()
    loop = _loop(plant)
    f = fuse(loop)
    law = loop.block("joint_control")
    n = plant.n
    for x in _states(loop, rng, 2):
        sig = loop.signals(0.3, x)
        dx = f.derivatives(0.3, x)
        if isinstance(plant, ComplexModel):
            phi, dphi, ddphi = np.diff(x[:n]), np.diff(x[n + 2:2 * n + 2]), np.diff(dx[n + 2:2 * n + 2])
        else:
            k = n - 1
            phi, dphi, ddphi = x[:k], x[k + 3:2 * k + 3], dx[k + 3:2 * k + 3]
        ubar = sig["ddphi_ref"] - law.gains.kd * (dphi - sig["dphi_ref"]) - law.gains.kp * (phi - sig["phi_ref"])
        np.testing.assert_allclose(ddphi, ubar, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(ubar).max()))


def test_commanded_is_off_where_the_cancellation_is_not_exact():
    rng = np.random.default_rng(5)
    plant = ComplexModel(P, current=(0.03, -0.02))
    # a controller that believes another robot: its torques do not realise its own accelerations
    believed = ComplexModel(P.with_(link_mass=1.3 * P.link_mass), current=(0.03, -0.02))
    mismatch = _loop(plant, believed)
    # a second reader of the torques (the environments' power meter)
    metered = _loop(plant, extra=[IdealSensors(plant, speed="v_t_rel"), RewardMeter(plant)])
    for loop in (mismatch, metered):
        f = fuse(loop)
        assert f.layout.commanded == ()
        assert "commanded accelerations for" not in f.source
        for x in _states(loop, rng, 2):
            np.testing.assert_array_equal(f.derivatives(0.5, x), loop.derivatives(0.5, x))
