"""Proportional line-of-sight guidance for straight paths: (3.10a) without the integral (σ = 0).

The worked example of docs/registry.md: a new guidance law is this module plus one scenario file
(``scenarios/builtin/los-straight-line.toml``). The module holds the compiled kernel, the block,
the parameter dataclass read from ``[guidance] kind = "proportional_los"``, and the one call that
registers the law with the Chapter 3 control stack (reference filter (3.13), model-based
orientation controller (3.11), offset filter, gait (3.7), joint control).

Without the integral a current across the path leaves a steady cross-track error. The cross-track
error e of the controlled point moves as ``ė = U sin(θ − γ) + v̄_n,rel cos(θ − γ) + V_⊥`` ((3.16)
for γ = 0: U = v_t,rel the forward speed through the water, V_⊥ the current component across the
path), and v̄_n,rel decays at constant heading (its equation in (3.16), Y < 0). So ė = 0 needs
``sin(θ − γ) = −V_⊥ / U`` — the crab angle (3.15) — and with ``θ − γ = −arctan(e/Δ)`` that is
:func:`los_equilibrium`, ``e = Δ V_⊥ / √(U² − V_⊥²)``. Integral LOS (:mod:`uwsnake.guidance.ilos`)
carries this offset in its state instead, ``σ y_int`` (3.17), and drives e to zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..registry import AbstractParameters, param
from ..scenarios.guidance import describe_straight_line, read_straight_line, register_orientation_guidance
from ..sim.kernel import Kernel, KernelBlock, njit
from .paths import StraightLine, straight_line_path_frame

__all__ = ["ProportionalLOSGuidance", "ProportionalLOSParameters", "los_outputs", "los_equilibrium"]

# Parameter vector of the kernel: [point_x (m), point_y (m), γ (rad), Δ (m)].


@njit
def los_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """(3.10a) with σ = 0, in the path frame: ``θ_ref = γ − arctan(ȳ / Δ)`` (rad), and ȳ (m).

    ``x`` is empty (the law has no state), ``u = guidance_position`` (2, m),
    ``p = [point_x, point_y, γ, Δ]``; ``y = [theta_ref_cmd, cross_track_error]``. ȳ is the
    cross-track error of the controlled point (:func:`~uwsnake.guidance.paths.straight_line_path_frame`);
    γ = 0 is the thesis's x axis.
    """
    e = straight_line_path_frame(u[0], u[1], p[0], p[1], p[2])[1]
    y[0] = p[2] - math.atan(e / p[3])
    y[1] = e


class ProportionalLOSGuidance(KernelBlock):
    """Proportional LOS in the path frame of a :class:`StraightLine`: (3.10a) with σ = 0.

    .. math::
        θ_{ref} = γ − \\arctan(ȳ / Δ)

    with ȳ the cross-track error of the controlled point and γ the path angle. It steers towards
    the point a lookahead distance Δ ahead on the path; in a current across the path it settles
    at the offset :func:`los_equilibrium` (no integral action).

    Input ``guidance_position`` (the controlled point, m). Outputs ``theta_ref_cmd`` (rad) and
    ``cross_track_error`` (m). No state.

    Compiled kernel: :func:`los_outputs`, parameter vector ``[point_x, point_y, γ, Δ]``.

    Parameters
    ----------
    path : StraightLine
    lookahead : float
        Δ > 0, m.
    """

    name = "guidance"
    state_names = ()
    input_names = ("guidance_position",)
    output_names = ("theta_ref_cmd", "cross_track_error")
    output_shapes = {"theta_ref_cmd": (), "cross_track_error": ()}
    feedthrough = True

    def __init__(self, path: StraightLine, *, lookahead: float) -> None:
        if not (math.isfinite(lookahead) and lookahead > 0):
            raise ValueError(f"guidance.lookahead = {lookahead!r}: must be a finite number > 0 (m)")
        self.path = path
        self.lookahead = float(lookahead)

    def kernel(self) -> Kernel:
        return Kernel(params=self.path.parameters() + [self.lookahead], outputs=los_outputs)


def los_equilibrium(forward_speed: float, current_cross: float, *, lookahead: float) -> float:
    """Steady cross-track error of proportional LOS, m: ``e = Δ V_⊥ / √(U² − V_⊥²)``.

    ``forward_speed`` U is the forward speed through the water (v_t,rel, m/s), ``current_cross``
    V_⊥ the current component across the path (left positive, m/s), ``lookahead`` Δ (m). It is
    ``−Δ tan θ_eq`` with θ_eq the crab angle (3.15), and equals ``σ y_int`` at the integral LOS
    equilibrium (3.17). Raises ``ValueError`` when |V_⊥| >= U (no equilibrium).
    """
    if abs(current_cross) >= forward_speed:
        raise ValueError(f"current across the path |V_y| = {abs(current_cross):.4g} m/s: must be below the forward "
                         f"speed {forward_speed:.4g} m/s for an equilibrium to exist")
    return lookahead * current_cross / math.sqrt(forward_speed ** 2 - current_cross ** 2)


@dataclass(frozen=True, kw_only=True)
class ProportionalLOSParameters(AbstractParameters):
    """``[guidance] kind = "proportional_los"``: the straight path and the lookahead Δ."""

    kind = "proportional_los"

    path: StraightLine = param(StraightLine(), read=read_straight_line, dump=describe_straight_line,
                               doc="the straight path: point (m) and direction γ (rad)")
    lookahead: float = param(unit="m", gt=0, doc="lookahead distance Δ of (3.10a)")

    def block(self) -> ProportionalLOSGuidance:
        """The guidance block with these parameters."""
        return ProportionalLOSGuidance(self.path, lookahead=self.lookahead)


register_orientation_guidance("proportional_los", parameters=ProportionalLOSParameters,
                              block=ProportionalLOSParameters.block,
                              description="proportional LOS, (3.10a) with sigma = 0, with the orientation "
                                          "controller (3.11)")
