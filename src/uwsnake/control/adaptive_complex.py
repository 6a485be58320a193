"""The Chapter 5 adaptive layers on the complex model (2.18), through a control-oriented design model.

(5.2), (5.13), (5.17) and (5.24) are derived on the control-oriented model (2.33): prismatic joint
coordinates in metres, θ and the CM velocity ``[v_t, v_n]`` in the body frame as states. On the
complex model (revolute joints) the velocity and orientation laws run unchanged on the
control-oriented model of the same robot (the *design model*, same c_t, c_n, c_p, λ1, λ2) and their
design-model gait (5.1) is mapped to joint angles that the complex model's joint law (2.46) tracks
(which replaces (5.2): on Γ3 both only make φ follow φ_ref). Three blocks, each one kernel
(docs/composition.md, "adaptive layers on the complex model"):

* :class:`FilteredAbsoluteVelocitySensors` — θ̄ (2.3) and the CM velocity over ground in the body
  frame ``R(θ̄)ᵀ ṗ`` (the thesis's absolute velocity measurement, Chapter 5), each through a
  first-order low-pass ``ω_f/(s + ω_f)``; θ̇ is the exact derivative of the filtered θ̄,
  ``ω_f (θ̄ − θ̄_f)``. (5.13) and (5.24) are designed on the averaged motion of (2.33); the complex
  model's θ̄ and v_t swing at the gait frequency and twice it, which the laws would otherwise
  amplify (λ̇ ran to 3.7 rad/s in 1.3 s in the first attempt).
* :class:`DesignGaitMap` — the joint-angle reference of the complex model from the design gait
  (5.1): ``φ_ref,i = κ a_i sin(λ + (i−1)δ + π/2) + κ0 g2(φ0)`` with its exact derivatives. The
  π/2 and κ come from Ch. 2: for the same link motion (2.34) the revolute joint angles (2.36) lead
  the prismatic coordinates (2.42) by π/2 in phase (differences vs sums of neighbouring link
  angles), and the amplitudes are (2.37) α = 2 sin(δ/2) θ_max and (2.43) a = 2 l cos(δ/2) sin θ_max,
  so κ = α/a. The offset map κ0 (rad per m of design offset) is a choice: the design model turns
  through the phenomenological λ2 term, not through a body curvature, so no geometric map exists;
  κ0 = 1 (Chapter 3's (3.11) likewise applies λ1, λ2 to a joint offset in rad) by default.
* :class:`AccelerationLimiter` — the applied ``λ̈``, ``φ̈0`` of the compensators: bounded, λ̇ kept in
  a band, φ0 braked where ``g2'(φ0)`` reaches the slope at which
  :class:`~uwsnake.control.adaptive.OffsetCompensators` would stop the run (it then runs with the
  stop off, fed by the applied values).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..models.base import PLANT_HEADER, plant_header, plant_orientation, plant_velocity
from ..sim.kernel import Kernel, KernelBlock, njit
from ._adaptive_generated import g2_tanh

__all__ = ["FilteredAbsoluteVelocitySensors", "DesignGaitMap", "AccelerationLimiter", "offset_limit",
           "joint_angle_scale", "filtered_velocity_outputs", "filtered_velocity_derivatives", "design_gait_map_outputs",
           "acceleration_limiter_outputs"]


def joint_angle_scale(design_amplitude: float, phase_shift: float, link_length: float) -> float:
    """κ = α/a (rad/m): the joint-angle amplitude (2.37) of the link motion (2.34) whose prismatic
    amplitude (2.43) is ``design_amplitude`` (θ_max = asin(a / (2 l cos(δ/2))))."""
    s = design_amplitude / (2.0 * link_length * math.cos(phase_shift / 2.0))
    if not 0 < s < 1:
        raise ValueError(f"gait.amplitude = {design_amplitude!r} m: no link angle gives this joint amplitude (2.43) "
                         f"with l = {link_length} m, delta = {phase_shift:.4g} rad")
    theta_max = math.asin(s)
    return 2.0 * math.sin(phase_shift / 2.0) * theta_max / design_amplitude


# ============================================================================ filtered absolute velocities
@njit
def _filtered(t, x, u, p):  # pragma: no cover - compiled
    kind = int(p[0])
    n = int(p[1])
    th = plant_orientation(kind, n, u)
    vx, vy = plant_velocity(kind, n, u)
    c = math.cos(th)
    s = math.sin(th)
    return th, c * vx + s * vy, -s * vx + c * vy


@njit
def filtered_velocity_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``y = [θ̄_f, v_t,f, v_n,f, θ̇_f]`` with ``θ̇_f = ω_f (θ̄ − θ̄_f)``; ``x = [θ̄_f, v_t,f, v_n,f]``,
    ``u = plant_state``, ``p = [plant header (4), ω_f]``."""
    th, _vt, _vn = _filtered(t, x, u, p)
    y[0] = x[0]
    y[1] = x[1]
    y[2] = x[2]
    y[3] = p[PLANT_HEADER] * (th - x[0])


