"""Adaptive velocity and orientation control from absolute velocity measurements (thesis Ch. 5).

The loop of Fig. 5.1, on the control-oriented model (2.33) with an unknown constant current::

    AbsoluteVelocitySensors ─theta, theta_rate, body_velocity─┬──────────────────────────────┐
        ▲                                                     ▼                              ▼
        │   VelocityCurrentEstimator (θ̂_λ) ─current_estimate_velocity─▶ AdaptiveOrientationController (5.24)
        │          ▲ current_estimate_velocity_rate           │                 │ u_phi0
        │          └──────────── AdaptiveVelocityController (5.8), (5.13), (5.17) ◀┘
        │                                   │ u_lambda
        │   OffsetCompensators λ̈ = u_λ, φ̈0 = u_φ ─λ, λ̇, φ0, φ̇0─▶ SaturatedVHCGait (5.1)
        │                                                     │ phi_ref, dphi_ref, ddphi_ref
        │   AdaptiveJointController (5.2) (θ̂) ◀───────────────┘
        └────────────── plant_state ◀── ControlOrientedModel ◀── u

The control laws were derived symbolically from (2.33) by ``derivations/chapter5_adaptive.py``,
which generated :mod:`uwsnake.control._adaptive_generated` (compiled ``@njit`` functions); this
module only wires them into blocks. Every block is a :class:`~uwsnake.sim.kernel.KernelBlock`: its
equations are the module-level kernels below (``*_outputs``, ``*_derivatives``, signature
``(t, x, z, u, p, y|dx)``), which call the generated functions; the blocks' Python methods, the
tests and the fused loop all evaluate those kernels. None of the blocks has discrete states.
The derivation asserts every identity the design relies on ((5.4), (5.5), (5.9), (5.15),
(5.18), (5.27)) and compares the printed equations with the derived ones.

Errata and decisions (see also ``docs/thesis-decisions.md``):

* (5.2): ``X_t(φ) = (c_p/m) A Dᵀ φ`` (printed ``c_n/m``) and ``βᵀ = X_t [cos θ, sin θ]``, an
  (N−1)×2 matrix (printed ``X_t R_θᵀ``, whose dimensions do not match).
* (5.4): with ``θ̃ = v_c − θ̂`` as the proof defines it, ``ξ̇2 = −ξ1 − k2 ξ2 − βᵀθ̃`` and
  ``θ̃̇ = +γ β ξ2``; the printed signs belong to ``θ̃ = θ̂ − v_c``. The update law of (5.2) and
  (5.5) are right.
* (5.8): with the phase ``λ + (i−1)δ`` of (5.1), ``X_λ`` is negative (not positive) and bounded
  away from zero for the gaits of Section 5.4; the reader checks that it does not cross zero.
* (5.12): "θ̂_λ = v_c − θ̂_λ" is ``θ̃_λ = v_c − θ̂_λ``. (5.13) and (5.14) agree with the derivation.
* (5.17) updates the estimate ``θ̂_λ`` (hat, not tilde).
* (5.20)–(5.24): the orientation compensator is ``φ̈0 = u_φ`` (the text's ``u_φ = φ̇0`` is a slip);
  (5.22)–(5.23) take the phase ``λ + (i−1)δ``, ē instead of e, and ``ēᵀφ_ref`` on the second line
  of (5.22); (5.26) sums from i = 1; in (5.27) the first three rows of H carry +1.
* Assumption 10: the orientation controller uses ``θ̂_λ`` in ψ1, ψ2 and in the model-based θ̈, θ⁽³⁾,
  and treats it as constant when differentiating (the thesis's design on Γ2). θ and θ̇ are
  measured; θ̈ and θ⁽³⁾ come from (5.20) on Γ2 with ``v_t = v_ref`` and ``φ = φ_ref(λ, φ0)``.
* The velocity controller is designed on Γ3: it uses ``φ_ref(λ, φ0)`` and ``φ̇_ref`` in place
  of the measured φ, v_φ, and the measured θ, v_θ, v_t, v_n (absolute, body frame).
* Robustness beyond the thesis: u_φ of (5.24) divides by ``ψ̂1 g2'(φ0)``. When the loop asks for a
  joint offset near ±φ0,max, φ0 runs off, ``g2' → 0`` and u_φ grows without bound. The blocks
  output ``offset_slope = g2'(φ0)``; :class:`OffsetCompensators` stops the run with an
  :class:`OffsetSaturationError` (a clear message with time, φ0 and g2') once
  ``g2' < stop_slope``; :func:`uwsnake.control.adaptive_diagnostics.saturation_diagnostic`
  reports it after a run. Two documented options avoid it: ``compensate_lambda_ddot = True``
  (the ψ3 λ̈ term of (5.21) is cancelled exactly by solving the 2×2 linear coupling of u_λ and
  u_φ — (5.13) depends on φ̈0 and (5.21) on λ̈) and a wider ``phi0_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..models.base import KIND_CONTROL_ORIENTED, PLANT_HEADER, plant_header, plant_heading_rate, plant_joints
from ..models.control_oriented import ControlOrientedModel
from ..sensors import IdealSensors
from ..sim.blocks import AbstractBlock
from ..sim.kernel import Kernel, KernelBlock, njit
from . import _adaptive_generated as gen
from ._adaptive_generated import g2_tanh, joint_law, orientation_law, velocity_law
from .vhc import wrap_angle_k

__all__ = [
    "AdaptiveGains", "GaitInvariants", "gait_invariants", "OffsetSaturationError", "AbsoluteVelocitySensors",
    "OffsetCompensators", "SaturatedVHCGait", "AdaptiveJointController", "AdaptiveVelocityController",
    "VelocityCurrentEstimator", "AdaptiveOrientationController", "adaptive_blocks", "orientation_poles",
    "x_lambda_range",
]

#: Length of the parameter vector ``P`` of the generated laws (order ``gen.PARAMS``).
N_LAW_PARAMS = len(gen.PARAMS)


def _positive(key: str, v: Any) -> float:
    if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
        raise ValueError(f"{key} = {v!r}: must be a finite number > 0")
    return float(v)


@dataclass(frozen=True)
class AdaptiveGains:
    """Gains of Table 5.1 (defaults); all must be > 0.

    ``k_1, k_2, gamma_1``: joint controller (5.2) (γ_1 = γ); ``k_lambda_1, k_lambda_2, gamma_2``:
    velocity controller (5.8), (5.13), (5.17) (γ_2 = γ_λ); ``k_phi_0..3``: orientation controller
    (5.24), which places the roots of ``s⁴ + k_φ,3 s³ + k_φ,2 s² + k_φ,1 s + k_φ,0`` (must be Hurwitz).
    """

    k_1: float = 3.0
    k_2: float = 6.0
    gamma_1: float = 1.0
    k_lambda_1: float = 0.1
    k_lambda_2: float = 10.0
    gamma_2: float = 0.04
    k_phi_0: float = 2.0
    k_phi_1: float = 21.0
    k_phi_2: float = 60.0
    k_phi_3: float = 20.0

    def __post_init__(self) -> None:
        for key, v in self.__dict__.items():
            object.__setattr__(self, key, _positive(f"control.{key}", v))
        poles = orientation_poles(self)
        if not np.all(poles.real < 0):
            raise ValueError(f"control.k_phi_0..k_phi_3 = {self.k_phi_0:g}, {self.k_phi_1:g}, {self.k_phi_2:g}, "
                             f"{self.k_phi_3:g}: s^4 + k_phi_3 s^3 + k_phi_2 s^2 + k_phi_1 s + k_phi_0 must be "
                             f"Hurwitz (roots {', '.join(f'{p:.3g}' for p in poles)})")


def orientation_poles(gains: AdaptiveGains) -> np.ndarray:
    """Roots of the closed-loop polynomial of (5.27), ``s⁴ + k_φ,3 s³ + k_φ,2 s² + k_φ,1 s + k_φ,0``."""
    return np.roots([1.0, gains.k_phi_3, gains.k_phi_2, gains.k_phi_1, gains.k_phi_0])


@dataclass(frozen=True)
class GaitInvariants:
    """The numbers through which the gait (5.1) enters the generated laws.

    ``Φ(λ) = a cos λ + b sin λ`` with ``a_i = α g1(i) sin((i−1)δ)``, ``b_i = α g1(i) cos((i−1)δ)``;
    ``s_a = ēᵀa``, ``s_b = ēᵀb``, ``q[x][y] = xᵀ A D̄ y`` for x, y in (a, b, ē).
    """

    s_a: float
    s_b: float
    q: tuple[tuple[float, float, float], ...]


def gait_invariants(n_links: int, amplitude: float, profile: Sequence[float], phase_shift: float) -> GaitInvariants:
    """:class:`GaitInvariants` of the gait (5.1) for ``n_links`` links (amplitude α in m, δ in rad)."""
    from ..models.chain import chain_matrices
    g = np.asarray(profile, dtype=float)
    psi = np.arange(n_links - 1) * phase_shift
    a = amplitude * g * np.sin(psi)
    b = amplitude * g * np.cos(psi)
    e = np.ones(n_links - 1)
    M = chain_matrices(n_links).AD_bar
    vecs = (a, b, e)
    q = tuple(tuple(float(x @ M @ y) for y in vecs) for x in vecs)
    return GaitInvariants(s_a=float(a.sum()), s_b=float(b.sum()), q=q)


def _params(model: ControlOrientedModel, inv: GaitInvariants, gains: AdaptiveGains) -> np.ndarray:
    """The parameter vector ``P`` of the generated laws (float64, order ``gen.PARAMS``)."""
    p = model.params
    q = inv.q
    vals = dict(c_t=p.c_t, c_n=p.c_n, c_p=p.c_p, m=p.link_mass, N=float(p.n_links), lambda_1=p.lambda_1,
                lambda_2=p.lambda_2, s_a=inv.s_a, s_b=inv.s_b,
                q_aa=q[0][0], q_ab=q[0][1], q_ae=q[0][2], q_ba=q[1][0], q_bb=q[1][1], q_be=q[1][2],
                q_ea=q[2][0], q_eb=q[2][1], q_ee=q[2][2],
                k_l1=gains.k_lambda_1, k_l2=gains.k_lambda_2, gamma_l=gains.gamma_2,
                k_p0=gains.k_phi_0, k_p1=gains.k_phi_1, k_p2=gains.k_phi_2, k_p3=gains.k_phi_3)
    return np.array([float(vals[k]) for k in gen.PARAMS])


def x_lambda_range(model: ControlOrientedModel, amplitude: float, profile: Sequence[float], phase_shift: float,
                   phi0_max: float, *, samples: int = 181) -> tuple[float, float]:
    """Min and max of X_λ(λ, φ0) (after (5.7)) over λ ∈ [0, 2π) and g2(φ0) ∈ [−φ0,max, φ0,max].

    (5.8a) divides by X_λ; a gait for which this range contains 0 cannot be used.
    X_λ = (c_p/(N m)) φ_refᵀ A D̄ Φ'(λ) is affine in g2, so the extremes are at g2 = ±φ0,max.
    Evaluated with the generated kernel :func:`uwsnake.control._adaptive_generated.x_lambda`.
    """
    P = _params(model, gait_invariants(model.n, amplitude, profile, phase_shift), AdaptiveGains())
    lam = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
    v = [gen.x_lambda(float(lm), g2, P)[0] for g2 in (-phi0_max, 0.0, phi0_max) for lm in lam]
    return float(min(v)), float(max(v))


class OffsetSaturationError(ArithmeticError):
    """The saturating offset g2(φ0) of (5.1) ran into saturation: g2'(φ0) ≈ 0, u_φ of (5.24) unbounded.

    An ``ArithmeticError``, so :func:`uwsnake.sim.simulate` ends the run with ``status = "failed"``
    and this message (time and cause) instead of integrating garbage. Raised by the compiled
    kernel :func:`offset_compensators_derivatives` (with a constant message) and re-raised with the
    time, φ0 and g2' by :meth:`OffsetCompensators.derivatives`.
    """


def _no_inputs(block: KernelBlock, sizes: Mapping[str, int]) -> dict[str, np.ndarray]:
    """Zeros for the inputs of a block without feedthrough (its outputs kernel does not read ``u``;
    the loop may evaluate the block before its inputs exist)."""
    return {s: np.zeros(sizes[s]) for s in block.input_names}


# =============================================================================================
# sensors

@njit
def velocity_sensors_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Absolute velocity measurements of the control-oriented model (2.33).

    ``u`` = plant_state (2N+4); ``p`` = :func:`~uwsnake.models.base.plant_header` ``[kind, N, V_x, V_y]``.
    ``y = [v_t, v_n, θ̇]``: ``body_velocity`` (m/s, the states v_t, v_n of (2.33)) and ``theta_rate``
    = v_θ (rad/s).
    """
    kind = int(p[0])
    n = int(p[1])
    if kind != KIND_CONTROL_ORIENTED:
        raise ValueError("velocity_sensors: the Chapter 5 sensors read the control-oriented model (2.33)")
    k = n - 1
    y[0] = u[2 * k + 4]
    y[1] = u[2 * k + 5]
    y[2] = plant_heading_rate(kind, n, u)


