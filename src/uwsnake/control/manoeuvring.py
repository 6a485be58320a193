"""Stage 2 of the VHC manoeuvring controller (thesis Ch. 4): heading (4.5) and speed (4.6) control,
the PD heading controller (6.8), constant references and a switched-off controller.

The equations live once, in the compiled kernels of this module (signature
``(t, x, z, u, p, y|dx)``, see :mod:`uwsnake.sim.kernel`); the blocks' Python methods call them.
"""

from __future__ import annotations

import math

import numpy as np

from ..sim.kernel import Kernel, KernelBlock, njit
from .vhc import wrap_angle_k

__all__ = ["HeadingController", "SpeedController", "HeadingPD", "ConstantReferences", "Disabled"]


# ============================================================================ heading control (4.5)
@njit
def heading_controller_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """(4.5) ``u_φ0 = −(1/ε)(θ̃̇_N + k_n θ̃_N) − k_1 φ0 − k_2 φ̇0``, θ̃_N = wrap(θ_N − θ_ref).

    ``u = [θ_N, θ̇_N, θ_ref, θ̇_ref, φ0, φ̇0]``; ``p = [ε, k_n, k_1, k_2]``;
    ``y = [u_φ0 (rad/s²), θ̃_N (rad)]``.
    """
    eps = p[0]
    k_n = p[1]
    k_1 = p[2]
    k_2 = p[3]
    e = wrap_angle_k(u[0] - u[2])
    de = u[1] - u[3]
    y[0] = -(de + k_n * e) / eps - k_1 * u[4] - k_2 * u[5]
    y[1] = e