@njit
def filtered_velocity_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """First-order low-pass ``ẋ = ω_f ([θ̄, R(θ̄)ᵀṗ] − x)``."""
    th, vt, vn = _filtered(t, x, u, p)
    w = p[PLANT_HEADER]
    dx[0] = w * (th - x[0])
    dx[1] = w * (vt - x[1])
    dx[2] = w * (vn - x[2])


class FilteredAbsoluteVelocitySensors(KernelBlock):
    """Absolute velocity measurements of either model through a first-order low-pass (ω_f, rad/s).

    Outputs ``adaptive_theta`` θ̄_f (rad), ``body_velocity`` = filtered ``R(θ̄)ᵀ ṗ`` (columns
    ``body_velocity_t``, ``body_velocity_n``, m/s; the thesis's absolute CM velocity in the body frame)
    and ``theta_rate`` = d/dt θ̄_f (rad/s). States ``theta_filtered``, ``v_t_filtered``, ``v_n_filtered``.
    """

    name = "velocity_sensors"
    state_names = ("theta_filtered", "v_t_filtered", "v_n_filtered")
    input_names = ("plant_state",)
    output_names = ("adaptive_theta", "body_velocity", "theta_rate")
    output_shapes = {"adaptive_theta": (), "body_velocity": (2,), "theta_rate": ()}
    output_columns = {"body_velocity": ("body_velocity_t", "body_velocity_n")}
    output_units = {"adaptive_theta": "rad"}
    state_units = {"theta_filtered": "rad", "v_t_filtered": "m/s", "v_n_filtered": "m/s"}
    feedthrough = True

    def __init__(self, model, *, omega: float, heading: float, speed0: float = 0.0) -> None:
        if not (math.isfinite(omega) and omega > 0):
            raise ValueError(f"speed.measurement_filter_omega = {omega!r}: must be a finite number > 0 (rad/s)")
        self.model, self.omega = model, float(omega)
        self.x0 = np.array([heading, speed0, 0.0])

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(params=plant_header(self.model) + [self.omega], outputs=filtered_velocity_outputs,
                      derivatives=filtered_velocity_derivatives)