class AbsoluteVelocitySensors(KernelBlock):
    """Absolute velocity measurements (Chapter 5): e.g. a DVL with bottom lock and a gyro.

    Outputs ``body_velocity`` = ``[v_t, v_n]``, the CM velocity over ground in the body frame of θ
    (the plant states of (2.33); columns ``body_velocity_t``, ``body_velocity_n``, m/s) and
    ``theta_rate`` = θ̇ = v_θ (rad/s). Nothing relative to the water is measured.
    Kernel :func:`velocity_sensors_outputs`, ``p`` = plant header.
    """

    name = "velocity_sensors"
    input_names = ("plant_state",)
    output_names = ("body_velocity", "theta_rate")
    output_shapes = {"body_velocity": (2,), "theta_rate": ()}
    output_columns = {"body_velocity": ("body_velocity_t", "body_velocity_n")}
    feedthrough = True

    def __init__(self, model: ControlOrientedModel) -> None:
        if not isinstance(model, ControlOrientedModel):
            raise TypeError(f"the Chapter 5 controllers are designed on the control-oriented model, "
                            f"not {type(model).__name__}")
        self.model = model

    def kernel(self) -> Kernel:
        return Kernel(params=plant_header(self.model), outputs=velocity_sensors_outputs)


# =============================================================================================
# compensators and the saturating VHC (5.1)

