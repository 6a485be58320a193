"""Feedback-linearising joint controllers, thesis (2.45), (2.46) with the PD law (2.47)."""

from __future__ import annotations


import numpy as np

from ..models.base import KIND_COMPLEX
from ..models.complex import (ComplexModel, chain_solve2, complex_commanded_acceleration, complex_terms_force,
                              complex_terms_mass_apply, complex_terms_term)
from ..models.control_oriented import _P_SCALARS as CO_P_SCALARS
from ..models.control_oriented import (ControlOrientedModel, control_oriented_current,
                                       relative_velocity_k)
from ..sim.kernel import Command, Kernel, KernelBlock, njit

__all__ = ["JointGains", "FeedbackLinearizingJointController", "joint_controller_for",
           "feedback_linearizing_outputs", "feedback_linearizing_command", "joint_pd_new_input"]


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


@njit
def joint_pd_new_input(kp, kd, x, n, kind, phi_ref, dphi_ref, ddphi_ref, ubar):  # pragma: no cover - compiled
    """ū of (2.47) into ``ubar``: ``φ̈_ref − k_d (φ̇ − φ̇_ref) − k_p (φ − φ_ref)``."""
    k = n - 1
    for i in range(k):
        if kind == KIND_COMPLEX:
            phi = x[i + 1] - x[i]
            dphi = x[n + 3 + i] - x[n + 2 + i]
        else:
            phi = x[i]
            dphi = x[k + 3 + i]
        ubar[i] = ddphi_ref[i] - kd * (dphi - dphi_ref[i]) - kp * (phi - phi_ref[i])


