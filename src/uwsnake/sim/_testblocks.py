"""Tiny kernel blocks for testing the compiled integrators (not part of the public API).

Stiff test problems with known answers, built as :class:`~uwsnake.sim.kernel.KernelBlock` so a
:class:`~uwsnake.sim.blocks.ClosedLoop` of them fuses like a real loop (the fused generator
imports kernels by module and name, so they live in the package):

* :class:`VanDerPol` — ``x' = v``, ``v' = mu ((1 - x²) v) - x`` (stiff for large mu);
* :class:`LinearSystem` — ``x' = A x`` (e.g. eigenvalues −1 and −4500);
* :class:`SampledCommand` + :class:`StiffLag` — a zero-order-hold command read by a stiff lag
  (``x0' = -k (x0 - cmd)``, ``x1' = x0 - x1``) whose sampled update reads the lag's output;
* :class:`DomainEdge` — ``x' = -rate`` while ``x > 0``, NaN beyond: the derivative becomes
  non-finite when the state leaves its domain;
* :class:`PositiveDecay` — ``x' = -k x`` for ``x > 0``, NaN at and below 0: the exact solution
  ``e^{-kt}`` stays in the domain, but BDF's extrapolated predictor (and Newton iterates from
  it) overshoot below 0 once x is small against the step;
* :class:`Blowup` — ``x' = c x²``, which blows up in finite time (the step size collapses);
* :class:`Constant` — a stateless source (a loop without continuous states).
"""

from __future__ import annotations

import math

import numpy as np

from .kernel import Kernel, KernelBlock, njit

__all__ = ["VanDerPol", "LinearSystem", "SampledCommand", "StiffLag", "DomainEdge", "PositiveDecay", "Blowup", "Constant"]


@njit
def vdp_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    y[0] = x[0]


@njit
def vdp_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    dx[0] = x[1]
    dx[1] = p[0] * ((1.0 - x[0] * x[0]) * x[1]) - x[0]


class VanDerPol(KernelBlock):
    """Van der Pol oscillator with parameter ``mu``; output ``vdp_x`` = x."""

    name = "vdp"
    state_names = ("x", "v")
    input_names = ()
    output_names = ("vdp_x",)
    output_shapes = {"vdp_x": ()}
    feedthrough = False

    def __init__(self, mu: float = 1000.0, x0=(2.0, 0.0)) -> None:
        self.mu = float(mu)
        self.x0 = np.array(x0, dtype=float)

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(np.array([self.mu]), vdp_outputs, vdp_derivatives)


@njit
def linear_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        y[i] = x[i]


@njit
def linear_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += p[i * n + j] * x[j]
        dx[i] = acc


class LinearSystem(KernelBlock):
    """``x' = A x``; output ``lin_y`` = x (a vector)."""

    name = "linear"
    input_names = ()
    output_names = ("lin_y",)
    feedthrough = False

    def __init__(self, A, x0) -> None:
        self.A = np.array(A, dtype=float)
        self.x0 = np.array(x0, dtype=float)
        n = self.x0.size
        if self.A.shape != (n, n):
            raise ValueError(f"A has shape {self.A.shape}: must be ({n}, {n})")
        self.state_names = tuple(f"x{i}" for i in range(n))
        self.output_shapes = {"lin_y": (n,)}

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(self.A.ravel(), linear_outputs, linear_derivatives)


@njit
def command_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    y[0] = z[0]


@njit
def command_update(t, x, z, u, p, z_new):  # pragma: no cover - compiled
    # p = [amplitude, omega, feedback gain]; u = [lag output]
    z_new[0] = p[0] * math.sin(p[1] * t) - p[2] * u[0]


