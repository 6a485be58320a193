"""Shared fixtures: robots, solver settings, simple actuation blocks and gait loops.

Helpers are handed out through fixtures (not imported from this file), so the test
modules need no package structure.
"""

from __future__ import annotations

import math
import signal
import subprocess

import numpy as np
import pytest

from uwsnake.control.joint import JointGains, joint_controller_for
from uwsnake.gaits import (SinusoidalGait, amplitude_profile, joint_amplitude_complex,
                           joint_amplitude_control_oriented)
from uwsnake.models import ComplexModel, ControlOrientedModel
from uwsnake.params import PRESETS
from uwsnake.sim import AbstractBlock, ClosedLoop, SolverOptions

from uwsnake.sim.kernel import NUMBA_AVAILABLE

#: Case 2 of Table 2.4: theta_max = 20 deg, omega = 120 deg/s, delta = 40 deg (= 2 pi / (N - 1) for N = 10).
CASE_2 = {"theta_max": math.radians(20.0), "omega": math.radians(120.0), "delta": math.radians(40.0)}


class ConstantActuation(AbstractBlock):
    """Outputs a constant joint actuation ``u`` (zeros by default): an open-loop plant input."""

    name = "actuation"
    input_names = ()
    output_names = ("u",)
    state_names = ()
    feedthrough = False

    def __init__(self, n_joints: int, value=0.0) -> None:
        self.value = np.broadcast_to(np.asarray(value, dtype=float), (n_joints,)).copy()

    def outputs(self, t, x, u):
        return {"u": self.value.copy()}


@pytest.fixture
def mamba():
    """The Mamba robot of Table 2.3 (N = 10)."""
    return PRESETS["mamba"]


@pytest.fixture
def small_robot():
    """Mamba with N = 5 links: same physics, cheaper right-hand side."""
    return PRESETS["mamba"].with_(n_links=5)


@pytest.fixture
def tight_solver():
    """Explicit 8th-order RK with tight tolerances.

    Used wherever two runs are compared with each other or with a closed form; with
    rtol = 1e-10 / atol = 1e-12 the global error over a few seconds stays below ~1e-8,
    so comparisons at 1e-6 leave two orders of magnitude of margin. The SciPy backend is forced:
    these tests are about the NumPy reference blocks.
    """
    return SolverOptions(method="DOP853", rtol=1e-10, atol=1e-12, backend="python")


@pytest.fixture(params=["python", pytest.param("compiled", marks=pytest.mark.skipif(
    not NUMBA_AVAILABLE, reason="numba not installed"))])
def swim_solver(request):
    """RK45 at moderate tolerances on each backend (the reference blocks and the compiled loop)."""
    return SolverOptions(method="RK45", rtol=1e-6, atol=1e-8, backend=request.param)


@pytest.fixture
def constant_actuation():
    """Factory ``(n_joints, value=0.0) -> block`` producing a constant ``u``."""
    return ConstantActuation


def _gait_loop(model, profile="lateral_undulation", *, theta_max=CASE_2["theta_max"],
               omega=CASE_2["omega"], delta=CASE_2["delta"], gains=JointGains(20.0, 5.0)):
    """Gait (1.3) + feedback-linearising joint controller + model, amplitude from Prop. 2.1 / 2.2."""
    if isinstance(model, ComplexModel):
        amp = joint_amplitude_complex(theta_max, abs(delta))
    elif isinstance(model, ControlOrientedModel):
        amp = joint_amplitude_control_oriented(theta_max, abs(delta), model.params.link_length)
    else:  # pragma: no cover - test helper misuse
        raise TypeError(type(model))
    gait = SinusoidalGait(amp, amplitude_profile(profile, model.n), omega, delta)
    return ClosedLoop([gait, joint_controller_for(model, gains), model])


@pytest.fixture
def gait_loop():
    """Factory ``(model, profile="lateral_undulation", *, theta_max, omega, delta, gains) -> ClosedLoop``.

    Defaults are Case 2 of Table 2.4 with k_p = 20, k_d = 5 as in Section 2.4.4.
    """
    return _gait_loop


def rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


@pytest.fixture
def rot():
    """``angle -> R_angle`` (2.4)."""
    return rotation


def _sigint_default() -> None:
    """``preexec_fn`` of a child that must see Ctrl-C: a test worker (pytest-xdist, or one where a
    test started dask) may ignore SIGINT, and a child inherits SIG_IGN, so Python would never raise
    KeyboardInterrupt in it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def sigint_default():
    """The ``preexec_fn`` that gives a subprocess SIGINT at its default action (see ``_sigint_default``)."""
    return _sigint_default


def _interrupt_until_it_ends(proc, timeout: float = 60.0) -> str:
    """One Ctrl-C, then wait for the process to end; returns stderr (a note if it had to be killed)."""
    proc.send_signal(signal.SIGINT)
    try:
        return proc.communicate(timeout=timeout)[1]
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()[1] + "\n(Ctrl-C did not end the run)"


@pytest.fixture
def interrupt():
    """``interrupt(proc) -> stderr``: Ctrl-C a subprocess (started with SIGINT at its default)."""
    return _interrupt_until_it_ends
