"""Feedback-linearising joint controllers, thesis (2.45), (2.46) with the PD law (2.47)."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..models.complex import ComplexModel
from ..models.control_oriented import ControlOrientedModel
from ..sim.blocks import AbstractBlock

__all__ = ["JointGains", "FeedbackLinearizingJointController", "joint_controller_for"]


class JointGains:
    """Gains of (2.47), ``ū = φ̈_ref − k_d (φ̇ − φ̇_ref) − k_p (φ − φ_ref)``; both must be > 0."""

    __slots__ = ("kp", "kd")

    def __init__(self, kp: float = 20.0, kd: float = 5.0) -> None:
        for key, v in (("joint_control.kp", kp), ("joint_control.kd", kd)):
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number > 0")
        self.kp = float(kp)
        self.kd = float(kd)

    def __repr__(self) -> str:
        return f"JointGains(kp={self.kp}, kd={self.kd})"


class FeedbackLinearizingJointController(AbstractBlock):
    """Joint controller that makes ``φ̈ = ū`` and tracks the gait with (2.47).

    With it the joint errors ``φ̃ = φ − φ_ref`` obey ``φ̃̈ + k_d φ̃̇ + k_p φ̃ = 0`` (exponentially
    stable for k_p, k_d > 0), whatever the hydrodynamic state.

    * Control-oriented model, (2.45): ``u = (D Dᵀ)⁻¹ [m ū + c_n φ̇ − c_p v_t,rel A Dᵀ φ]``.
    * Complex model, (2.46): ``u = (D M⁻¹ Dᵀ)⁻¹ (D M⁻¹ F + ū)`` where ``M θ̈ = F − Dᵀu`` is (2.18a);
      expanding F gives exactly the printed (2.46).

    Inputs ``plant_state``, ``phi_ref``, ``dphi_ref``, ``ddphi_ref``; output ``u``.
    """

    name = "joint_control"
    input_names = ("plant_state", "phi_ref", "dphi_ref", "ddphi_ref")
    output_names = ("u",)
    feedthrough = True

    def __init__(self, model, gains: JointGains = JointGains()) -> None:
        if not isinstance(model, (ComplexModel, ControlOrientedModel)):
            raise TypeError(f"no feedback-linearising controller for {type(model).__name__}")
        self.model = model
        self.gains = gains

    def new_input(self, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        """ū of (2.47) for plant state ``x``."""
        phi, dphi = self.model.joint_coordinates(x)
        g = self.gains
        return u["ddphi_ref"] - g.kd * (dphi - u["dphi_ref"]) - g.kp * (phi - u["phi_ref"])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        x = u["plant_state"]
        ubar = self.new_input(x, u)
        model = self.model
        mats = model.mats
        if isinstance(model, ComplexModel):                       # (2.46)
            M, F, _, _ = model.dynamics_terms(x)
            sol = np.linalg.solve(M, np.column_stack([F, mats.D.T]))
            Minv_F, Minv_DT = sol[:, 0], sol[:, 1:]
            return {"u": np.linalg.solve(mats.D @ Minv_DT, mats.D @ Minv_F + ubar)}
        p = model.params                                          # (2.45)
        phi, theta, _, v_phi, _, v_t, v_n = model.split(x)
        vt_rel, _ = model.relative_velocity(theta, v_t, v_n)
        rhs = p.link_mass * ubar + p.c_n * v_phi - p.c_p * vt_rel * (mats.ADT @ phi)
        return {"u": mats.DDT_inv @ rhs}


def joint_controller_for(model, gains: JointGains = JointGains()) -> FeedbackLinearizingJointController:
    """The feedback-linearising controller matching ``model``."""
    return FeedbackLinearizingJointController(model, gains)
