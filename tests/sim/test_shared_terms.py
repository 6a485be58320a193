"""Shared terms (uwsnake.sim.kernel.Term; docs/kernels.md, "Shared terms"): the torque-free terms
of (2.18) that the complex plant and the joint law (2.46) both read are evaluated once in a fused
loop when the controller believes the plant's parameters, twice when it believes others, and the
fused right-hand side equals the block-by-block one in both cases."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from uwsnake.control.joint import FeedbackLinearizingJointController  # noqa: E402
from uwsnake.gaits import SinusoidalGait, amplitude_profile  # noqa: E402
from uwsnake.models import ComplexModel  # noqa: E402
from uwsnake.models.complex import complex_terms_term  # noqa: E402
from uwsnake.params import PRESETS  # noqa: E402
from uwsnake.sim import ClosedLoop  # noqa: E402
from uwsnake.sim.fuse import fuse, parameter_vector  # noqa: E402
from uwsnake.sim.kernel import Kernel, KernelBlock  # noqa: E402
from uwsnake.gaits import gait_outputs  # noqa: E402


def _loop(plant, believed):
    p = PRESETS["mamba"]
    gait = SinusoidalGait(0.3, amplitude_profile("lateral_undulation", p.n_links), 2.0, 0.7)
    return ClosedLoop([gait, FeedbackLinearizingJointController(believed), plant])


def _states(loop, rng, k=3):
    x0 = loop.initial_state()
    n = (x0.size - 4) // 2
    for _ in range(k):
        x = x0.copy()
        x[:n] += rng.normal(0.0, 0.3, n)
        x[n + 2:] += rng.normal(0.0, 0.5, n + 2)
        yield x


def test_plant_and_joint_law_share_one_term_and_agree_with_the_blocks():
    rng = np.random.default_rng(3)
    plant = ComplexModel(PRESETS["mamba"], current=(0.02, -0.01))
    shared = fuse(_loop(plant, plant))
    signals_src = shared.source.split("def signals(")[1].split("\ndef ")[0]
    assert len(shared.layout.terms) == 1 and signals_src.count("# shared term") == 1
    other = ComplexModel(PRESETS["mamba"].with_(link_mass=1.3 * PRESETS["mamba"].link_mass), current=(0.02, -0.01))
    mismatch = _loop(plant, other)
    apart = fuse(mismatch)
    assert len(apart.layout.terms) == 2                  # the controller keeps its own belief
    for loop, f in ((shared.loop, shared), (mismatch, apart)):
        np.testing.assert_array_equal(parameter_vector(loop), f.params)     # p without the source
        for x in _states(loop, rng):
            got, ref = f.derivatives(0.4, x), loop.derivatives(0.4, x)
            if f.layout.commanded:             # the law drives its own model: the closed form of its
                # accelerations replaces the torques and the solve (round-off; tests/sim/test_commanded.py)
                np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(ref).max()))
            else:
                np.testing.assert_array_equal(got, ref)
    # the mismatch shows: the joint law's torques differ from those computed on the plant's terms
    x = next(_states(mismatch, rng))
    u_true = shared.loop.block("joint_control").outputs(0.4, None, shared.loop.signals(0.4, x))["u"]
    u_believed = mismatch.signals(0.4, x)["u"]
    assert not np.allclose(u_true, u_believed, rtol=1e-3)


def test_joint_law_alone_computes_its_own_term():
    """The block keeps its contract on its own: inputs are the plant state and the references only,
    and its torques make φ̈ = ū on the model (the plant's derivative with those torques)."""
    rng = np.random.default_rng(5)
    m = ComplexModel(PRESETS["mamba"])
    ctrl = FeedbackLinearizingJointController(m)
    x = next(_states(ClosedLoop([SinusoidalGait(0.3, np.ones(9), 2.0, 0.7), ctrl, m]), rng))
    refs = {"phi_ref": np.zeros(9), "dphi_ref": np.zeros(9), "ddphi_ref": rng.normal(0.0, 1.0, 9)}
    u = ctrl.outputs(0.0, None, {"plant_state": x, **refs})["u"]
    n = m.n
    dx = m.derivatives(0.0, x, {"u": u})
    phi, dphi = np.diff(x[:n]), np.diff(x[n + 2:2 * n + 2])
    ubar = refs["ddphi_ref"] - ctrl.gains.kd * dphi - ctrl.gains.kp * phi
    np.testing.assert_allclose(np.diff(dx[n + 2:2 * n + 2]), ubar, rtol=1e-9, atol=1e-9)


class _BadTermBlock(KernelBlock):
    """A feedthrough block whose term names its own output (a circular definition)."""

    name = "bad"
    input_names = ("plant_state",)
    output_names = ("phi_ref", "dphi_ref", "ddphi_ref")
    output_shapes = {"phi_ref": (9,), "dphi_ref": (9,), "ddphi_ref": (9,)}

    def kernel(self) -> Kernel:
        p = ComplexModel(PRESETS["mamba"]).kernel().params
        return Kernel(np.zeros(1), gait_outputs, terms=(complex_terms_term(p, "phi_ref"),))


def test_a_term_must_name_an_input():
    with pytest.raises(ValueError, match=r"block 'bad': term complex_terms at 'phi_ref' must name an input "
                                         r"\(plant_state\)$"):
        _BadTermBlock().compiled()
