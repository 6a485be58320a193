"""``uwsnake analyze``: the averaging-theory prediction for a scenario's gait (Section 2.5).

The analysis is that of the control-oriented model, so the gait is expressed in its units:

* a gait given by ``max_link_angle_deg`` is mapped with Proposition 2.2 (2.43), whatever the
  scenario's model;
* a control-oriented scenario with ``amplitude`` (m) is used as it is;
* a complex-model scenario with a joint-angle amplitude α is first mapped back to θ_max with
  Proposition 2.1 (θ_max = α / (2 sin(δ/2))) and then forward with Proposition 2.2.
  A joint offset in radians is scaled by the same ratio a/α.

The current enters through its body-frame components at the initial heading,
``[V_t, V_n] = R_θ0ᵀ v_c`` (Section 2.5.1 takes them constant).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..gaits import joint_amplitude_control_oriented
from ..scenarios.run import RunScenario
from .averaging import (averaged_eigenvalues, averaged_matrices, k_delta, offset_bound, optimal_phase_shift,
                        relative_forward_speed, steady_state)

__all__ = ["control_oriented_gait", "analyze_scenario"]


def control_oriented_gait(sc: RunScenario) -> tuple[float, float]:
    """``(α, φ0)`` of the scenario's gait in metres (see the module docstring)."""
    g = sc.gait
    if sc.model == "control_oriented":
        return g.amplitude, g.offset.default
    theta_max = g.max_link_angle
    if theta_max is None:
        theta_max = g.amplitude / (2.0 * math.sin(g.phase_shift / 2.0))          # (2.37) inverted
    a = joint_amplitude_control_oriented(theta_max, g.phase_shift, sc.robot.link_length)  # (2.43)
    return a, g.offset.default * a / g.amplitude


def analyze_scenario(sc: RunScenario) -> dict[str, Any]:
    """Predicted steady state, eigenvalues, offset bound and optimal phase shift for ``sc``.

    Keys (SI): ``k_delta``, ``steady_state`` (v_t, v_n, v_theta, v_t_rel, v_n_rel), ``eigenvalues``,
    ``phi0_bound`` (m), ``optimal_phase_shift`` (rad), ``k_delta_optimal``,
    ``v_t_rel_at_optimal_phase_shift``, ``stable``, and the gait used.
    """
    p = sc.robot
    g = sc.gait
    amp, phi0 = control_oriented_gait(sc)
    th0 = sc.heading
    vc = sc.current
    body = (math.cos(th0) * vc[0] + math.sin(th0) * vc[1], -math.sin(th0) * vc[0] + math.cos(th0) * vc[1])
    bound = offset_bound(p)
    eig = averaged_eigenvalues(p, phi0)
    kd = k_delta(g.profile, g.phase_shift)
    best_delta, best_kd = optimal_phase_shift(g.profile)
    out: dict[str, Any] = {
        "scenario": sc.name,
        "gait": {"amplitude": amp, "offset": phi0, "frequency": g.frequency, "phase_shift": g.phase_shift,
                 "profile": list(g.profile), "max_link_angle": g.max_link_angle},
        "current_body": list(body),
        "k_delta": kd,
        "eigenvalues": [float(e) for e in eig],
        "phi0_bound": bound,
        "stable": bool(abs(phi0) < bound),
        "optimal_phase_shift": best_delta,
        "k_delta_optimal": best_kd,
        "v_t_rel_at_optimal_phase_shift": float(relative_forward_speed(
            p, amplitude=amp, frequency=g.frequency, profile=g.profile, phase_shift=best_delta)),
    }
    if out["stable"]:
        ss = steady_state(p, amplitude=amp, frequency=g.frequency, profile=g.profile, phase_shift=g.phase_shift,
                          offset=phi0, current_body=body)
        out["steady_state"] = {"v_t": ss.v_t, "v_n": ss.v_n, "v_theta": ss.v_theta, "v_t_rel": ss.v_t_rel,
                               "v_n_rel": ss.v_n_rel}
        # Strongest head-on current against which the robot still makes headway (v_t > 0 at φ0 = 0).
        out["max_headway_current"] = float(relative_forward_speed(p, amplitude=amp, frequency=g.frequency,
                                                                  profile=g.profile, phase_shift=g.phase_shift))
    else:
        A, _ = averaged_matrices(p, phi0, amplitude=amp, frequency=g.frequency, profile=g.profile,
                                 phase_shift=g.phase_shift)
        out["steady_state"] = None
        out["message"] = (f"|phi0| = {abs(phi0):.6g} m violates (2.60) (bound {bound:.6g} m): the averaged velocity "
                          f"dynamics are unstable (largest eigenvalue {max(np.linalg.eigvals(A).real):.4g} 1/s)")
    return out