@njit
def feedback_linearizing_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Joint torques/forces ``u`` of (2.46) (complex) or (2.45) (control-oriented) with ū of (2.47).

    Inputs ``[plant_state (2N+4), φ_ref, φ̇_ref, φ̈_ref (N−1 each)]``, for the complex model followed
    by the shared term :func:`~uwsnake.models.complex.complex_terms` (M, F, ... of (2.18)) of the
    model the controller believes in, at ``plant_state``; ``p = [k_p, k_d, model parameters]`` (the
    model's own parameter vector, so the controller acts on the model it was built for). When that
    model is the plant's, a fused loop computes the term once for both (docs/kernels.md, "Shared terms").

    Complex model: (2.46) is ``u = (D M⁻¹ Dᵀ)⁻¹ (D M⁻¹ F + ū)`` with ``M θ̈ = F − Dᵀu`` (2.18a). It
    makes ``D θ̈ = −ū`` (φ̈ = ū, φ = −Dθ) while ``eᵀ M θ̈ = eᵀ F`` (``D e = 0``), which fixes
    ``θ̈* = −D̄ū + e α``, ``α = (eᵀF + (M e)ᵀ D̄ ū)/(eᵀ M e)``. The torques are then the unique
    solution of ``Dᵀ u = F − M θ̈*`` (its right-hand side is orthogonal to e by construction):
    ``u = (D Dᵀ)⁻¹ D (F − M θ̈*)`` — the same u as (2.46), computed without inverting M.

    ``D̄ū`` and ``(D Dᵀ)⁻¹`` are applied by the running sums of
    :func:`~uwsnake.models.complex.chain_solve2`, ``M e`` and ``M w`` by
    :func:`~uwsnake.models.complex.complex_terms_mass_apply` on the shared term: without added mass
    that term is the O(N) one and M is never formed, so the law costs O(N) too.
    """
    kp = p[0]
    kd = p[1]
    mp = p[2:]
    kind = int(mp[0])
    n = int(mp[1])
    k = n - 1
    xp = u[:2 * n + 4]
    r = 2 * n + 4
    if kind == KIND_COMPLEX:
        T = u[r + 3 * k:]                               # the shared term of (2.18), either form
        F = complex_terms_force(T, mp)
        buf = np.empty(4 * n + 6 * k)                   # one allocation: ū, θ̈*, M e, M θ̈*, scratch
        ubar = buf[:k]
        th = buf[k:k + n]
        me = buf[k + n:k + 2 * n]
        res = buf[k + 2 * n:k + 3 * n]
        scratch = buf[k + 3 * n:]
        joint_pd_new_input(kp, kd, xp, n, kind, u[r:r + k], u[r + k:r + 2 * k], u[r + 2 * k:r + 3 * k], ubar)
        complex_commanded_acceleration(T, mp, ubar, th, me, scratch)    # θ̈* = −D̄ū + e α
        qa = scratch[:k]
        qb = scratch[k:2 * k]
        complex_terms_mass_apply(T, mp, th, res, scratch[2 * k:3 * k], scratch[3 * k:4 * k])   # M θ̈*
        for j in range(k):                              # u = (D Dᵀ)⁻¹ D (F − M θ̈*), (D v)_j = v_j − v_{j+1}
            qa[j] = (F[j] - res[j]) - (F[j + 1] - res[j + 1])
            qb[j] = 0.0
        chain_solve2(qa, qb, k)
        for i in range(k):
            y[i] = qa[i]
        return
    buf = np.empty(2 * k)                              # one allocation for ū and the bracket of (2.45)
    ubar = buf[:k]
    joint_pd_new_input(kp, kd, xp, n, kind, u[r:r + k], u[r + k:r + 2 * k], u[r + 2 * k:r + 3 * k], ubar)
    # (2.45): u = (D Dᵀ)⁻¹ [m ū + c_n φ̇ − c_p v_t,rel A Dᵀ φ]
    m = mp[4]
    c_n = mp[6]
    c_p = mp[7]
    o = CO_P_SCALARS                       # A Dᵀ and (D Dᵀ)⁻¹ at mp[o + i k + j], mp[o + 3 k² + i k + j]
    vcx, vcy, _, _, _, _, _, _ = control_oriented_current(t, xp, mp)
    vt_rel, _ = relative_velocity_k(xp[k], xp[2 * k + 4], xp[2 * k + 5], vcx, vcy)
    rhs = buf[k:]
    for i in range(k):
        acc = 0.0
        for j in range(k):
            acc += mp[o + i * k + j] * xp[j]
        rhs[i] = m * ubar[i] + c_n * xp[k + 3 + i] - c_p * vt_rel * acc
    for i in range(k):
        acc = 0.0
        for j in range(k):
            acc += mp[o + 3 * k * k + i * k + j] * rhs[j]
        y[i] = acc


@njit
def feedback_linearizing_command(t, x, z, u, p, y):  # pragma: no cover - compiled
    """The joint accelerations ``ū`` (2.47) that (2.45)/(2.46) make the model follow, in place of the
    torques of :func:`feedback_linearizing_outputs` (same inputs): what a fused loop evaluates
    when this law drives the very model it was built for (:class:`uwsnake.sim.kernel.Command`)."""
    kp = p[0]
    kd = p[1]
    kind = int(p[2])
    n = int(p[3])
    k = n - 1
    r = 2 * n + 4
    joint_pd_new_input(kp, kd, u[:r], n, kind, u[r:r + k], u[r + k:r + 2 * k], u[r + 2 * k:r + 3 * k], y)


class FeedbackLinearizingJointController(KernelBlock):
    """Joint controller that makes ``φ̈ = ū`` and tracks the gait with (2.47).

    With it the joint errors ``φ̃ = φ − φ_ref`` obey ``φ̃̈ + k_d φ̃̇ + k_p φ̃ = 0`` (exponentially
    stable for k_p, k_d > 0), whatever the hydrodynamic state.

    * Control-oriented model, (2.45): ``u = (D Dᵀ)⁻¹ [m ū + c_n φ̇ − c_p v_t,rel A Dᵀ φ]``.
    * Complex model, (2.46): ``u = (D M⁻¹ Dᵀ)⁻¹ (D M⁻¹ F + ū)`` where ``M θ̈ = F − Dᵀu`` is (2.18a);
      expanding F gives exactly the printed (2.46). The kernel computes it without inverting M
      (see :func:`feedback_linearizing_outputs`).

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
        self.output_shapes = {"u": (model.n - 1,)}

    def kernel(self) -> Kernel:
        mp = self.model.kernel().params
        terms = ()
        if isinstance(self.model, ComplexModel):      # the terms of (2.18) of the believed model at plant_state
            terms = (complex_terms_term(mp, "plant_state"),)
        return Kernel(np.concatenate([[self.gains.kp, self.gains.kd], mp]), feedback_linearizing_outputs,
                      terms=terms, command=Command(feedback_linearizing_command, mp, "plant_state"))


def joint_controller_for(model, gains: JointGains = JointGains()) -> FeedbackLinearizingJointController:
    """The feedback-linearising controller matching ``model``."""
    return FeedbackLinearizingJointController(model, gains)
