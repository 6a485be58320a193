"""Virtual holonomic constraints (thesis Ch. 4): the gait (4.1), its compensators (4.2) and the
body-shape controller (4.3).

The equations live once, in the compiled kernels of this module (``*_outputs``,
``*_derivatives``: signature ``(t, x, z, u, p, y|dx)``, see :mod:`uwsnake.sim.kernel`); the
blocks' Python methods call them. :func:`wrap_angle_k` is the compiled angle wrap other kernels
call; :func:`wrap_angle` is its Python entry point.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..models.base import PLANT_HEADER, AbstractRobotModel, plant_header, plant_joint
from ..sim.kernel import Kernel, KernelBlock, njit

__all__ = ["VHCCompensators", "VHCGait", "BodyShapeController", "wrap_angle", "wrap_angle_k"]


# ============================================================================ angle wrap
@njit(inline="always")
def wrap_angle_k(a):  # pragma: no cover - compiled
    """``a`` (rad) wrapped to (−π, π]: ``a − 2π ⌈(a − π)/(2π)⌉`` outside that interval.

    Compiled; callable from other kernels. A NaN stays NaN (the Python ``math.ceil`` of the
    former implementation raised ``ValueError`` there).
    """
    if -math.pi < a <= math.pi:
        return a
    return a - 2.0 * math.pi * np.ceil((a - math.pi) / (2.0 * math.pi))


def wrap_angle(a: float) -> float:
    """``a`` (rad) wrapped to (−π, π] (Python entry point of :func:`wrap_angle_k`)."""
    return float(wrap_angle_k(float(a)))


# ============================================================================ compensators (4.2)
@njit
def vhc_compensators_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``y = [λ, λ̇, φ0, φ̇0] = x`` (no feedthrough: ``u`` is not read)."""
    y[0] = x[0]
    y[1] = x[1]
    y[2] = x[2]
    y[3] = x[3]