# ============================================================================ design gait -> joint angles
@njit
def design_gait_map_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Joint-angle reference from the design gait (5.1) and its time derivatives.

    ``u = [λ, λ̇, φ0 (m), φ̇0, u_λ, u_φ]``; ``p = [K, φ0,max (m), κ0 (rad/m), A_1 … A_K, ψ_1 … ψ_K]``
    with ``A_i = κ α g1(i)`` (rad) and ``ψ_i = (i−1)δ + π/2``. The offset is
    ``κ0 g2(φ0)``, ``g2 = φ0,max tanh(φ0/φ0,max)``. ``y = [φ_ref, φ̇_ref, φ̈_ref]`` (K each, rad).
    """
    k = int(p[0])
    pm = p[1]
    k0 = p[2]
    lam, ld, phi0, dphi0, ul, uphi = u[0], u[1], u[2], u[3], u[4], u[5]
    g0, g1, g2 = g2_tanh(phi0, pm)           # g2, g2', g2'' of Section 5.4.1
    off = k0 * g0
    doff = k0 * g1 * dphi0
    ddoff = k0 * (g2 * dphi0 * dphi0 + g1 * uphi)
    for i in range(k):
        a = p[3 + i]
        arg = lam + p[3 + k + i]
        sn = a * math.sin(arg)
        cs = a * math.cos(arg)
        y[i] = sn + off
        y[k + i] = cs * ld + doff
        y[2 * k + i] = -sn * ld * ld + cs * ul + ddoff


class DesignGaitMap(KernelBlock):
    """The design gait (5.1) as joint angles of the complex model, for the joint law (2.46).

    Inputs ``lambda``, ``lambda_dot``, ``phi0``, ``phi0_dot``, ``u_lambda``, ``u_phi0`` (the
    compensator states and inputs of the adaptive layers); outputs ``phi_ref``, ``dphi_ref``,
    ``ddphi_ref`` (rad). ``scale`` κ (rad/m) multiplies the wave, ``offset_scale`` κ0 (rad/m) the
    saturated offset g2(φ0). Kernel :func:`design_gait_map_outputs`.
    """

    name = "gait"
    input_names = ("lambda", "lambda_dot", "phi0", "phi0_dot", "u_lambda", "u_phi0")
    output_names = ("phi_ref", "dphi_ref", "ddphi_ref")
    feedthrough = True

    def __init__(self, amplitude: float, profile: Sequence[float], phase_shift: float, *, phi0_max: float,
                 scale: float, offset_scale: float) -> None:
        prof = np.asarray(profile, dtype=float)
        self._amp = scale * float(amplitude) * prof
        self._phase = np.arange(len(prof)) * float(phase_shift) + math.pi / 2.0
        self.phi0_max, self.offset_scale = float(phi0_max), float(offset_scale)
        self.output_shapes = {s: (len(prof),) for s in self.output_names}

    def kernel(self) -> Kernel:
        p = np.concatenate([[float(len(self._amp)), self.phi0_max, self.offset_scale], self._amp, self._phase])
        return Kernel(params=p, outputs=design_gait_map_outputs)


# ============================================================================ limits instead of a stop
@njit
def acceleration_limiter_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """The applied compensator input from the commanded one: ``u = [command, position, rate]``
    (for the phase: ``[u_λ, λ, λ̇]``; for the offset: ``[u_φ, φ0, φ̇0]``);
    ``p = [u_max, position limit, rate min, rate max]``.

    ``y = clip(command, ±u_max)``, then: a rate at its bound that the command pushes further is held
    (0); a position at its limit moving outward is braked, ``y = min(y, −rate/τ)`` outward, τ = 0.1 s.
    """
    c = min(max(u[0], -p[0]), p[0])
    pos = u[1]
    rate = u[2]
    if (rate <= p[2] and c < 0.0) or (rate >= p[3] and c > 0.0):
        c = 0.0
    if abs(pos) >= p[1] and pos * rate > 0.0:
        brake = -rate / 0.1
        c = min(c, brake) if pos > 0.0 else max(c, brake)
    y[0] = c


class AccelerationLimiter(KernelBlock):
    """A limit in place of the saturation stop: the applied λ̈ or φ̈0 of the compensators of Section 5.1.

    ``AccelerationLimiter("phase_limiter", command="u_lambda", position="lambda", rate="lambda_dot",
    output="u_lambda_applied", u_max=…, rate_limits=(λ̇_min, λ̇_max))`` keeps λ̇ in its band (the gait
    never runs backwards, where X_λ of (5.8a) and the averaged thrust change meaning);
    ``AccelerationLimiter("offset_limiter", command="u_phi0", position="phi0", rate="phi0_dot",
    output="u_phi0_applied", u_max=…, position_limit=φ0,lim)`` keeps φ0 where ``g2'(φ0) ≥ slope``
    (``φ0,lim = φ0,max acosh(1/√slope)``), so u_φ ∝ 1/g2' of (5.24) stays finite. Everything that
    integrates or differentiates the compensators (the compensators, the velocity law's ζ̇, the joint
    reference's φ̈_ref) reads the applied value. Kernel :func:`acceleration_limiter_outputs`.
    """

    feedthrough = True

    def __init__(self, name: str, *, command: str, position: str, rate: str, output: str, u_max: float,
                 position_limit: float = math.inf, rate_limits: tuple[float, float] = (-math.inf, math.inf)) -> None:
        if not (u_max > 0):
            raise ValueError(f"{name}: u_max = {u_max!r}: must be > 0")
        if not (rate_limits[0] < rate_limits[1]) or not (position_limit > 0):
            raise ValueError(f"{name}: limits {rate_limits!r}, {position_limit!r}: need min < max and a limit > 0")
        self.name = name
        self.input_names = (command, position, rate)
        self.output_names = (output,)
        self.output_shapes = {output: ()}
        # the applied command has the command's unit: λ̈ in rad/s², φ̈0 of the design model in m/s²
        self.output_units = {output: "m/s^2" if command == "u_phi0" else "rad/s^2"}
        self.params = [float(u_max), float(position_limit), float(rate_limits[0]), float(rate_limits[1])]

    def kernel(self) -> Kernel:
        return Kernel(params=self.params, outputs=acceleration_limiter_outputs)


def offset_limit(phi0_max: float, slope: float) -> float:
    """|φ0| at which ``g2'(φ0) = 1/cosh²(φ0/φ0,max)`` equals ``slope`` (m)."""
    if not (0 < slope < 1):
        raise ValueError(f"speed.saturation_stop_slope = {slope!r}: must be in (0, 1) on the complex model")
    return phi0_max * math.acosh(1.0 / math.sqrt(slope))
