"""Virtual holonomic constraints (thesis Ch. 4): the gait (4.1), its compensators (4.2) and the
body-shape controller (4.3)."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..models.base import AbstractRobotModel
from ..sim.blocks import AbstractBlock

__all__ = ["VHCCompensators", "VHCGait", "BodyShapeController", "wrap_angle"]


def wrap_angle(a: float) -> float:
    """``a`` wrapped to (−π, π]."""
    if -math.pi < a <= math.pi:
        return a
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


class VHCCompensators(AbstractBlock):
    """The dynamic compensators (4.2), ``λ̈ = u_λ``, ``φ̈0 = u_φ0``.

    States ``lambda``, ``lambda_dot``, ``phi0``, ``phi0_dot``; inputs ``u_lambda``, ``u_phi0``
    (they enter only the derivatives, so the outputs have no feedthrough).
    """

    name = "compensators"
    state_names = ("lambda", "lambda_dot", "phi0", "phi0_dot")
    input_names = ("u_lambda", "u_phi0")
    output_names = ("lambda", "lambda_dot", "phi0", "phi0_dot")
    feedthrough = False

    def __init__(self, *, lambda_dot0: float = math.pi / 2, lambda0: float = 0.0, phi00: float = 0.0) -> None:
        self.x0 = np.array([lambda0, lambda_dot0, phi00, 0.0], dtype=float)

    def initial_state(self) -> np.ndarray:
        return self.x0.copy()

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        return np.array([x[1], u["u_lambda"], x[3], u["u_phi0"]])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        return {"lambda": x[0], "lambda_dot": x[1], "phi0": x[2], "phi0_dot": x[3]}


class VHCGait(AbstractBlock):
    """The VHC (4.1), ``φ_i,ref = α g(i) sin(λ + (i−1)δ) + φ0``, and its time derivatives.

    ``φ̇_ref = Φ'(λ) λ̇ + b φ̇0``, ``φ̈_ref = −Φ(λ) λ̇² + Φ'(λ) u_λ + b u_φ0`` with
    ``Φ(λ) = [α g(i) sin(λ + (i−1)δ)]`` (erratum to (4.3): Φ includes the profile g(i)) and
    ``b = [1 … 1]`` (Remark 4.2). Outputs also ``dphi_ref_dlambda`` = Φ'(λ). With ``phi0_limit``
    the offset entering the references is saturated at ±φ0,max (Section 4.4.2).
    """

    name = "gait"
    input_names = ("lambda", "lambda_dot", "phi0", "phi0_dot", "u_lambda", "u_phi0")
    output_names = ("phi_ref", "dphi_ref", "ddphi_ref", "dphi_ref_dlambda")
    feedthrough = True

    def __init__(self, amplitude: float, profile: Sequence[float], phase_shift: float, *,
                 phi0_limit: float = math.inf) -> None:
        self._amp = float(amplitude) * np.asarray(profile, dtype=float)
        self._phase = np.arange(len(self._amp)) * float(phase_shift)
        if not phi0_limit > 0:
            raise ValueError(f"control.phi0_limit = {phi0_limit!r}: must be > 0")
        self.phi0_limit = float(phi0_limit)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        arg = u["lambda"] + self._phase
        s = self._amp * np.sin(arg)
        c = self._amp * np.cos(arg)
        ld = u["lambda_dot"]
        phi0, dphi0, uphi = u["phi0"], u["phi0_dot"], u["u_phi0"]
        if abs(phi0) > self.phi0_limit:          # saturated offset (Section 4.4.2): no rate through it
            phi0, dphi0, uphi = math.copysign(self.phi0_limit, phi0), 0.0, 0.0
        return {"phi_ref": s + phi0, "dphi_ref": c * ld + dphi0,
                "ddphi_ref": -s * ld * ld + c * u["u_lambda"] + uphi, "dphi_ref_dlambda": c}


class BodyShapeController(AbstractBlock):
    """The PD body-shape controller (4.3) that practically stabilises the VHCs:

    .. math::
        u = k_p(Dθ + Φ(λ) + bφ0) + k_d(D\\dot θ + Φ'(λ)\\dot λ + b\\dot φ0) + k_{uλ}Φ'(λ)u_λ + k_{uφ} b u_{φ0}

    With ``Dθ = −φ`` (2.1) the first two terms are ``k_p(φ_ref − φ) + k_d(φ̇_ref − φ̇)``: the printed
    signs are right for (2.18), where ``−Dᵀu`` drives the joints with ``φ̈ = D M⁻¹ Dᵀ u + …`` and
    ``D M⁻¹ Dᵀ`` is positive definite. On the complex model this loop is stiff (joint modes near
    −4 500 1/s for Mamba): use a stiff solver (LSODA, BDF).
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

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        phi, dphi = self.model.joint_coordinates(u["plant_state"])
        return {"u": self.kp * (u["phi_ref"] - phi) + self.kd * (u["dphi_ref"] - dphi)
                + self.k_u_lambda * u["dphi_ref_dlambda"] * u["u_lambda"] + self.k_u_phi * u["u_phi0"]}