@njit
def offset_compensators_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``y = [λ, λ̇, φ0, φ̇0] = x`` (no feedthrough: ``u`` is not read)."""
    for i in range(4):
        y[i] = x[i]


@njit
def offset_compensators_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """``λ̈ = u_λ`` (Section 5.1), ``φ̈0 = u_φ`` (erratum: not φ̇0): ``ẋ = [λ̇, u_λ, φ̇0, u_φ]``.

    ``u = [u_λ (rad/s²), u_φ (m/s²)]``; ``p = [φ0,max (m), stop_slope, φ0,stop (m)]`` with
    ``φ0,stop = φ0,max acosh(1/√stop_slope)`` (``inf``: no stop), the |φ0| beyond which
    g2'(φ0) = 1/cosh²(φ0/φ0,max) < stop_slope. There it raises :class:`OffsetSaturationError`.
    """
    if abs(x[2]) > p[2]:
        raise OffsetSaturationError(
            "joint offset saturated: g2'(phi0) fell below control.saturation_stop_slope, so u_phi of (5.24) "
            "~ 1/g2' grows without bound (the orientation controller asks for a joint offset beyond the "
            "saturation level phi0_max of g2 (5.1)); try a larger control.phi0_max, "
            "control.compensate_lambda_ddot = true, or a smaller orientation step / slower k_phi gains")
    dx[0] = x[1]
    dx[1] = u[0]
    dx[2] = x[3]
    dx[3] = u[1]


class OffsetCompensators(KernelBlock):
    """The dynamic compensators ``λ̈ = u_λ`` (Section 5.1) and ``φ̈0 = u_φ`` (erratum: not φ̇0).

    States ``lambda`` (rad), ``lambda_dot`` (rad/s), ``phi0`` (m), ``phi0_dot`` (m/s) (all zero in
    Section 5.4.1 unless given); inputs ``u_lambda`` (rad/s²), ``u_phi0`` (m/s²), read only by the
    derivatives (no feedthrough). Robustness (beyond the thesis): when ``g2'(φ0) = 1/cosh²(φ0/φ0,max)``
    falls below ``stop_slope`` the derivative raises :class:`OffsetSaturationError`, which ends the
    run with a message naming the time, φ0 and g2' (u_φ of (5.24) ∝ 1/g2' is then meaningless).
    ``stop_slope = 0`` disables the stop. Kernels :func:`offset_compensators_outputs`,
    :func:`offset_compensators_derivatives`.
    """

    name = "compensators"
    state_names = ("lambda", "lambda_dot", "phi0", "phi0_dot")
    input_names = ("u_lambda", "u_phi0")
    output_names = ("lambda", "lambda_dot", "phi0", "phi0_dot")
    output_shapes = {"lambda": (), "lambda_dot": (), "phi0": (), "phi0_dot": ()}
    feedthrough = False

    def __init__(self, *, phi0_max: float, lambda_dot0: float = 0.0, lambda0: float = 0.0, phi00: float = 0.0,
                 stop_slope: float = 1e-4) -> None:
        self.x0 = np.array([lambda0, lambda_dot0, phi00, 0.0], dtype=float)
        self.phi0_max = _positive("control.phi0_max", phi0_max)
        if not (math.isfinite(stop_slope) and 0 <= stop_slope < 1):
            raise ValueError(f"control.saturation_stop_slope = {stop_slope!r}: must be in [0, 1)")
        self.stop_slope = float(stop_slope)
        # |φ0| beyond which g2' < stop_slope
        self._phi0_stop = (self.phi0_max * math.acosh(1.0 / math.sqrt(self.stop_slope)) if self.stop_slope > 0
                           else math.inf)

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(params=[self.phi0_max, self.stop_slope, self._phi0_stop], outputs=offset_compensators_outputs,
                      derivatives=offset_compensators_derivatives)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any], z: np.ndarray | None = None) -> dict[str, Any]:
        return super().outputs(t, x, _no_inputs(self, {"u_lambda": 1, "u_phi0": 1}), z)

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any], z: np.ndarray | None = None) -> np.ndarray:
        try:
            return super().derivatives(t, x, u, z)
        except OffsetSaturationError:
            phi0 = float(x[2])
            slope = g2_tanh(phi0, self.phi0_max)[1]
            raise OffsetSaturationError(
                f"joint offset saturated at t = {t:.6g} s: phi0 = {phi0:.4g} m = {phi0 / self.phi0_max:.3g} "
                f"phi0_max, g2'(phi0) = {slope:.3g} < {self.stop_slope:g}, so u_phi of (5.24) ~ 1/g2' = "
                f"{float(u['u_phi0']):.3g} m/s^2 grows without bound: the orientation controller asks for a joint "
                f"offset beyond the saturation level phi0_max = {self.phi0_max:g} m of g2 (5.1); try a larger "
                "control.phi0_max, control.compensate_lambda_ddot = true (cancels the lambda_ddot term of (5.21)), "
                "or a smaller orientation step / slower k_phi gains") from None


@njit
def saturated_gait_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """The VHC (5.1) and its time derivatives on the compensator states.

    ``u = [λ (rad), λ̇ (rad/s), φ0 (m), φ̇0 (m/s), u_λ (rad/s²), u_φ (m/s²)]``;
    ``p = [K, φ0,max, a_1 … a_K, ψ_1 … ψ_K]`` with K = N − 1, ``a_i = α g1(i)`` (m), ``ψ_i = (i−1)δ`` (rad).
    With ``s_i = a_i sin(λ + ψ_i)``, ``c_i = a_i cos(λ + ψ_i)`` and g2, g2', g2'' of
    :func:`~uwsnake.control._adaptive_generated.g2_tanh` at φ0:
    ``φ_ref = s + g2``, ``φ̇_ref = c λ̇ + g2' φ̇0``, ``φ̈_ref = −s λ̇² + c u_λ + (g2'' φ̇0² + g2' u_φ)``.
    ``y = [φ_ref (K), φ̇_ref (K), φ̈_ref (K), g2 (m), g2' (1)]``.
    """
    k = int(p[0])
    lam = u[0]
    ld = u[1]
    p0d = u[3]
    ul = u[4]
    up = u[5]
    g0, g1, g2 = g2_tanh(u[2], p[1])
    for i in range(k):
        a = p[2 + i]
        arg = lam + p[2 + k + i]
        s = a * math.sin(arg)
        c = a * math.cos(arg)
        y[i] = s + g0
        y[k + i] = c * ld + g1 * p0d
        y[2 * k + i] = -s * ld * ld + c * ul + (g2 * p0d * p0d + g1 * up)
    y[3 * k] = g0
    y[3 * k + 1] = g1


class SaturatedVHCGait(KernelBlock):
    """The VHC (5.1), ``φ_ref,i = α g1(i) sin(λ + (i−1)δ) + g2(φ0)``, ``g2 = φ0,max tanh(φ0/φ0,max)``.

    ``φ̇_ref = Φ'(λ) λ̇ + g2'(φ0) φ̇0 ē``, ``φ̈_ref = −Φ(λ) λ̇² + Φ'(λ) u_λ + (g2'' φ̇0² + g2' u_φ) ē``
    (m, m/s, m/s²). Also outputs ``joint_offset`` = g2(φ0) (m) and ``offset_slope`` = g2'(φ0) (the
    saturation diagnostic: 1 at φ0 = 0, → 0 in saturation). Kernel :func:`saturated_gait_outputs`.
    """

    name = "gait"
    input_names = ("lambda", "lambda_dot", "phi0", "phi0_dot", "u_lambda", "u_phi0")
    output_names = ("phi_ref", "dphi_ref", "ddphi_ref", "joint_offset", "offset_slope")
    feedthrough = True

    def __init__(self, amplitude: float, profile: Sequence[float], phase_shift: float, *, phi0_max: float) -> None:
        self.amplitude = _positive("gait.amplitude", amplitude)
        self._amp = self.amplitude * np.asarray(profile, dtype=float)
        self._phase = np.arange(len(self._amp)) * float(phase_shift)
        self.phi0_max = _positive("control.phi0_max", phi0_max)
        k = len(self._amp)
        self.output_shapes = {"phi_ref": (k,), "dphi_ref": (k,), "ddphi_ref": (k,), "joint_offset": (),
                              "offset_slope": ()}

    def kernel(self) -> Kernel:
        return Kernel(params=np.concatenate([[len(self._amp), self.phi0_max], self._amp, self._phase]),
                      outputs=saturated_gait_outputs)


# =============================================================================================
# Section 5.2.1: adaptive joint controller

# p of the joint controller: plant header, then k_1, k_2, γ_1, c_n, c_p, m, A Dᵀ and (D Dᵀ)⁻¹ (row-major)
_J_SCALARS = PLANT_HEADER + 6


@njit
def _adaptive_joint(x, u, p, uu, e1, xi2, X_t):  # pragma: no cover - compiled
    """(5.2) from the packed inputs (see :func:`adaptive_joint_outputs`): fills u, ξ1, ξ2, X_t, returns θ̂̇."""
    kind = int(p[0])
    n = int(p[1])
    k = n - 1
    ns = 2 * n + 4
    phi = np.empty(k)
    v_phi = np.empty(k)
    plant_joints(kind, n, u[:ns], phi, v_phi)
    o = ns + 3
    a = _J_SCALARS
    b = a + k * k
    return joint_law(phi, v_phi, u[ns], u[ns + 1], u[o:o + k], u[o + k:o + 2 * k], u[o + 2 * k:o + 3 * k],
                     x[0], x[1], p[PLANT_HEADER], p[PLANT_HEADER + 1], p[PLANT_HEADER + 2], p[PLANT_HEADER + 3],
                     p[PLANT_HEADER + 4], p[PLANT_HEADER + 5], p[a:b], p[b:b + k * k], uu, e1, xi2, X_t)


@njit
def adaptive_joint_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Adaptive joint controller (5.2): ``y = [u (K), θ̂ (2), |φ̃|, |X_t|]``.

    ``x = θ̂`` (m/s); ``u = [plant_state (2N+4), θ (rad), v_t, v_n (m/s), φ_ref, φ̇_ref, φ̈_ref (K each)]``
    with K = N − 1; ``p = [kind, N, V_x, V_y, k_1, k_2, γ_1, c_n, c_p, m, A Dᵀ (K²), (D Dᵀ)⁻¹ (K²)]``.
    The law is :func:`~uwsnake.control._adaptive_generated.joint_law`.
    """
    k = int(p[1]) - 1
    e1 = np.empty(k)
    xi2 = np.empty(k)
    X_t = np.empty(k)
    _adaptive_joint(x, u, p, y[:k], e1, xi2, X_t)
    y[k] = x[0]
    y[k + 1] = x[1]
    a = 0.0
    b = 0.0
    for i in range(k):
        a += e1[i] * e1[i]
        b += X_t[i] * X_t[i]
    y[k + 2] = math.sqrt(a)
    y[k + 3] = math.sqrt(b)