@njit
def vhc_compensators_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(4.2) ``λ̈ = u_λ``, ``φ̈0 = u_φ0``: ``ẋ = [λ̇, u_λ, φ̇0, u_φ0]``, ``u = [u_λ, u_φ0]``."""
    dx[0] = x[1]
    dx[1] = u[0]
    dx[2] = x[3]
    dx[3] = u[1]


class VHCCompensators(KernelBlock):
    """The dynamic compensators (4.2), ``λ̈ = u_λ``, ``φ̈0 = u_φ0``.

    States ``lambda`` (rad), ``lambda_dot`` (rad/s), ``phi0`` (rad), ``phi0_dot`` (rad/s); inputs
    ``u_lambda`` (rad/s²), ``u_phi0`` (rad/s²) (they enter only the derivatives, so the outputs
    have no feedthrough). Kernels :func:`vhc_compensators_outputs`,
    :func:`vhc_compensators_derivatives`; no parameters (``p`` is empty).
    """

    name = "compensators"
    state_names = ("lambda", "lambda_dot", "phi0", "phi0_dot")
    input_names = ("u_lambda", "u_phi0")
    output_names = ("lambda", "lambda_dot", "phi0", "phi0_dot")
    output_shapes = {"lambda": (), "lambda_dot": (), "phi0": (), "phi0_dot": ()}
    feedthrough = False

    def __init__(self, *, lambda_dot0: float = math.pi / 2, lambda0: float = 0.0, phi00: float = 0.0) -> None:
        self.x0 = np.array([lambda0, lambda_dot0, phi00, 0.0], dtype=float)

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def kernel(self) -> Kernel:
        return Kernel(params=np.zeros(0), outputs=vhc_compensators_outputs,
                      derivatives=vhc_compensators_derivatives)


# ============================================================================ the VHC (4.1)
@njit
def vhc_gait_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """(4.1) and its time derivatives.

    ``u = [λ, λ̇, φ0, φ̇0, u_λ, u_φ0]``; ``p = [K, φ0,max, a_1 … a_K, ψ_1 … ψ_K]`` with K = N − 1
    joints, ``a_i = α g(i)`` (rad), ``ψ_i = (i−1)δ`` (rad), ``φ0,max`` (rad, ``inf`` for no
    saturation). ``y = [φ_ref (K), φ̇_ref (K), φ̈_ref (K), Φ'(λ) (K)]``.
    """
    k = int(p[0])
    limit = p[1]
    lam = u[0]
    ld = u[1]
    phi0 = u[2]
    dphi0 = u[3]
    ul = u[4]
    uphi = u[5]
    if abs(phi0) > limit:            # saturated offset (Section 4.4.2): no rate through it
        phi0 = math.copysign(limit, phi0)
        dphi0 = 0.0
        uphi = 0.0
    for i in range(k):
        a = p[2 + i]
        arg = lam + p[2 + k + i]
        s = a * math.sin(arg)
        c = a * math.cos(arg)
        y[i] = s + phi0
        y[k + i] = c * ld + dphi0
        y[2 * k + i] = -s * ld * ld + c * ul + uphi
        y[3 * k + i] = c


class VHCGait(KernelBlock):
    """The VHC (4.1), ``φ_i,ref = α g(i) sin(λ + (i−1)δ) + φ0``, and its time derivatives.

    ``φ̇_ref = Φ'(λ) λ̇ + b φ̇0``, ``φ̈_ref = −Φ(λ) λ̇² + Φ'(λ) u_λ + b u_φ0`` with
    ``Φ(λ) = [α g(i) sin(λ + (i−1)δ)]`` (erratum to (4.3): Φ includes the profile g(i)) and
    ``b = [1 … 1]`` (Remark 4.2). Outputs also ``dphi_ref_dlambda`` = Φ'(λ). With ``phi0_limit``
    the offset entering the references is saturated at ±φ0,max (Section 4.4.2), and then neither
    φ̇0 nor u_φ0 enters the derivatives. Units: rad, rad/s, rad/s². Kernel :func:`vhc_gait_outputs`.
    """

    name = "gait"
    input_names = ("lambda", "lambda_dot", "phi0", "phi0_dot", "u_lambda", "u_phi0")
    output_names = ("phi_ref", "dphi_ref", "ddphi_ref", "dphi_ref_dlambda")
    feedthrough = True

    def __init__(self, amplitude: float, profile: Sequence[float], phase_shift: float, *,
                 phi0_limit: float = math.inf) -> None:
        from ..gaits import check_gait_arguments
        check_gait_arguments("VHCGait", amplitude=amplitude, profile=profile, phase_shift=phase_shift)
        self._amp = float(amplitude) * np.asarray(profile, dtype=float)
        self._phase = np.arange(len(self._amp)) * float(phase_shift)
        if not phi0_limit > 0:
            raise ValueError(f"control.phi0_limit = {phi0_limit!r}: must be > 0")
        self.phi0_limit = float(phi0_limit)
        k = len(self._amp)
        self.output_shapes = {s: (k,) for s in self.output_names}

    def kernel(self) -> Kernel:
        p = np.concatenate([[float(len(self._amp)), self.phi0_limit], self._amp, self._phase])
        return Kernel(params=p, outputs=vhc_gait_outputs)


# ============================================================================ body-shape control (4.3)
@njit
def body_shape_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """(4.3) ``u = k_p(φ_ref − φ) + k_d(φ̇_ref − φ̇) + k_uλ Φ'(λ) u_λ + k_uφ b u_φ0``.

    ``p = [kind, N, V_x, V_y, k_p, k_d, k_uλ, k_uφ]`` (:func:`plant_header` and the gains);
    ``u = [plant_state (2N+4), φ_ref (N−1), φ̇_ref (N−1), Φ'(λ) (N−1), u_λ, u_φ0]``; ``y = u`` (N−1).
    """
    kind = int(p[0])
    n = int(p[1])
    kp = p[PLANT_HEADER]
    kd = p[PLANT_HEADER + 1]
    kul = p[PLANT_HEADER + 2]
    kuphi = p[PLANT_HEADER + 3]
    k = n - 1
    ns = 2 * n + 4
    xp = u[:ns]
    ul = u[ns + 3 * k]
    uphi = u[ns + 3 * k + 1]
    for i in range(k):                 # joint by joint (plant_joint): no arrays allocated per evaluation
        phi, dphi = plant_joint(kind, n, xp, i)
        y[i] = (kp * (u[ns + i] - phi) + kd * (u[ns + k + i] - dphi)
                + kul * u[ns + 2 * k + i] * ul + kuphi * uphi)


class BodyShapeController(KernelBlock):
    """The PD body-shape controller (4.3) that practically stabilises the VHCs:

    .. math::
        u = k_p(Dθ + Φ(λ) + bφ0) + k_d(D\\dot θ + Φ'(λ)\\dot λ + b\\dot φ0) + k_{uλ}Φ'(λ)u_λ + k_{uφ} b u_{φ0}

    With ``Dθ = −φ`` (2.1) the first two terms are ``k_p(φ_ref − φ) + k_d(φ̇_ref − φ̇)``: the printed
    signs are right for (2.18), where ``−Dᵀu`` drives the joints with ``φ̈ = D M⁻¹ Dᵀ u + …`` and
    ``D M⁻¹ Dᵀ`` is positive definite. On the complex model this loop is stiff (joint modes near
    −4 500 1/s for Mamba): use a stiff solver (LSODA, BDF). φ, φ̇ are the model's joint
    coordinates (:func:`uwsnake.models.base.plant_joint`: joint angles (rad) of the complex
    model, prismatic coordinates (m) of the control-oriented one). Output ``u`` (N−1, N·m).
    Kernel :func:`body_shape_outputs`.
    """

    name = "joint_control"
    input_names = ("plant_state", "phi_ref", "dphi_ref", "dphi_ref_dlambda", "u_lambda", "u_phi0")
    output_names = ("u",)
    feedthrough = True

    def __init__(self, model: AbstractRobotModel, *, kp: float = 20.0, kd: float = 5.0, k_u_lambda: float = 0.01,
                 k_u_phi: float = 0.01) -> None:
        for key, v in (("joint_control.kp", kp), ("joint_control.kd", kd),
                       ("joint_control.k_u_lambda", k_u_lambda), ("joint_control.k_u_phi", k_u_phi)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number >= 0")
        self.model = model
        self.kp, self.kd, self.k_u_lambda, self.k_u_phi = float(kp), float(kd), float(k_u_lambda), float(k_u_phi)
        self.output_shapes = {"u": (model.n - 1,)}

    def kernel(self) -> Kernel:
        return Kernel(params=plant_header(self.model) + [self.kp, self.kd, self.k_u_lambda, self.k_u_phi],
                      outputs=body_shape_outputs)