class SampledCommand(KernelBlock):
    """Zero-order hold ``cmd = a sin(w t_k) - c y(t_k)`` updated every ``period`` (reads ``lag_y``)."""

    name = "command"
    state_names = ()
    discrete_state_names = ("cmd",)
    input_names = ("lag_y",)
    output_names = ("cmd",)
    output_shapes = {"cmd": ()}
    feedthrough = False

    def __init__(self, period: float = 0.1, amplitude: float = 1.0, omega: float = 3.0, gain: float = 0.5) -> None:
        self.sample_period = float(period)
        self.params = np.array([amplitude, omega, gain], dtype=float)

    def kernel(self) -> Kernel:
        return Kernel(self.params, command_outputs, None, command_update)


@njit
def lag_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    y[0] = x[1]


@njit
def lag_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    dx[0] = -p[0] * (x[0] - u[0])
    dx[1] = x[0] - x[1]


class StiffLag(KernelBlock):
    """``x0' = -k (x0 - cmd)``, ``x1' = x0 - x1`` (eigenvalues -k and -1); output ``lag_y`` = x1."""

    name = "lag"
    state_names = ("fast", "slow")
    input_names = ("cmd",)
    output_names = ("lag_y",)
    output_shapes = {"lag_y": ()}
    feedthrough = False

    def __init__(self, k: float = 4500.0, x0=(0.0, 0.0)) -> None:
        self.k = float(k)
        self.x0 = np.array(x0, dtype=float)

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(np.array([self.k]), lag_outputs, lag_derivatives)


@njit
def edge_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    y[0] = x[0]


@njit
def edge_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    dx[0] = -p[0] if x[0] > 0.0 else math.nan
    dx[1] = -p[1] * x[1]


class DomainEdge(KernelBlock):
    """``x' = -rate`` while ``x > 0`` (NaN at and beyond 0), plus a stiff decaying ``w' = -k w``."""

    name = "edge"
    state_names = ("x", "w")
    input_names = ()
    output_names = ("edge_x",)
    output_shapes = {"edge_x": ()}
    feedthrough = False

    def __init__(self, rate: float = 1.0, k: float = 4500.0, x0=(1.0, 1.0)) -> None:
        self.rate = float(rate)
        self.k = float(k)
        self.x0 = np.array(x0, dtype=float)

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(np.array([self.rate, self.k]), edge_outputs, edge_derivatives)


@njit
def positive_decay_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    dx[0] = -p[0] * x[0] if x[0] > 0.0 else math.nan


class PositiveDecay(KernelBlock):
    """``x' = -k x`` while ``x > 0`` (NaN at and below 0); output ``decay_x`` = x."""

    name = "decay"
    state_names = ("x",)
    input_names = ()
    output_names = ("decay_x",)
    output_shapes = {"decay_x": ()}
    feedthrough = False

    def __init__(self, k: float = 50.0, x0: float = 1.0) -> None:
        self.k = float(k)
        self.x0 = np.array([x0], dtype=float)

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(np.array([self.k]), edge_outputs, positive_decay_derivatives)


@njit
def blowup_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    dx[0] = p[0] * x[0] * x[0]


class Blowup(KernelBlock):
    """``x' = c x²`` (finite-time blow-up at ``t = 1 / (c x0)``); output ``blowup_x`` = x."""

    name = "blowup"
    state_names = ("x",)
    input_names = ()
    output_names = ("blowup_x",)
    output_shapes = {"blowup_x": ()}
    feedthrough = False

    def __init__(self, c: float = 1.0, x0: float = 1.0) -> None:
        self.c = float(c)
        self.x0 = np.array([x0], dtype=float)

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(np.array([self.c]), edge_outputs, blowup_derivatives)


@njit
def constant_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    y[0] = p[0]


class Constant(KernelBlock):
    """A stateless source: the scalar signal ``output`` held at ``value``."""

    state_names = ()
    input_names = ()
    feedthrough = False

    def __init__(self, output: str = "lag_y", value: float = 1.0, name: str = "constant") -> None:
        self.name = name
        self.output_names = (output,)
        self.output_shapes = {output: ()}
        self.value = float(value)

    def kernel(self) -> Kernel:
        return Kernel(np.array([self.value]), constant_outputs)