@njit
def adaptive_joint_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """The update law of (5.2), ``θ̂̇ = −γ_1 β (φ̃̇ + k_1 φ̃)`` (m/s²); arguments as :func:`adaptive_joint_outputs`."""
    k = int(p[1]) - 1
    uu = np.empty(k)
    e1 = np.empty(k)
    xi2 = np.empty(k)
    X_t = np.empty(k)
    dx[0], dx[1] = _adaptive_joint(x, u, p, uu, e1, xi2, X_t)


class AdaptiveJointController(KernelBlock):
    """Adaptive backstepping joint controller (5.2) from absolute velocity measurements.

    .. math::
        u = m (D Dᵀ)⁻¹ [(c_n/m) v_φ − X_t v_t + βᵀ θ̂ + φ̈_ref − (k_1 + k_2) φ̃̇ − (1 + k_1 k_2) φ̃],
        \\quad \\dot{\\hat θ} = −γ_1 β (φ̃̇ + k_1 φ̃)

    with ``X_t = (c_p/m) A Dᵀ φ`` and ``βᵀ = X_t [cos θ, sin θ]`` (errata, module docstring).
    Along the closed loop (5.5) holds: ``V̇ = −k_1|ξ1|² − k_2|ξ2|²``.

    Inputs ``plant_state`` (joint encoders φ, v_φ), ``theta``, ``body_velocity``, ``phi_ref``,
    ``dphi_ref``, ``ddphi_ref``. Outputs ``u`` (N, N−1 values), ``current_estimate_joint``
    (θ̂, columns ``current_estimate_joint_x/_y``, m/s), ``joint_error_norm`` = |φ − φ_ref| (m) and
    ``joint_regressor_norm`` = |X_t| (1/s; β βᵀ = |X_t|² [cos θ, sin θ]ᵀ[cos θ, sin θ] has rank one,
    which is why θ̂ only learns the current along the heading — Remark 5.3).
    States ``theta_hat_x``, ``theta_hat_y`` (initial ``estimate0``). Kernels
    :func:`adaptive_joint_outputs`, :func:`adaptive_joint_derivatives`.
    """

    name = "joint_control"
    state_names = ("theta_hat_x", "theta_hat_y")
    input_names = ("plant_state", "theta", "body_velocity", "phi_ref", "dphi_ref", "ddphi_ref")
    output_names = ("u", "current_estimate_joint", "joint_error_norm", "joint_regressor_norm")
    output_columns = {"current_estimate_joint": ("current_estimate_joint_x", "current_estimate_joint_y")}
    feedthrough = True

    def __init__(self, model: ControlOrientedModel, gains: AdaptiveGains, *, estimate0=(0.0, 0.0)) -> None:
        if not isinstance(model, ControlOrientedModel):
            raise TypeError(f"(5.2) is designed on the control-oriented model, not {type(model).__name__}")
        self.model = model
        self.gains = gains
        self.estimate0 = np.asarray(estimate0, dtype=float).reshape(2)
        self.output_shapes = {"u": (model.n - 1,), "current_estimate_joint": (2,), "joint_error_norm": (),
                              "joint_regressor_norm": ()}

    def initial_state(self) -> np.ndarray:
        return self.estimate0.copy()

    def kernel(self) -> Kernel:
        p, g, mats = self.model.params, self.gains, self.model.mats
        par = np.concatenate([plant_header(self.model), [g.k_1, g.k_2, g.gamma_1, p.c_n, p.c_p, p.link_mass],
                              np.asarray(mats.ADT, dtype=float).ravel(), np.asarray(mats.DDT_inv, dtype=float).ravel()])
        return Kernel(params=par, outputs=adaptive_joint_outputs, derivatives=adaptive_joint_derivatives)


