"""One conformance check for every block family, closed-loop wiring errors, and failing simulations.

Every block must honour the contract of :class:`uwsnake.sim.AbstractBlock`: it declares its
states, inputs and outputs; ``outputs`` returns exactly the declared signals; ``derivatives`` and
``initial_state`` match the declared states; everything is finite at ordinary states; a block that
is not ``feedthrough`` does not read its inputs in ``outputs``; and nothing mutates its arguments.
"""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest

from uwsnake.control.joint import JointGains, joint_controller_for
from uwsnake.gaits import OffsetSchedule, SinusoidalGait, amplitude_profile
from uwsnake.models import ComplexModel, ControlOrientedModel, FluidModel
from uwsnake.params import PRESETS
from uwsnake.sim import AbstractBlock, ClosedLoop, SolverOptions, WiringError, simulate

ROBOT = PRESETS["mamba"]
SMALL = PRESETS["mamba"].with_(n_links=4)


def _perturbed(model, seed=0):
    """An ordinary, non-trivial plant state (small shape, moving)."""
    rng = np.random.default_rng(seed)
    x = np.asarray(model.initial_state(), dtype=float).copy()
    return x + rng.normal(0.0, 0.02, x.size)


def _refs(k, seed=1):
    rng = np.random.default_rng(seed)
    return {"phi_ref": rng.normal(0, 0.1, k), "dphi_ref": rng.normal(0, 0.1, k),
            "ddphi_ref": rng.normal(0, 0.1, k)}


def _complex():
    m = ComplexModel(ROBOT, current=(0.05, -0.02), position=(1.0, 2.0), heading=0.3)
    return m, {"u": np.linspace(-0.1, 0.1, m.n - 1)}


def _complex_no_fluid():
    m = ComplexModel(SMALL, fluid=FluidModel(False, False, False))
    return m, {"u": np.full(m.n - 1, 0.05)}


def _control_oriented():
    m = ControlOrientedModel(ROBOT, current=(-0.03, 0.04), position=(-1.0, 0.5), heading=-0.7)
    return m, {"u": np.linspace(-0.5, 0.5, m.n - 1)}


def _gait_lateral():
    return SinusoidalGait(0.24, amplitude_profile("lateral_undulation", 10), 2.1, 0.7), {}


def _gait_eel_offset():
    g = SinusoidalGait(0.05, amplitude_profile("eel_like", 10), 2.1, 0.7,
                       offset=OffsetSchedule(0.0, ((0.0, 5.0, 0.01),)))
    return g, {}


def _controller_complex():
    m = ComplexModel(ROBOT, current=(0.05, 0.0))
    return joint_controller_for(m, JointGains(20, 5)), {"plant_state": _perturbed(m), **_refs(m.n - 1)}


def _controller_control_oriented():
    m = ControlOrientedModel(ROBOT, current=(0.0, 0.05))
    return joint_controller_for(m, JointGains(20, 5)), {"plant_state": _perturbed(m), **_refs(m.n - 1)}


def _closed_loop():
    m = ComplexModel(SMALL, current=(0.02, 0.01))
    g = SinusoidalGait(0.2, amplitude_profile("eel_like", m.n), 2.0, 0.8)
    return ClosedLoop([g, joint_controller_for(m), m]), {}


FAMILIES = {
    "ComplexModel": _complex,
    "ComplexModel-no-fluid": _complex_no_fluid,
    "ControlOrientedModel": _control_oriented,
    "SinusoidalGait-lateral": _gait_lateral,
    "SinusoidalGait-eel-offset": _gait_eel_offset,
    "FLController-complex": _controller_complex,
    "FLController-control-oriented": _controller_control_oriented,
    "ClosedLoop": _closed_loop,
}


def _finite(value) -> bool:
    return bool(np.all(np.isfinite(np.asarray(value, dtype=float))))


@pytest.mark.parametrize("family", FAMILIES)
def test_block_conformance(family):
    block, inputs = FAMILIES[family]()
    assert isinstance(block, AbstractBlock)
    assert isinstance(block.name, str) and block.name
    for names in (block.state_names, block.input_names, block.output_names):
        assert isinstance(names, tuple) and all(isinstance(s, str) and s for s in names)
        assert len(set(names)) == len(names), f"duplicate names in {names}"
    assert set(inputs) == set(block.input_names), "test fixture must provide exactly the declared inputs"

    x0 = np.asarray(block.initial_state(), dtype=float)
    assert x0.shape == (len(block.state_names),)
    assert _finite(x0)

    for t, x in ((0.0, x0), (1.3, _perturbed(block, seed=3) if block.state_names else x0)):
        x_before, inputs_before = x.copy(), copy.deepcopy(inputs)
        out = block.outputs(t, x, inputs)
        assert isinstance(out, dict)
        assert set(out) == set(block.output_names)
        assert all(_finite(v) for v in out.values()), out
        dx = np.asarray(block.derivatives(t, x, inputs))
        assert dx.shape == (len(block.state_names),)
        assert _finite(dx)
        # pure: no argument is mutated and a second call gives the same
        np.testing.assert_array_equal(x, x_before)
        for k in inputs:
            np.testing.assert_array_equal(inputs[k], inputs_before[k])
        out2 = block.outputs(t, x, inputs)
        for k in out:
            np.testing.assert_array_equal(out2[k], out[k])
        if not block.feedthrough:
            # declared not to read u in outputs(): it must work without inputs and give the same
            out3 = block.outputs(t, x, {})
            for k in out:
                np.testing.assert_array_equal(out3[k], out[k])