class HeadingController(KernelBlock):
    """Heading controller (4.5): ``u_φ0 = −(1/ε)(θ̃̇_N + k_n θ̃_N) − k_1 φ0 − k_2 φ̇0``, θ̃_N = θ_N − θ_ref.

    The heading error is wrapped to (−π, π] (θ_ref comes from a four-quadrant ``atan2``).
    Inputs ``theta_head``, ``theta_head_dot``, ``theta_ref``, ``dtheta_ref``, ``phi0``, ``phi0_dot``
    (rad, rad/s). Outputs ``u_phi0`` (rad/s²), ``heading_error`` θ̃_N (rad).
    Kernel :func:`heading_controller_outputs`, ``p = [ε, k_n, k_1, k_2]``.
    """

    name = "heading_control"
    input_names = ("theta_head", "theta_head_dot", "theta_ref", "dtheta_ref", "phi0", "phi0_dot")
    output_names = ("u_phi0", "heading_error")
    output_shapes = {"u_phi0": (), "heading_error": ()}
    feedthrough = True

    def __init__(self, *, epsilon: float = 0.01, k_n: float = 10.0, k_1: float = 0.1, k_2: float = 0.1) -> None:
        for key, v in (("control.epsilon", epsilon), ("control.k_n", k_n), ("control.k_1", k_1),
                       ("control.k_2", k_2)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number > 0")
        self.epsilon, self.k_n, self.k_1, self.k_2 = float(epsilon), float(k_n), float(k_1), float(k_2)

    def kernel(self) -> Kernel:
        return Kernel(params=[self.epsilon, self.k_n, self.k_1, self.k_2], outputs=heading_controller_outputs)


# ============================================================================ speed control (4.6)
@njit
def speed_controller_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """(4.6) ``u_λ = −k_z(λ̇ + k_λ Δv + k_i q)``, ``Δv = s (v_t,rel − v_ref)`` (q = 0 without integral).

    ``u = [v_t,rel, v_n,rel, v_ref, λ̇]``; ``p = [k_z, k_λ, k_i, t_start, s, has_integral]``;
    ``x = [q]`` when ``has_integral`` (else empty); ``y = [u_λ]`` (rad/s²), 0 before t_start.
    """
    if t < p[3]:                              # Section 4.4.3: the controller starts after a delay
        y[0] = 0.0
        return
    dv = p[4] * (u[0] - u[2])
    q = x[0] if p[5] != 0.0 else 0.0
    y[0] = -p[0] * (u[3] + p[1] * dv + p[2] * q)


@njit
def speed_controller_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """Integral of the scaled speed error: ``q̇ = s (v_t,rel − v_ref)`` from t_start on, 0 before."""
    dx[0] = p[4] * (u[0] - u[2]) if t >= p[3] else 0.0


class SpeedController(KernelBlock):
    """Speed controller (4.6): ``u_λ = −k_z(λ̇ + k_λ Δv)``, Δv = v_t,rel − v_ref (4.4).

    With the + phase convention the robot swims forwards for λ̇ > 0, and (4.6) settles where
    ``λ̇ = k_λ (v_ref − v_t,rel)``: a steady speed offset (Remark 4.3). The optional integral
    action (the improvement Section 4.5 proposes) adds ``k_i ∫Δv`` inside the bracket,
    ``u_λ = −k_z(λ̇ + k_λ Δv + k_i q)``, ``q̇ = Δv``, whose equilibrium has Δv = 0.

    Inputs ``v_rel`` (head-frame relative velocity, first component v_t,rel), ``v_ref``,
    ``lambda_dot``. State ``speed_integral`` (only with ``k_i > 0``). Before ``start_time`` the
    output is 0 (λ̇ holds its initial value). ``speed_scale`` multiplies Δv: 100 reads it in cm/s,
    the unit in which the experimental gains of Tables 4.3 and 4.4 work (k_λ = 0.6: λ̇ settles at
    0.6 rad/s per cm/s of speed deficit; in m/s it would stay near zero and the robot would stop).

    Kernels :func:`speed_controller_outputs`, :func:`speed_controller_derivatives`,
    ``p = [k_z, k_λ, k_i, start_time, speed_scale, has_integral]``.
    """

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return [self.start_time] if t0 < self.start_time < t1 else []

    name = "speed_control"
    input_names = ("v_rel", "v_ref", "lambda_dot")
    output_names = ("u_lambda",)
    output_shapes = {"u_lambda": ()}
    feedthrough = True

    def __init__(self, *, k_z: float = 1.0, k_lambda: float = 22.5, k_i: float = 0.0, start_time: float = 0.0,
                 speed_scale: float = 1.0) -> None:
        for key, v in (("control.k_z", k_z), ("control.k_lambda", k_lambda)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number > 0")
        if not (math.isfinite(k_i) and k_i >= 0):
            raise ValueError(f"control.k_speed_integral = {k_i!r}: must be a finite number >= 0")
        self.k_z, self.k_lambda, self.k_i = float(k_z), float(k_lambda), float(k_i)
        self.start_time = float(start_time)
        if not (math.isfinite(speed_scale) and speed_scale > 0):
            raise ValueError(f"control.speed_scale = {speed_scale!r}: must be a finite number > 0")
        self.speed_scale = float(speed_scale)
        self.state_names = ("speed_integral",) if self.k_i > 0 else ()

    def kernel(self) -> Kernel:
        p = [self.k_z, self.k_lambda, self.k_i, self.start_time, self.speed_scale, 1.0 if self.state_names else 0.0]
        return Kernel(params=p, outputs=speed_controller_outputs,
                      derivatives=speed_controller_derivatives if self.state_names else None)


# ============================================================================ PD heading control (6.8)
@njit
def heading_pd_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """(6.8) ``φ0 = −k_p wrap(θ_N − θ_ref) − k_d (θ̇_N − θ̇_ref)``, saturated at ±φ0,max.

    ``u = [θ_N, θ̇_N, θ_ref, θ̇_ref]``; ``p = [k_p, k_d, φ0,max]``;
    ``y = [φ0, φ̇0 = 0, φ̈0 = 0, φ0 unsaturated]`` (rad, rad/s, rad/s², rad).
    """
    raw = -p[0] * wrap_angle_k(u[0] - u[2]) - p[1] * (u[1] - u[3])
    lim = p[2]
    y[0] = min(max(raw, -lim), lim)
    y[1] = 0.0
    y[2] = 0.0
    y[3] = raw


class HeadingPD(KernelBlock):
    """PD heading controller (6.8): ``φ0 = −k_p (θ_N − θ_ref) − k_d (θ̇_N − θ̇_ref)``, saturated at ±φ0,max.

    The angle difference is wrapped to (−π, π]. Inputs ``theta_head``, ``theta_head_dot``,
    ``theta_ref``, ``dtheta_ref``; outputs ``phi0``, ``dphi0``, ``ddphi0`` (the derivatives are 0:
    the offset goes to the joint references as it is, as in Section 6.4.1), ``phi0_unsaturated``.
    Kernel :func:`heading_pd_outputs`, ``p = [k_p, k_d, limit]``.
    """

    name = "heading_control"
    input_names = ("theta_head", "theta_head_dot", "theta_ref", "dtheta_ref")
    output_names = ("phi0", "dphi0", "ddphi0", "phi0_unsaturated")
    output_shapes = {"phi0": (), "dphi0": (), "ddphi0": (), "phi0_unsaturated": ()}
    feedthrough = True

    def __init__(self, *, k_p: float = 0.56, k_d: float = 0.03, limit: float = math.radians(20.0)) -> None:
        for key, v in (("control.k_p", k_p), ("control.k_d", k_d)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number >= 0")
        if not limit > 0:
            raise ValueError(f"control.offset_limit = {limit!r}: must be > 0")
        self.k_p, self.k_d, self.limit = float(k_p), float(k_d), float(limit)

    def kernel(self) -> Kernel:
        return Kernel(params=[self.k_p, self.k_d, self.limit], outputs=heading_pd_outputs)


# ============================================================================ references, switched off
@njit
def constant_references_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``y = [θ_ref, θ̇_ref = 0, v_ref]`` from ``p = [θ_ref (rad), v_ref (m/s)]``."""
    y[0] = p[0]
    y[1] = 0.0
    y[2] = p[1]


class ConstantReferences(KernelBlock):
    """Constant heading and speed references for Stage 2 tested alone (Section 4.4.2, 4.4.3).

    Outputs ``theta_ref`` (rad), ``dtheta_ref`` = 0 (rad/s), ``v_ref`` (m/s).
    Kernel :func:`constant_references_outputs`, ``p = [heading, speed]``.
    """

    name = "guidance"
    output_names = ("theta_ref", "dtheta_ref", "v_ref")
    output_shapes = {"theta_ref": (), "dtheta_ref": (), "v_ref": ()}
    feedthrough = False

    def __init__(self, *, heading: float = 0.0, speed: float = 0.05) -> None:
        self.heading, self.speed = float(heading), float(speed)

    def kernel(self) -> Kernel:
        return Kernel(params=[self.heading, self.speed], outputs=constant_references_outputs)


@njit
def zeros_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``y = 0``."""
    for i in range(y.size):
        y[i] = 0.0


class Disabled(KernelBlock):
    """A controller switched off: outputs zeros under the given (scalar) names (e.g. ``u_phi0`` = 0).

    Kernel :func:`zeros_outputs`, no parameters.
    """

    feedthrough = False

    def __init__(self, name: str, outputs: tuple[str, ...]) -> None:
        self.name = name
        self.output_names = tuple(outputs)
        self.output_shapes = {s: () for s in self.output_names}

    def kernel(self) -> Kernel:
        return Kernel(params=np.zeros(0), outputs=zeros_outputs)