# =============================================================================================
# Section 5.2.2: adaptive velocity controller

@njit
def _velocity(lam, lam_dot, phi0, phi0_dot, theta, theta_rate, v_t, v_n, est_x, est_y, v_ref, phi0_max,
              P):  # pragma: no cover - compiled
    """The generated velocity law (5.8), (5.13), (5.14), (5.17) with g2 = φ0,max tanh(φ0/φ0,max)."""
    g0, g1, g2 = g2_tanh(phi0, phi0_max)
    return velocity_law(lam, lam_dot, phi0, phi0_dot, theta, theta_rate, v_t, v_n, est_x, est_y, v_ref, g0, g1, g2, P)


@njit
def velocity_control_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Adaptive velocity controller (5.8), (5.13), (5.14), (5.17) on Γ3.

    ``u = [λ, λ̇, φ0, φ̇0, θ, θ̇, v_t, v_n, θ̂_λ,x, θ̂_λ,y, u_φ]``; ``p = [v_ref (m/s), φ0,max (m), P (25)]``
    (``P`` as ``gen.PARAMS``). ``y = [u_λ = u_λ0 + b u_φ, v_ref, z1, z2, ζ, X_λ, θ̂̇_λ (2), β_λ,1 (2), β_λ,2 (2)]``.
    """
    P = p[2:]
    (z1, z2, zeta, _xn, xl, b1x, b1y, b2x, b2y, edx, edy, ul0, ulb) = _velocity(
        u[0], u[1], u[2], u[3], u[4], u[5], u[6], u[7], u[8], u[9], p[0], p[1], P)
    y[0] = ul0 + ulb * u[10]
    y[1] = p[0]
    y[2] = z1
    y[3] = z2
    y[4] = zeta
    y[5] = xl
    y[6] = edx
    y[7] = edy
    y[8] = b1x
    y[9] = b1y
    y[10] = b2x
    y[11] = b2y


class AdaptiveVelocityController(KernelBlock):
    """Adaptive backstepping velocity controller (5.8), (5.13), (5.14), (5.17) on Γ3.

    Step 1: ``z1 = v_t − v_ref``, virtual control ``ζ = ζ*/X_λ`` (5.8) for λ̇. Step 2:
    ``z2 = λ̇ − ζ``, ``u_λ = ζ̇|_{v_c = θ̂_λ} + X_λ z1 − k_λ,2 z2`` (5.13), with ζ̇ (5.11)–(5.12) computed
    exactly by the symbolic derivation (it contains φ̈0 = u_φ, hence the input ``u_phi0``). Update law
    (5.17) ``θ̂̇_λ = −γ_2 (β_λ,1 z1 + β_λ,2 z2)``, output as ``current_estimate_velocity_rate`` and
    integrated by :class:`VelocityCurrentEstimator` (a separate block, so that the orientation
    controller can read θ̂_λ without an algebraic loop). Along the closed loop on Γ3 (5.18):
    ``V̇2 = −(c_t/m + k_λ,1) z1² − k_λ,2 z2²``.

    Inputs ``lambda``, ``lambda_dot``, ``phi0``, ``phi0_dot``, ``theta``, ``theta_rate``,
    ``body_velocity``, ``current_estimate_velocity``, ``u_phi0``. Outputs ``u_lambda`` (rad/s²),
    ``v_ref`` (m/s), ``velocity_error`` z1 (m/s), ``lambda_dot_error`` z2 (rad/s), ``lambda_dot_ref``
    ζ (rad/s), ``x_lambda`` X_λ, ``current_estimate_velocity_rate`` (2) and ``velocity_regressor``
    ``[β_λ,1, β_λ,2]`` (columns ``regressor_beta1_x, regressor_beta1_y, regressor_beta2_x,
    regressor_beta2_y``; what the PE diagnostic reads). Kernel :func:`velocity_control_outputs`.
    """

    name = "velocity_control"
    input_names = ("lambda", "lambda_dot", "phi0", "phi0_dot", "theta", "theta_rate", "body_velocity",
                   "current_estimate_velocity", "u_phi0")
    output_names = ("u_lambda", "v_ref", "velocity_error", "lambda_dot_error", "lambda_dot_ref", "x_lambda",
                    "current_estimate_velocity_rate", "velocity_regressor")
    output_shapes = {"u_lambda": (), "v_ref": (), "velocity_error": (), "lambda_dot_error": (),
                     "lambda_dot_ref": (), "x_lambda": (), "current_estimate_velocity_rate": (2,),
                     "velocity_regressor": (4,)}
    output_columns = {"current_estimate_velocity_rate": ("current_estimate_velocity_rate_x",
                                                         "current_estimate_velocity_rate_y"),
                      "velocity_regressor": ("regressor_beta1_x", "regressor_beta1_y", "regressor_beta2_x",
                                             "regressor_beta2_y")}
    feedthrough = True

    def __init__(self, model: ControlOrientedModel, inv: GaitInvariants, gains: AdaptiveGains, *, v_ref: float,
                 phi0_max: float) -> None:
        self.v_ref = _positive("control.velocity_ref", v_ref)
        self.phi0_max = _positive("control.phi0_max", phi0_max)
        self.P = _params(model, inv, gains)

    def kernel(self) -> Kernel:
        return Kernel(params=np.concatenate([[self.v_ref, self.phi0_max], self.P]), outputs=velocity_control_outputs)


@njit
def velocity_estimator_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``y = θ̂_λ = x`` (m/s; no feedthrough)."""
    y[0] = x[0]
    y[1] = x[1]