@pytest.mark.parametrize("family", ["ComplexModel", "ControlOrientedModel"])
def test_model_signal_contract(family):
    """Models also expose joint coordinates (N−1 of each) and derived signals on state histories."""
    m, inputs = FAMILIES[family]()
    X = np.stack([_perturbed(m, seed=s) for s in range(4)])
    phi, dphi = m.joint_coordinates(X)
    assert phi.shape == dphi.shape == (4, m.n - 1)
    sig = m.kinematic_signals(X)
    for key in ("p_x", "p_y", "v_x", "v_y", "theta", "theta_head", "v_t", "v_n", "v_t_rel", "v_n_rel"):
        assert sig[key].shape == (4,) and _finite(sig[key]), key
    assert m.link_positions(X[0]).shape == (m.n, 2)
    assert len(m.joint_names) == m.n - 1
    # the initial state puts the straight robot where it was asked to be
    x0 = m.initial_state()
    s0 = m.kinematic_signals(x0[None, :])
    np.testing.assert_allclose([s0["p_x"][0], s0["p_y"][0], s0["theta"][0]],
                               [*m.position0, m.heading0], atol=1e-15)
    assert np.all(m.joint_coordinates(x0)[0] == 0.0)


def test_closed_loop_exposes_every_signal_and_stacks_states():
    loop, _ = _closed_loop()
    plant = loop.block("plant")
    assert set(loop.output_names) == {"phi_ref", "dphi_ref", "ddphi_ref", "u", "plant_state"}
    assert loop.state_names == tuple(f"plant.{s}" for s in plant.state_names)
    sl = loop.state_slice("plant")
    x = _perturbed(loop)
    np.testing.assert_array_equal(loop.signals(0.5, x)["plant_state"], x[sl])
    with pytest.raises(KeyError):
        loop.block("nope")


# --------------------------------------------------------------------------- wiring errors
class _Echo(AbstractBlock):
    """A feedthrough block reading one signal and writing another."""

    state_names = ()
    feedthrough = True

    def __init__(self, name, reads, writes):
        self.name, self.input_names, self.output_names = name, (reads,), (writes,)

    def outputs(self, t, x, u):
        return {self.output_names[0]: u[self.input_names[0]]}


def test_missing_producer_is_a_wiring_error():
    m = ComplexModel(SMALL)
    with pytest.raises(WiringError, match=r"block 'plant' reads signal 'u', which no block produces"):
        ClosedLoop([m])
    g = SinusoidalGait(0.2, np.ones(3), 2.0, 0.8)
    with pytest.raises(WiringError, match=r"block 'joint_control' reads signal 'plant_state'"):
        ClosedLoop([g, joint_controller_for(m)])


def test_duplicate_producer_is_a_wiring_error():
    m = ComplexModel(SMALL)
    g1 = SinusoidalGait(0.2, np.ones(3), 2.0, 0.8)
    g2 = SinusoidalGait(0.1, np.ones(3), 2.0, 0.8, name="gait_2")
    with pytest.raises(WiringError, match=r"signal 'phi_ref' is produced by both 'gait' and 'gait_2'"):
        ClosedLoop([g1, g2, joint_controller_for(m), m])


def test_duplicate_block_names_are_a_wiring_error():
    m = ComplexModel(SMALL)
    g1 = SinusoidalGait(0.2, np.ones(3), 2.0, 0.8)
    g2 = _Echo("gait", "plant_state", "other")
    with pytest.raises(WiringError, match="block names must be unique"):
        ClosedLoop([g1, g2, joint_controller_for(m), m])


def test_algebraic_loop_is_a_wiring_error():
    with pytest.raises(WiringError, match=r"algebraic loop through blocks .*a.*b"):
        ClosedLoop([_Echo("a", "sig_b", "sig_a"), _Echo("b", "sig_a", "sig_b")])
    # a "plant" with direct feedthrough u -> plant_state closes an algebraic loop with the controller
    m = ComplexModel(SMALL)
    g = SinusoidalGait(0.2, np.ones(3), 2.0, 0.8)
    with pytest.raises(WiringError, match="algebraic loop"):
        ClosedLoop([g, joint_controller_for(m), _Echo("fake_plant", "u", "plant_state")])