@njit
def velocity_estimator_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """``θ̂̇_λ`` = ``u`` (the rate (5.17) the velocity controller outputs, m/s²)."""
    dx[0] = u[0]
    dx[1] = u[1]


class VelocityCurrentEstimator(KernelBlock):
    """The velocity controller's current estimate θ̂_λ (states ``theta_hat_lambda_x/_y``), integrating (5.17).

    Input ``current_estimate_velocity_rate``; output ``current_estimate_velocity`` (columns
    ``current_estimate_velocity_x/_y``, m/s). No feedthrough: the estimate is a state. Kernels
    :func:`velocity_estimator_outputs`, :func:`velocity_estimator_derivatives` (``p`` empty).
    """

    name = "velocity_estimator"
    state_names = ("theta_hat_lambda_x", "theta_hat_lambda_y")
    input_names = ("current_estimate_velocity_rate",)
    output_names = ("current_estimate_velocity",)
    output_shapes = {"current_estimate_velocity": (2,)}
    output_columns = {"current_estimate_velocity": ("current_estimate_velocity_x", "current_estimate_velocity_y")}
    feedthrough = False

    def __init__(self, *, estimate0=(0.0, 0.0)) -> None:
        self.estimate0 = np.asarray(estimate0, dtype=float).reshape(2)

    def initial_state(self) -> np.ndarray:
        return self.estimate0.copy()

    def kernel(self) -> Kernel:
        return Kernel(params=np.zeros(0), outputs=velocity_estimator_outputs,
                      derivatives=velocity_estimator_derivatives)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any], z: np.ndarray | None = None) -> dict[str, Any]:
        return super().outputs(t, x, _no_inputs(self, {"current_estimate_velocity_rate": 2}), z)