def test_wiring_error_is_a_value_error():
    assert issubclass(WiringError, ValueError)


def test_loop_through_a_stateful_non_feedthrough_plant_is_fine():
    m = ComplexModel(SMALL)
    g = SinusoidalGait(0.2, np.ones(3), 2.0, 0.8)
    ClosedLoop([m, joint_controller_for(m), g])  # any order


# --------------------------------------------------------------------------- failing simulations
class _TorqueFailingAfter(AbstractBlock):
    """Small constant torques until ``t_fail``, then NaN (or an exception)."""

    name = "bad_torque"
    input_names = ()
    output_names = ("u",)
    feedthrough = False

    def __init__(self, n_joints, t_fail=1.0, mode="nan"):
        self.k, self.t_fail, self.mode = n_joints, t_fail, mode

    def outputs(self, t, x, u):
        if t > self.t_fail:
            if self.mode == "raise":
                raise ValueError("torque sensor unplugged")
            return {"u": np.full(self.k, np.nan)}
        return {"u": np.full(self.k, 0.01)}


def _message_time(message: str) -> float:
    m = re.search(r"t = ([-+0-9.eE]+) s", message)
    assert m, f"no time in message {message!r}"
    return float(m.group(1))


@pytest.mark.parametrize("model_cls", [ComplexModel, ControlOrientedModel])
@pytest.mark.parametrize("method", ["RK45", "DOP853"])
def test_nan_torque_fails_the_run_but_keeps_the_data(model_cls, method):
    """The first evaluation with a non-finite derivative ends the run: status "failed", a message
    naming that time (inside the step that crossed the fault at 1 s) and the quantity, and the
    finite grid up to the last completed step (output step 0.01 s)."""
    m = model_cls(SMALL)
    r = simulate(ClosedLoop([_TorqueFailingAfter(m.n - 1), m]), 3.0, output_step=0.01,
                 solver=SolverOptions(method, backend="python"))
    assert r.status == "failed" and not r.ok
    assert "non-finite" in r.message and ("theta_dot" in r.message or "v_" in r.message)
    assert 1.0 <= _message_time(r.message) < 1.0 + 0.5        # within one solver step after the fault
    assert 0.5 < r.t[-1] <= 1.0
    assert r.states.shape == (len(r.t), len(m.state_names))
    assert np.all(np.isfinite(r.states))
    # what was kept is the real trajectory: it matches a run that never fails, up to 1 s
    ok = simulate(ClosedLoop([_TorqueFailingAfter(m.n - 1, t_fail=math.inf), m]), r.t[-1], output_step=0.01,
                  solver=SolverOptions(method, backend="python"))
    # (different end times give different step sequences: agreement to the solver tolerance 1e-5)
    np.testing.assert_allclose(r.states, ok.states[:len(r.t)], atol=2e-5)


@pytest.mark.parametrize("model_cls", [ComplexModel, ControlOrientedModel])
def test_nan_torque_with_lsoda(model_cls):
    """LSODA may take a longer step into the bad region; the run still fails with a message giving
    a time at or after the fault and keeps the finite data before it."""
    m = model_cls(SMALL)
    r = simulate(ClosedLoop([_TorqueFailingAfter(m.n - 1), m]), 3.0, output_step=0.01,
                 solver=SolverOptions("LSODA", backend="python"))
    assert r.status == "failed"
    assert "non-finite" in r.message or "failed" in r.message or "NaN" in r.message
    assert 0.5 < r.t[-1] <= 1.0
    assert _message_time(r.message) >= 1.0
    assert np.all(np.isfinite(r.states))


def test_exception_in_a_block_fails_the_run_with_its_message():
    m = ComplexModel(SMALL)
    r = simulate(ClosedLoop([_TorqueFailingAfter(m.n - 1, mode="raise"), m]), 3.0, output_step=0.01,
                 solver=SolverOptions("RK45", backend="python"))
    assert r.status == "failed"
    assert "ValueError: torque sensor unplugged" in r.message
    # the message names the time of the evaluation that raised (the fault starts at 1 s) ...
    assert _message_time(r.message) >= 1.0
    # ... and the last completed step, before it
    last = float(re.search(r"last completed step at ([-+0-9.eE]+) s", r.message).group(1))
    assert last <= 1.0 and r.t[-1] <= last + 1e-12
    assert 0.0 < r.t[-1] <= 1.0
    assert np.all(np.isfinite(r.states))


def test_non_finite_initial_state_fails_immediately():
    m = ComplexModel(SMALL)
    x0 = m.initial_state()
    x0[0] = np.nan
    r = simulate(ClosedLoop([_TorqueFailingAfter(m.n - 1), m]), 1.0, x0=x0)
    assert r.status == "failed"
    assert "initial state" in r.message and "plant.theta_1" in r.message
    assert len(r.t) == 1