# =============================================================================================
# Section 5.2.3: orientation controller

# p of the orientation controller: θ_ref, v_ref, φ0,max, enabled, compensate, then P
_O_SCALARS = 5


@njit
def orientation_control_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Orientation controller (5.24), optionally with ψ3 λ̈ of (5.21) compensated.

    ``u = [θ, θ̇, λ, λ̇, φ0, φ̇0, θ̂_λ,x, θ̂_λ,y]`` (+ ``[v_t, v_n]`` when compensating);
    ``p = [θ_ref (rad), v_ref (m/s), φ0,max (m), enabled (0/1), compensate (0/1), P (25)]``.
    θ̃ = wrap(θ − θ_ref) to (−π, π]; ``u_λ = u_λ0 + b u_φ`` from the velocity law when compensating
    (else u_λ0 = b = 0). ``y = [u_φ (m/s²), θ_ref, θ̃, divisor of u_φ, ψ3]`` with u_φ = 0 when disabled.
    """
    P = p[_O_SCALARS:]
    v_ref = p[1]
    phi0_max = p[2]
    compensate = p[4] != 0.0
    err = wrap_angle_k(u[0] - p[0])
    g0, g1, g2 = g2_tanh(u[4], phi0_max)
    ul0 = 0.0
    ulb = 0.0
    if compensate:
        law = _velocity(u[2], u[3], u[4], u[5], u[0], u[1], u[8], u[9], u[6], u[7], v_ref, phi0_max, P)
        ul0 = law[11]
        ulb = law[12]
    (_th2, _th3, _th4_0, th4_uphi, psi3, _nu, u_thesis, u_comp) = orientation_law(
        u[2], u[3], u[4], u[5], u[0], u[1], u[6], u[7], v_ref, err, ul0, ulb, g0, g1, g2, P)
    if p[3] == 0.0:
        y[0] = 0.0
    elif compensate:
        y[0] = u_comp
    else:
        y[0] = u_thesis
    y[1] = p[0]
    y[2] = err
    y[3] = th4_uphi + psi3 * ulb if compensate else th4_uphi
    y[4] = psi3


class AdaptiveOrientationController(KernelBlock):
    """Feedback-linearising orientation controller (5.24) with the estimate θ̂_λ (Assumption 10).

    ``u_φ = [ν − θ⁽⁴⁾|_{u=0}] / (ψ̂1 g2'(φ0))``, ``ν = −k_φ,3 θ̃⁽³⁾ − k_φ,2 θ̃̈ − k_φ,1 θ̃̇ − k_φ,0 θ̃``, so
    that ``θ̃⁽⁴⁾ = ν + ψ3 λ̈`` (5.27) — (5.24) leaves ψ3 λ̈ uncompensated because u_λ (5.13) contains
    φ̈0. θ̃ = θ − θ_ref is wrapped to (−π, π]; θ̃̇ = θ̇ is measured; θ̃̈, θ̃⁽³⁾ come from (5.20) with
    v_t = v_ref, φ = φ_ref and θ̂_λ (the thesis's Γ2 design).

    ``compensate_lambda_ddot = True`` (beyond the thesis): the block evaluates the velocity law's
    affine dependence ``u_λ = u_λ0 + b u_φ`` itself and solves the coupling exactly,
    ``u_φ = (ν − θ⁽⁴⁾|_{u=0} − ψ3 u_λ0)/(ψ̂1 g2' + ψ3 b)``, so ``θ̃⁽⁴⁾ = ν`` on Γ2. It then also reads
    ``body_velocity``. ``enabled = False`` gives u_φ = 0 (the first runs of Section 5.4.1).

    Outputs ``u_phi0`` (m/s²), ``theta_ref`` (rad), ``orientation_error`` θ̃ (rad), ``offset_gain``
    (the divisor of u_φ: ψ̂1 g2' in (5.24), ψ̂1 g2' + ψ3 b when compensating; near 0 means singular) and
    ``psi3`` (the λ̈ coefficient of (5.21); identically 0 when ēᵀΦ'(λ) ≡ 0, e.g. N = 10, δ = 40°).
    Kernel :func:`orientation_control_outputs`.
    """

    name = "orientation_control"
    output_names = ("u_phi0", "theta_ref", "orientation_error", "offset_gain", "psi3")
    output_shapes = {"u_phi0": (), "theta_ref": (), "orientation_error": (), "offset_gain": (), "psi3": ()}
    feedthrough = True

    def __init__(self, model: ControlOrientedModel, inv: GaitInvariants, gains: AdaptiveGains, *, theta_ref: float,
                 v_ref: float, phi0_max: float, enabled: bool = True, compensate_lambda_ddot: bool = False) -> None:
        if not math.isfinite(theta_ref):
            raise ValueError(f"control.orientation_ref = {theta_ref!r}: must be finite (rad)")
        self.theta_ref = float(theta_ref)
        self.v_ref = _positive("control.velocity_ref", v_ref)
        self.phi0_max = _positive("control.phi0_max", phi0_max)
        self.enabled = bool(enabled)
        self.compensate = bool(compensate_lambda_ddot)
        self.P = _params(model, inv, gains)
        base = ("theta", "theta_rate", "lambda", "lambda_dot", "phi0", "phi0_dot", "current_estimate_velocity")
        self.input_names = base + (("body_velocity",) if self.compensate else ())

    def kernel(self) -> Kernel:
        head = [self.theta_ref, self.v_ref, self.phi0_max, float(self.enabled), float(self.compensate)]
        return Kernel(params=np.concatenate([head, self.P]), outputs=orientation_control_outputs)


# =============================================================================================
# the whole loop


def adaptive_blocks(model: ControlOrientedModel, spec) -> list[AbstractBlock]:
    """Every block of the Chapter 5 loop except ``model``: ``ClosedLoop(adaptive_blocks(model, spec) + [model])``.

    ``spec`` is a :class:`uwsnake.scenarios.adaptive.AdaptiveSpec` (or any object with its
    attributes: ``gains``, ``velocity_ref``, ``orientation_ref``, ``orientation_control``,
    ``compensate_lambda_ddot``, ``phi0_max``, ``saturation_stop_slope``, ``gait_amplitude``,
    ``gait_phase_shift``, ``gait_profile``, ``lambda_dot0``, ``initial_estimate_joint``,
    ``initial_estimate_velocity``).
    """
    if not isinstance(model, ControlOrientedModel):
        raise TypeError(f"the Chapter 5 controllers are designed on the control-oriented model (2.33), "
                        f"not {type(model).__name__}")
    inv = gait_invariants(model.n, spec.gait_amplitude, spec.gait_profile, spec.gait_phase_shift)
    g = spec.gains
    return [
        IdealSensors(model),
        AbsoluteVelocitySensors(model),
        VelocityCurrentEstimator(estimate0=spec.initial_estimate_velocity),
        AdaptiveOrientationController(model, inv, g, theta_ref=spec.orientation_ref, v_ref=spec.velocity_ref,
                                      phi0_max=spec.phi0_max, enabled=spec.orientation_control,
                                      compensate_lambda_ddot=spec.compensate_lambda_ddot),
        AdaptiveVelocityController(model, inv, g, v_ref=spec.velocity_ref, phi0_max=spec.phi0_max),
        OffsetCompensators(phi0_max=spec.phi0_max, lambda_dot0=spec.lambda_dot0,
                           stop_slope=spec.saturation_stop_slope),
        SaturatedVHCGait(spec.gait_amplitude, spec.gait_profile, spec.gait_phase_shift, phi0_max=spec.phi0_max),
        AdaptiveJointController(model, g, estimate0=spec.initial_estimate_joint),
    ]
