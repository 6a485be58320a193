"""Free composition: any registered guidance law over any heading / speed layer (docs/composition.md).

A scenario selects the composed stack by giving a ``[heading]`` (and optionally a ``[speed]``)
table next to ``[guidance]``::

    [guidance]                 # a registered guidance law (uwsnake.registry.GUIDANCE_LAWS)
    kind = "integral_los"      # integral_los | proportional_los | path_following | set_based
    ...                        # the law's keys, exactly as in its own stack
    [heading]                  # a registered heading layer (uwsnake.registry.LAYERS, role "heading")
    kind = "vhc"               # model_based_orientation | vhc | heading_pd | adaptive
    [speed]                    # a registered speed layer (role "speed"); omitted: kind = "none"
    kind = "vhc"               # none | vhc | adaptive

The guidance law publishes a heading reference (θ_ref, and θ̇_ref when it computes it exactly) and
possibly a speed reference; the heading layer declares how many derivatives of θ_ref it consumes
and how it sets the joint offset φ0; the speed layer declares whether it consumes a speed
reference and how it sets the gait phase. :func:`composed_connections` states the connections
between them as :class:`~uwsnake.sim.blocks.ClosedLoop`'s ``connect`` / ``aliases`` (blocks keep
their port names), :func:`compose_blocks` builds the blocks, inserting a reference filter where the
layer needs more derivatives than the law publishes, and ``summary.json`` records the connections
(``control.wiring``: in words, and the ``connect`` / ``aliases`` maps the loop is built with). A
combination the equations do not allow is refused with one line saying why.

The existing stacks (``[control]`` tables) are untouched: they keep their own registered entries.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..registry import (GUIDANCE_LAWS, JOINT_CONTROLLERS, OBSERVERS, AbstractParameters, StackContext, StackSpecs, layer, layer_kinds,
                        param, read_parameters, register_guidance_law, register_layer, register_stack)
from .guidance import (ILOSSpec, cross_track_figures, cross_track_metrics, hopeless_current_warnings,
                       read_heading_pd, read_observer, read_orientation_control, read_path_following,
                       read_set_based)
from .reader import ScenarioError, TableReader

__all__ = ["CompositionSpec", "VHCHeadingParameters", "VHCSpeedParameters", "AdaptiveHeadingParameters",
           "NoSpeedParameters", "compose_blocks", "composed_connections", "composition_metrics", "composition_figures"]


# =============================================================================================
# Layer parameters (dataclasses with units and bounds, read by registry.read_parameters)


@dataclass(frozen=True, kw_only=True)
class VHCHeadingParameters(AbstractParameters):
    """``[heading] kind = "vhc"``: the heading controller (4.5) on the compensator state φ0 (4.2)."""

    kind = "vhc"
    epsilon: float = param(0.01, unit="s", gt=0, doc="ε of (4.5)")
    k_n: float = param(10.0, unit="1/s", gt=0, doc="k_n of (4.5)")
    k_1: float = param(0.1, unit="1/s^2", gt=0, doc="k_1 of (4.5)")
    k_2: float = param(0.1, unit="1/s", gt=0, doc="k_2 of (4.5)")
    phi0_limit: float | None = param(None, unit="rad", gt=0,
                                     doc="saturation of φ0 in the gait (Section 4.4.2); none by default")
    filter_omega: float = param(math.pi / 2, unit="rad/s", gt=0,
                                doc="ω_f of the θ_ref filter (3.13), used when the law publishes no θ̇_ref")
    filter_zeta: float = param(1.0, unit="1", gt=0, doc="ζ_f of the θ_ref filter (3.13)")

    @property
    def reference_omega(self) -> float:
        return self.filter_omega

    @property
    def reference_zeta(self) -> float:
        return self.filter_zeta


@dataclass(frozen=True, kw_only=True)
class AdaptiveHeadingParameters(AbstractParameters):
    """``[heading] kind = "adaptive"``: the orientation controller (5.24) tracking the law's θ_ref."""

    kind = "adaptive"
    k_phi_0: float = param(2.0, unit="1/s^4", gt=0, doc="k_φ,0 of (5.24), Table 5.1")
    k_phi_1: float = param(21.0, unit="1/s^3", gt=0, doc="k_φ,1 of (5.24)")
    k_phi_2: float = param(60.0, unit="1/s^2", gt=0, doc="k_φ,2 of (5.24)")
    k_phi_3: float = param(20.0, unit="1/s", gt=0, doc="k_φ,3 of (5.24)")
    filter_omega: float = param(0.5, unit="rad/s", gt=0,
                                doc="ω of the reference model ω⁴/(s+ω)⁴ that gives θ_ref … θ_ref⁽⁴⁾")

    @property
    def reference_omega(self) -> float:
        return self.filter_omega

    reference_zeta = 1.0


@dataclass(frozen=True, kw_only=True)
class VHCSpeedParameters(AbstractParameters):
    """``[speed] kind = "vhc"``: the speed controller (4.6), optionally with integral action, on λ (4.2)."""

    kind = "vhc"
    k_z: float = param(1.0, unit="1/s", gt=0, doc="k_z of (4.6)")
    k_lambda: float = param(22.5, unit="rad/m", gt=0, doc="k_λ of (4.6) (per speed_scale unit)")
    k_speed_integral: float = param(0.0, unit="1/s", ge=0, doc="k_i: integral action on the speed error")
    speed_start_time: float = param(0.0, unit="s", ge=0, doc="(4.6) is off (λ̇ held) before this time")
    speed_scale: float = param(1.0, unit="1", gt=0, doc="multiplies the speed error (100: cm/s)")
    lambda_dot0: float | None = param(None, unit="rad/s", doc="λ̇(0); default the gait frequency ω")
    speed_ref: float | None = param(None, unit="m/s", gt=0,
                                    doc="constant v_ref, required when the guidance law publishes no speed")
    measurement: str = param("head_frame", choices=("head_frame", "forward"),
                             doc="head_frame: v_t,rel of (4.4); forward: v_t,rel along θ (2.20) (speed_forward_rel)")


@dataclass(frozen=True, kw_only=True)
class NoSpeedParameters(AbstractParameters):
    """``[speed] kind = "none"`` (or no ``[speed]``): the gait frequency ω of ``[gait]`` sets the speed."""

    kind = "none"


@dataclass(frozen=True)
class CompositionSpec:
    """The composed stack's layers (``RunScenario.control``): heading and speed kinds and specs."""

    guidance_kind: str
    heading_kind: str
    heading: Any
    speed_kind: str
    speed: Any
    wiring: Mapping[str, str] = field(default_factory=dict)
    #: The loop's explicit wiring (:class:`~uwsnake.sim.blocks.ClosedLoop`), from :func:`composed_connections`.
    connect: Mapping[str, str] = field(default_factory=dict)
    aliases: Mapping[str, str] = field(default_factory=dict)

    def config(self) -> dict[str, Any]:
        def cfg(spec, kind):
            c = spec.config() if hasattr(spec, "config") else {}
            return {**c, "kind": kind}
        return {"kind": "composed", "heading": cfg(self.heading, self.heading_kind),
                "speed": cfg(self.speed, self.speed_kind),
                "wiring": {**self.wiring, "connect": dict(self.connect), "aliases": dict(self.aliases)}}


# =============================================================================================
# The guidance laws (the blocks publish their heading reference under their own port names)


def _ilos_block(sc, spec):
    from ..guidance.ilos import IntegralLOSGuidance
    return IntegralLOSGuidance(spec.path, lookahead=spec.lookahead, integral_gain=spec.integral_gain)


def _plos_block(sc, spec):
    from ..guidance.los import ProportionalLOSGuidance
    return ProportionalLOSGuidance(spec.path, lookahead=spec.lookahead)


def _read_plos(ctx, tab):
    from ..guidance.los import ProportionalLOSParameters
    return read_parameters(ProportionalLOSParameters, tab)


def _vf_block(sc, spec):
    from ..guidance.vector_field import PathFollowingGuidance
    return PathFollowingGuidance(spec.path, speed=spec.speed, k_tran=spec.k_tran, k_int=spec.k_int,
                                 anti_windup=spec.anti_windup)


def _set_based_block(sc, spec):
    from ..guidance.paths import StraightLine
    from ..guidance.set_based import SetBasedGuidance
    return SetBasedGuidance(StraightLine(spec.point, spec.direction), spec.obstacles, path_gain=spec.path_gain,
                            circle_gain=spec.circle_gain, path_speed=spec.path_speed, circle_speed=spec.circle_speed,
                            smoothing_gain=spec.smoothing_gain, smoothing_delay=spec.smoothing_delay,
                            sample_period=spec.sample_period, current_compensation=spec.current_compensation)


def _path_metrics(sc, result) -> dict[str, Any]:
    """The (signed) distance to the implicit path as the signal ``path_error`` (m) and its statistics
    over the last quarter of the run."""
    from ..metrics import time_average
    path = sc.guidance.path
    t = result.t
    e = path.distances(np.column_stack([result["p_x"], result["p_y"]]))
    result.signals["path_error"] = e
    result.units["path_error"] = "m"
    t0 = t[0] + 0.75 * (t[-1] - t[0])
    return {"path_error_final": float(e[-1]), "path_error_mean_end": time_average(t, e, t0),
            "path_error_max_abs_end": float(np.max(np.abs(e[t >= t0])))}


def _set_based_metrics(sc, result) -> dict[str, Any]:
    from ..metrics import set_based_metrics
    return set_based_metrics(result)


def _vf_figures(sc, result, metrics) -> list:
    from .. import plotting
    return [("manoeuvring.png", plotting.manoeuvring_figure(result, sc.guidance.path))]


def _obstacle_figures(sc, result, metrics) -> list:
    from .. import plotting
    return [("obstacle_avoidance.png", plotting.obstacle_figure(result, sc.guidance, metrics))]


register_guidance_law(kind="integral_los", read=lambda ctx, tab: read_parameters(ILOSSpec, tab), block=_ilos_block,
                      heading_output="theta_ref_cmd", metrics=cross_track_metrics, figures=cross_track_figures,
                      description="integral LOS (3.10) along a straight line")
register_guidance_law(kind="proportional_los", read=_read_plos, block=_plos_block, heading_output="theta_ref_cmd",
                      metrics=cross_track_metrics, figures=cross_track_figures,
                      description="proportional LOS (3.10a) along a straight line")
register_guidance_law(kind="path_following", read=lambda ctx, tab: read_path_following(tab), block=_vf_block,
                      heading_output="theta_ref", heading_rate_output="dtheta_ref", speed_output="v_ref",
                      current_input="current_estimate", metrics=_path_metrics, figures=_vf_figures,
                      description="path-following vector field (4.13)-(4.15) to an implicit path")
register_guidance_law(kind="set_based", read=lambda ctx, tab: read_set_based(tab, ctx.robot, ctx.position),
                      block=_set_based_block, heading_output="theta_ref", current_input="current_estimate",
                      metrics=_set_based_metrics, figures=_obstacle_figures,
                      description="set-based guidance with obstacle avoidance (Algorithm 1, (6.4)-(6.7))")


# =============================================================================================
# The heading layers


_ADAPTIVE_MODEL_NOTE = ("(5.2), (5.13) and (5.24) are derived on the control-oriented model (2.33) (on the complex model "
                        "opt in to a design-model mapping: speed.design_model = \"control_oriented\", docs/composition.md)")


def _model_based_blocks(sc, model, spec) -> list:
    from ..control.orientation import ModelBasedOrientationController
    g = sc.gait
    vhc_phase = layer("speed", sc.control.speed_kind).phase != "clock"
    return [ModelBasedOrientationController(k_theta=spec.k_theta, lambda_1=spec.lambda_1, lambda_2=spec.lambda_2,
                                            amplitude=g.amplitude, profile=g.profile, frequency=g.frequency,
                                            phase_shift=g.phase_shift, start_time=spec.start_time,
                                            min_speed=spec.min_speed, speed_scale=spec.speed_scale,
                                            phase_input=vhc_phase)]


def _vhc_heading_blocks(sc, model, spec) -> list:
    from ..control.manoeuvring import HeadingController
    return [HeadingController(epsilon=spec.epsilon, k_n=spec.k_n, k_1=spec.k_1, k_2=spec.k_2)]


def _pd_blocks(sc, model, spec) -> list:
    from ..control.manoeuvring import HeadingPD
    return [HeadingPD(k_p=spec.k_p, k_d=spec.k_d, limit=spec.offset_limit)]


def _adaptive_heading_blocks(sc, model, spec) -> list:
    return []                        # built with the adaptive speed layer (they share Γ2, Γ3)


register_layer(kind="model_based_orientation", role="heading",
               read=lambda ctx, tab: read_orientation_control(tab, ctx.model, ctx.robot), blocks=_model_based_blocks,
               sensors=lambda spec: (spec.epsilon, spec.speed_measurement), derivatives=2, offset="command",
               description="model-based orientation controller (3.11) with its offset filter")
register_layer(kind="vhc", role="heading", read=lambda ctx, tab: read_parameters(VHCHeadingParameters, tab),
               blocks=_vhc_heading_blocks, derivatives=1, offset="acceleration",
               description="VHC heading controller (4.5) on the offset compensator (4.2)")
register_layer(kind="heading_pd", role="heading", read=lambda ctx, tab: read_heading_pd(tab), blocks=_pd_blocks,
               derivatives=1, offset="direct", description="PD heading controller (6.8)")
register_layer(kind="adaptive", role="heading", read=lambda ctx, tab: read_parameters(AdaptiveHeadingParameters, tab),
               blocks=_adaptive_heading_blocks, derivatives=4, offset="acceleration",
               models=("control_oriented",), model_note=_ADAPTIVE_MODEL_NOTE,
               partners=("adaptive",),
               partner_note="(5.24) is designed on the manifold Γ2 that only the adaptive velocity controller (5.13) "
                            "keeps, and uses its current estimate",
               description="adaptive orientation controller (5.24), extended to a time-varying θ_ref")


# =============================================================================================
# The speed layers


@dataclass(frozen=True)
class AdaptiveSpeedSpec:
    """``[speed] kind = "adaptive"``: the Chapter 5 spec (:class:`~uwsnake.scenarios.adaptive.AdaptiveSpec`;
    its orientation reference is unused, θ_ref comes from the guidance law)."""

    adaptive: Any
    complex: Mapping[str, float] | None = None      # the design-model keys on the complex model

    def config(self) -> dict[str, Any]:
        c = self.adaptive.config()
        c.pop("orientation_ref", None)
        c.pop("orientation_control", None)
        if self.complex:
            c.update(self.complex)
        return c


#: [speed] keys of the adaptive layer on the complex model only (control/adaptive_complex.py)
_COMPLEX_ADAPTIVE_KEYS = ("design_model", "design_amplitude", "design_lambda_1", "design_lambda_2", "measurement_filter_omega", "offset_scale", "u_phi_limit",
                          "lambda_ddot_limit", "lambda_dot_min", "lambda_dot_max")


def _read_complex_adaptive(ctx: StackContext, tab: TableReader) -> tuple[float, dict[str, float]]:
    """The design-model mapping of the adaptive layers on the complex model: the design amplitude a (m)
    of (2.43) for the gait's joint-angle amplitude α (2.37) (θ_max = α/(2 sin(δ/2))) unless
    ``design_amplitude`` is given (κ = α/a maps the design gait back to α), and the keys of
    :data:`_COMPLEX_ADAPTIVE_KEYS` (docs/composition.md)."""
    tab.choice("design_model", ("control_oriented",))
    g = ctx.gait
    l = ctx.robot.link_length
    delta = g.phase_shift
    theta_max = g.amplitude / (2.0 * math.sin(delta / 2.0))
    a = 2.0 * l * math.cos(delta / 2.0) * math.sin(theta_max)
    if not (a > 0 and theta_max < math.pi / 4):
        raise ScenarioError(f"gait.amplitude = {math.degrees(g.amplitude):.4g} deg: the link amplitude (2.37) "
                            f"{math.degrees(theta_max):.3g} deg must be in (0, 45) deg for the design model (2.43)")
    a = tab.number("design_amplitude", a, gt=0)
    lo = tab.number("lambda_dot_min", 0.2, ge=0)
    hi = tab.number("lambda_dot_max", 4.0, gt=lo)
    out = {"design_amplitude": a, "joint_scale": g.amplitude / a,
           "measurement_filter_omega": tab.number("measurement_filter_omega", 0.5, gt=0),
           "offset_scale": tab.number("offset_scale", 1.0, gt=0),
           "u_phi_limit": tab.number("u_phi_limit", 0.05, gt=0),
           "lambda_ddot_limit": tab.number("lambda_ddot_limit", 1.0, gt=0), "lambda_dot_min": lo, "lambda_dot_max": hi,
           "design_lambda_1": tab.number("design_lambda_1", ctx.robot.lambda_1, gt=0),
           "design_lambda_2": tab.number("design_lambda_2", ctx.robot.lambda_2, gt=0)}
    return a, out


def _read_adaptive_speed(ctx: StackContext, tab: TableReader):
    """``[speed] kind = "adaptive"``: the keys of ``[control] kind = "adaptive_backstepping"`` except the
    orientation ones (θ_ref comes from the guidance law, the k_φ gains are ``[heading]``'s)."""
    from .adaptive import read_adaptive_control
    for k in ("orientation_ref", "orientation_ref_deg", "orientation_control", "compensate_lambda_ddot",
              "k_phi_0", "k_phi_1", "k_phi_2", "k_phi_3"):
        if tab.has(k):
            where = "[heading] kind = \"adaptive\"" if k.startswith("k_phi") else "the guidance law"
            raise ScenarioError(f"{tab.key(k)}: not a speed-layer key in a composition (it belongs to {where}); "
                                "remove it")
    heading = ctx.heading_spec
    g = ctx.gait
    amplitude, cx = g.amplitude, None
    if ctx.model == "complex":
        amplitude, cx = _read_complex_adaptive(ctx, tab)
    else:
        for k in _COMPLEX_ADAPTIVE_KEYS:
            if tab.has(k):
                raise ScenarioError(f"{tab.key(k)}: only used on the complex model (the design-model mapping of "
                                    "docs/composition.md); remove it")
    data = {k: v for k, v in tab.data.items() if k not in _COMPLEX_ADAPTIVE_KEYS}
    data["kind"] = "adaptive_backstepping"
    for k in ("k_phi_0", "k_phi_1", "k_phi_2", "k_phi_3"):
        data[k] = getattr(heading, k)
    inner = TableReader(data, tab.path)
    spec = read_adaptive_control(inner, robot=ctx.robot, current=ctx.current, gait_amplitude=amplitude,
                                 gait_phase_shift=g.phase_shift, gait_profile=g.profile)
    if cx is not None and not spec.saturation_stop_slope > 0:
        raise ScenarioError(f"{tab.key('saturation_stop_slope')} = {spec.saturation_stop_slope:g}: must be > 0 on "
                            "the complex model (phi0 is held where g2'(phi0) reaches it)")
    tab.known.extend(tab.data)
    return AdaptiveSpeedSpec(spec, cx)


def _vhc_speed_blocks(sc, model, spec) -> list:
    from ..control.manoeuvring import SpeedController
    return [SpeedController(k_z=spec.k_z, k_lambda=spec.k_lambda, k_i=spec.k_speed_integral,
                            start_time=spec.speed_start_time, speed_scale=spec.speed_scale)]


def _adaptive_speed_blocks(sc, model, layer_spec) -> list:
    """Absolute-velocity sensors, θ̂_λ, (5.24) for a moving θ_ref, (5.13), compensators, (5.1), (5.2)."""
    from ..control.adaptive import (AbsoluteVelocitySensors, AdaptiveJointController, AdaptiveVelocityController,
                                    OffsetCompensators, SaturatedVHCGait, VelocityCurrentEstimator, gait_invariants)
    from ..control.composition import AdaptiveTrackingOrientationController
    spec = layer_spec.adaptive
    inv = gait_invariants(model.n, spec.gait_amplitude, spec.gait_profile, spec.gait_phase_shift)
    g = spec.gains
    if layer_spec.complex is not None:
        return _adaptive_complex_blocks(sc, model, spec, layer_spec.complex, inv)
    return [
        AbsoluteVelocitySensors(model),
        VelocityCurrentEstimator(estimate0=spec.initial_estimate_velocity),
        AdaptiveTrackingOrientationController(model, inv, g, v_ref=spec.velocity_ref, phi0_max=spec.phi0_max),
        AdaptiveVelocityController(model, inv, g, v_ref=spec.velocity_ref, phi0_max=spec.phi0_max),
        OffsetCompensators(phi0_max=spec.phi0_max, lambda_dot0=spec.lambda_dot0, stop_slope=spec.saturation_stop_slope),
        SaturatedVHCGait(spec.gait_amplitude, spec.gait_profile, spec.gait_phase_shift, phi0_max=spec.phi0_max),
        AdaptiveJointController(model, g, estimate0=spec.initial_estimate_joint),
    ]


def _adaptive_complex_blocks(sc, model, spec, cx, inv) -> list:
    """The adaptive layers on the complex model: (5.13), (5.17), (5.24) on the control-oriented design
    model of the same robot, fed by low-pass filtered absolute velocities, the offset limited (not
    stopped), the design gait (5.1) mapped to joint angles and tracked by (2.46)."""
    from ..control.adaptive import AdaptiveVelocityController, OffsetCompensators, VelocityCurrentEstimator
    from ..control.adaptive_complex import (AccelerationLimiter, DesignGaitMap, FilteredAbsoluteVelocitySensors,
                                            offset_limit)
    from ..control.composition import AdaptiveTrackingOrientationController
    from ..models.control_oriented import ControlOrientedModel
    from .guidance import _joint_controller
    design = ControlOrientedModel(dataclasses.replace(model.params, lambda_1=cx["design_lambda_1"],
                                                      lambda_2=cx["design_lambda_2"]))
    g = spec.gains                                     # wiring: composed_connections(..., design=True)
    return [
        FilteredAbsoluteVelocitySensors(model, omega=cx["measurement_filter_omega"], heading=sc.heading),
        VelocityCurrentEstimator(estimate0=spec.initial_estimate_velocity),
        AdaptiveTrackingOrientationController(design, inv, g, v_ref=spec.velocity_ref, phi0_max=spec.phi0_max),
        AccelerationLimiter("offset_limiter", command="u_phi0", position="phi0", rate="phi0_dot",
                            output="u_phi0_applied", u_max=cx["u_phi_limit"],
                            position_limit=offset_limit(spec.phi0_max, spec.saturation_stop_slope)),
        AdaptiveVelocityController(design, inv, g, v_ref=spec.velocity_ref, phi0_max=spec.phi0_max),
        AccelerationLimiter("phase_limiter", command="u_lambda", position="lambda", rate="lambda_dot",
                            output="u_lambda_applied", u_max=cx["lambda_ddot_limit"],
                            rate_limits=(cx["lambda_dot_min"], cx["lambda_dot_max"])),
        OffsetCompensators(phi0_max=spec.phi0_max, lambda_dot0=spec.lambda_dot0, stop_slope=0.0),
        DesignGaitMap(spec.gait_amplitude, spec.gait_profile, spec.gait_phase_shift, phi0_max=spec.phi0_max,
                      scale=cx["joint_scale"], offset_scale=cx["offset_scale"]),
        _joint_controller(sc, model),
    ]


register_layer(kind="none", role="speed", read=lambda ctx, tab: read_parameters(NoSpeedParameters, tab),
               blocks=lambda sc, model, spec: [], phase="clock",
               description="no speed control: the gait frequency of [gait] (λ = ωt)")
register_layer(kind="vhc", role="speed", read=lambda ctx, tab: read_parameters(VHCSpeedParameters, tab),
               blocks=_vhc_speed_blocks, phase="compensator", consumes_speed=True,
               description="VHC speed controller (4.6), optional integral action, on the phase λ (4.2)")
register_layer(kind="adaptive", role="speed", read=_read_adaptive_speed, blocks=_adaptive_speed_blocks, phase="own",
               models=("control_oriented",), model_note=_ADAPTIVE_MODEL_NOTE,
               partners=("adaptive",),
               partner_note="the velocity controller (5.13) needs u_φ of the adaptive orientation controller (5.24) "
                            "(its ζ̇ contains φ̈0) and the saturated offset (5.1)",
               description="adaptive velocity controller (5.13), (5.17) with the adaptive joint controller (5.2)")


# =============================================================================================
# The composed stack: reading


class _Ctx:
    """A :class:`StackContext` with the heading spec added (the adaptive speed reader needs its gains)."""

    def __init__(self, ctx: StackContext, heading_spec: Any) -> None:
        self._ctx, self.heading_spec = ctx, heading_spec

    def __getattr__(self, k: str) -> Any:
        return getattr(self._ctx, k)


def _kinds_text(role: str) -> str:
    return ", ".join(repr(k) for k in layer_kinds(role))


def _read_composed(ctx: StackContext) -> StackSpecs:
    top = ctx.top
    gtab, htab, stab = ctx.table("guidance"), ctx.table("heading"), ctx.table("speed")
    laws = tuple(sorted(GUIDANCE_LAWS.kinds()))
    if not gtab.data:
        raise ScenarioError(f"guidance: missing; a composition ([heading] / [speed]) needs [guidance] kind = one of "
                            f"{', '.join(map(repr, laws))}")
    if not htab.data:
        raise ScenarioError(f"heading: missing; a composition needs [heading] kind = one of {_kinds_text('heading')}")
    if not gtab.has("kind"):
        raise ScenarioError(f"guidance.kind: missing; one of {', '.join(map(repr, laws))} is required")
    g_kind = gtab.choice("kind", laws)
    h_kind = htab.choice("kind", layer_kinds("heading"))
    s_kind = stab.choice("kind", layer_kinds("speed"), "none")
    law, head, speed = GUIDANCE_LAWS[g_kind], layer("heading", h_kind), layer("speed", s_kind)
    design = ctx.model == "complex" and s_kind == "adaptive" and stab.data.get("design_model") == "control_oriented"
    check_combination(ctx.model if not design else "control_oriented", g_kind, h_kind, s_kind)
    guidance = law.read(ctx, gtab)
    heading = head.read(ctx, htab)
    speed_spec = speed.read(_Ctx(ctx, heading), stab)
    # the speed reference: published by the law, or a constant of [speed]
    if speed.consumes_speed:
        given = getattr(speed_spec, "speed_ref", None)
        if not law.speed_output and given is None:
            raise ScenarioError(f"speed.speed_ref: missing; guidance.kind = {g_kind!r} publishes no speed reference, "
                                "so the speed layer needs a constant one (m/s)")
        if law.speed_output and given is not None:
            raise ScenarioError(f"speed.speed_ref: guidance.kind = {g_kind!r} publishes the speed reference; remove it")
    elif law.speed_output and s_kind == "none":
        ctx.warn(f"guidance.speed: with [speed] kind = \"none\" the gait frequency sets the speed; the law's speed "
                 "reference is only logged (guidance_v_ref)")
    # the current estimate the law reads (the observer (4.10), or θ̂_λ of the adaptive layer)
    otab = ctx.table("observer")
    needs_current = bool(law.current_input) and (g_kind != "set_based" or guidance.current_compensation)
    observer = None
    if needs_current and speed.phase != "own":
        observer = read_observer(otab)
    elif otab.data:
        why = ("the adaptive layer's estimate θ̂_λ (5.17) is the current estimate" if needs_current else
               f"guidance.kind = {g_kind!r} reads no current estimate here")
        raise ScenarioError(f"observer: not used ({why}); remove it")
    if g_kind in ("integral_los", "proportional_los"):
        for w in hopeless_current_warnings(ctx.model, ctx.robot, ctx.gait, ctx.current):
            ctx.warn(w)
    jkind = top.data.get("joint_control", {}).get("kind", "feedback_linearizing") \
        if isinstance(top.data.get("joint_control"), Mapping) else "feedback_linearizing"
    vhc_gait = head.offset == "acceleration" or speed.phase == "compensator"
    jentry = JOINT_CONTROLLERS.get(jkind) if isinstance(jkind, str) else None
    if jentry is not None and jentry.options.get("vhc_gait") and not vhc_gait:
        raise ScenarioError(f"joint_control.kind = {jkind!r}: the body-shape controller (4.3) needs the VHC gait (4.1); "
                            "use [heading] kind = \"vhc\" or [speed] kind = \"vhc\"")
    if speed.phase == "own" and top.data.get("joint_control"):
        raise ScenarioError("joint_control: not used with [speed] kind = \"adaptive\" (it has its own joint "
                            "controller (5.2)); remove it")
    connect, aliases = composed_connections(g_kind, h_kind, s_kind, current=needs_current,
                                            measurement=getattr(speed_spec, "measurement", "head_frame"),
                                            joint_kind=jkind, design=design)
    return StackSpecs(guidance=guidance, observer=observer,
                      control=CompositionSpec(g_kind, h_kind, heading, s_kind, speed_spec,
                                              wiring=_wiring(g_kind, h_kind, s_kind, needs_current, design),
                                              connect=connect, aliases=aliases))


def _wiring(g_kind: str, h_kind: str, s_kind: str, current: bool, design: bool) -> dict[str, str]:
    """:func:`describe_wiring`, with the design-model mapping of the complex model spelled out."""
    out = describe_wiring(g_kind, h_kind, s_kind, current)
    if design:
        out["measurements"] = ("plant -> theta_bar, R(theta_bar)^T p_dot -> low-pass -> adaptive_theta, theta_rate, "
                               "body_velocity -> (5.13), (5.24) on the control-oriented design model")
        out["phase"] = ("u_lambda, u_phi0 -> limiters -> u_lambda_applied, u_phi0_applied -> compensators -> design "
                        "gait (5.1) mapped to joint angles -> joint law (2.46)")
    return out


def composed_connections(guidance: str, heading: str, speed: str, *, current: bool = True,
                         measurement: str = "head_frame",
                         joint_kind: str = "feedback_linearizing",
                         design: bool = False) -> tuple[dict[str, str], dict[str, str]]:
    """The explicit wiring of the composed loop: ``(connect, aliases)`` for
    :class:`~uwsnake.sim.blocks.ClosedLoop` (blocks keep their own port names).

    * aliases: the law's published heading (rate, speed) under the signal names the layer reads —
      ``theta_ref`` / ``dtheta_ref``, or ``theta_ref_cmd`` / ``theta_ref_cmd_rate`` into the
      reference filter when the layer needs more derivatives than the law publishes; the law's
      ``v_ref`` as ``guidance_v_ref`` when no speed layer consumes it (it is only logged);
    * connect: the law's current-estimate input to θ̂_λ (5.17) under the adaptive speed layer; the
      speed controller (4.6) to the forward speed (2.20) when ``measurement = "forward"``; the VHC
      gait's (4.1) φ̇0 and u_φ0 (and those of the body-shape controller (4.3)) to the offset filter's
      dφ0, ddφ0 when the heading layer sets φ0 itself rather than through the compensators (4.2).

    * with ``design`` (the adaptive layers on the complex model through the control-oriented design
      model, docs/composition.md): (5.24) and (5.13) read the filtered θ̄ ``adaptive_theta``, and
      (5.13), the compensators (4.2) and the design gait read the limited ``u_λ``, ``u_φ0``
      (``u_lambda_applied``, ``u_phi0_applied``) instead of the raw commands.

    A key that names no port of the built blocks is a :class:`~uwsnake.sim.blocks.WiringError`
    when the loop is built, so these names cannot drift from the blocks silently.
    """
    law, head, spd = GUIDANCE_LAWS[guidance], layer("heading", heading), layer("speed", speed)
    connect: dict[str, str] = {}
    if law.current_input and current and spd.phase == "own":
        connect[f"guidance.{law.current_input}"] = "current_estimate_velocity"   # θ̂_λ of (5.17) drives the law
    filtered = head.derivatives > law.derivatives
    out = {law.heading_output: "theta_ref_cmd" if filtered else "theta_ref"}
    if law.heading_rate_output:
        out[law.heading_rate_output] = "theta_ref_cmd_rate" if filtered else "dtheta_ref"
    if law.speed_output:
        out[law.speed_output] = "v_ref" if spd.consumes_speed else "guidance_v_ref"
    aliases = {f"guidance.{p}": s for p, s in out.items() if p != s}
    if spd.phase == "compensator" and measurement == "forward":
        connect["speed_control.v_rel"] = "speed_measured"
    if head.offset != "acceleration" and spd.phase == "compensator":
        connect.update({"gait.phi0_dot": "dphi0", "gait.u_phi0": "ddphi0"})
        if joint_kind == "pd":
            connect["joint_control.u_phi0"] = "ddphi0"
    if design:
        applied = {"u_lambda": "u_lambda_applied", "u_phi0": "u_phi0_applied"}
        connect.update({"orientation_control.theta": "adaptive_theta", "velocity_control.theta": "adaptive_theta",
                        "velocity_control.u_phi0": "u_phi0_applied"})
        connect.update({f"{b}.{port}": sig for b in ("compensators", "gait") for port, sig in applied.items()})
    return connect, aliases


def describe_wiring(guidance: str, heading: str, speed: str, current: bool = True) -> dict[str, str]:
    """The connections :func:`compose_blocks` makes, in words (for ``summary.json``)."""
    law, head, spd = GUIDANCE_LAWS[guidance], layer("heading", heading), layer("speed", speed)
    pub = law.heading_output + (f", {law.heading_rate_output}" if law.heading_rate_output else "")
    if head.derivatives > law.derivatives:
        order = "third-order (3.13)" if head.derivatives <= 2 else "fourth-order ω⁴/(s+ω)⁴"
        ref = f"{guidance}.{law.heading_output} -> {order} filter -> theta_ref and {head.derivatives} derivatives"
    else:
        ref = f"{guidance}.({pub}) -> theta_ref, dtheta_ref"
    out = {"heading_reference": f"{ref} -> heading layer {heading!r}"}
    if spd.consumes_speed:
        out["speed_reference"] = (f"{guidance}.{law.speed_output} -> v_ref" if law.speed_output
                                  else "speed.speed_ref (constant) -> v_ref") + f" -> speed layer {speed!r}"
    elif spd.phase == "own":
        out["speed_reference"] = f"speed.velocity_ref (constant) -> speed layer {speed!r}"
    if law.current_input and current:
        out["current_estimate"] = (f"current_estimate_velocity (θ̂_λ, (5.17)) -> {guidance}.{law.current_input}"
                                   if spd.phase == "own" else f"observer (4.10) -> {guidance}.{law.current_input}")
    out["offset"] = {"command": "phi0_cmd -> offset filter -> phi0, dphi0, ddphi0 -> gait",
                     "direct": "phi0, dphi0, ddphi0 -> gait",
                     "acceleration": "u_phi0 -> compensators (4.2) -> phi0, phi0_dot -> gait"}[head.offset]
    out["phase"] = {"clock": "lambda = omega t (gait.frequency)" if head.offset != "acceleration"
                    else "lambda_dot held at gait.frequency (u_lambda = 0)",
                    "compensator": "u_lambda -> lambda_ddot = u_lambda (4.2) -> VHC gait (4.1)",
                    "own": "u_lambda -> offset compensators -> saturated VHC (5.1) -> adaptive joint control (5.2)"
                    }[spd.phase]
    return out


def check_combination(model: str, guidance: str, heading: str, speed: str) -> None:
    """Refuse, in one line, a combination the equations do not allow."""
    head, spd = layer("heading", heading), layer("speed", speed)
    for role, kind, ent in (("heading", heading, head), ("speed", speed, spd)):
        if ent.models and model not in ent.models:
            raise ScenarioError(f"{role}.kind = {kind!r}: {ent.model_note}; set model = \"{ent.models[0]}\" "
                                f"(got {model!r})")
    for role, kind, ent, other, okind in (("heading", heading, head, "speed", speed),
                                          ("speed", speed, spd, "heading", heading)):
        if ent.partners and okind not in ent.partners:
            raise ScenarioError(f"{role}.kind = {kind!r} with {other}.kind = {okind!r}: {ent.partner_note}; set "
                                f"[{other}] kind = {ent.partners[0]!r}")


# =============================================================================================
# The composed stack: blocks


def compose_blocks(sc, model) -> list:
    """Sensors, [observer], the guidance law, [reference filter], the heading layer, [offset filter],
    the speed layer, the phase (clock, compensators (4.2) or λ̈ = u_λ), the gait ((3.7) or (4.1)),
    joint control ((2.46) or (4.3)). The blocks keep their port names; the connections between law
    and layers are :func:`composed_connections` (``sc.control.connect`` / ``aliases``), which the
    registered stack passes to the loop."""
    from ..control.composition import (ForwardSpeedMeasurement, FourthOrderReferenceFilter, ConstantSpeedReference,
                                       PhaseCompensator)
    from ..control.filters import ThirdOrderReferenceFilter
    from ..control.manoeuvring import Disabled
    from ..control.vhc import VHCCompensators, VHCGait
    from ..gaits import OffsetInputGait
    from ..sensors import IdealSensors
    from .components import observer_block
    cs = sc.control
    law = GUIDANCE_LAWS[cs.guidance_kind]
    head, speed = layer("heading", cs.heading_kind), layer("speed", cs.speed_kind)
    g = sc.gait
    eps, meas = head.sensors(cs.heading) if head.sensors else (0.0, "v_t_rel")
    blocks: list = [IdealSensors(model, epsilon=eps, speed=meas)]
    # the current estimate
    gblock = law.block(sc, sc.guidance)
    if law.current_input and law.current_input in gblock.input_names and speed.phase != "own":
        if sc.observer is not None:
            blocks.append(observer_block(sc))                        # OBSERVERS: (4.10) or the known current
        else:
            blocks.append(OBSERVERS["known_current"].build(sc))
    # the law (its published heading, rate and speed are aliased onto the layer's signals)
    need = head.derivatives
    filtered = need > law.derivatives
    blocks.append(gblock)
    if filtered:
        if need <= 2:
            blocks.append(ThirdOrderReferenceFilter("theta_ref_filter", input="theta_ref_cmd",
                                                    outputs=("theta_ref", "dtheta_ref", "ddtheta_ref"),
                                                    omega=cs.heading.reference_omega, zeta=cs.heading.reference_zeta,
                                                    x0=sc.heading))
        else:
            blocks.append(FourthOrderReferenceFilter("theta_ref_filter", input="theta_ref_cmd",
                                                     outputs=("theta_ref", "dtheta_ref", "ddtheta_ref",
                                                              "dddtheta_ref", "ddddtheta_ref"),
                                                     omega=cs.heading.reference_omega, x0=sc.heading))
    if speed.consumes_speed and not law.speed_output:
        blocks.append(ConstantSpeedReference(cs.speed.speed_ref))
    # the heading layer and the offset it sets
    blocks += head.blocks(sc, model, cs.heading)
    if head.offset == "command":
        from .components import offset_filter_block
        blocks.append(offset_filter_block(cs.heading.offset))   # OFFSET_FILTERS: (3.13) or the saturated low-pass
    # the speed layer and the gait phase
    if speed.phase == "compensator" and cs.speed.measurement == "forward":
        blocks.append(ForwardSpeedMeasurement())          # read by the speed controller (connect)
    blocks += speed.blocks(sc, model, cs.speed)
    if speed.phase == "own":
        return blocks                                   # the adaptive layer brings (4.2)-like compensators, (5.1), (5.2)
    lambda_dot0 = getattr(cs.speed, "lambda_dot0", None)
    lambda_dot0 = g.frequency if lambda_dot0 is None else lambda_dot0
    if head.offset == "acceleration":
        if speed.phase == "clock":
            blocks.append(Disabled("speed_control", ("u_lambda",)))      # λ̇ = ω held: the clock gait
        blocks.append(VHCCompensators(lambda_dot0=lambda_dot0))
        limit = getattr(cs.heading, "phi0_limit", None)
        limit = math.inf if limit is None else limit
        blocks.append(VHCGait(g.amplitude, g.profile, g.phase_shift, phi0_limit=limit))
    elif speed.phase == "compensator":
        blocks.append(PhaseCompensator(lambda_dot0=lambda_dot0))
        blocks.append(VHCGait(g.amplitude, g.profile, g.phase_shift))   # φ̇0, u_φ0 from the offset filter (connect)
    else:
        blocks.append(OffsetInputGait(g.amplitude, np.asarray(g.profile), g.frequency, g.phase_shift))
    joint = JOINT_CONTROLLERS[sc.joint_kind]           # (4.3) reads u_phi0 of the heading layer; (2.46) none
    blocks.append(joint.build(sc, model))             # its u_phi0 input: composed_connections
    return blocks


# =============================================================================================
# Metrics and figures


def composition_metrics(sc, result) -> dict[str, Any]:
    """The law's own metrics, plus the speed error of a speed layer that holds a reference."""
    from ..metrics import time_average
    law = GUIDANCE_LAWS[_kind_of(sc)]
    out = dict(law.metrics(sc, result)) if law.metrics else {}
    t = result.t
    if len(t) >= 2 and "v_ref" in result.signals:
        t0 = t[0] + 0.5 * (t[-1] - t[0])
        meas = _speed_signal(sc)
        if meas in result.signals:
            err = result[meas] - result["v_ref"]
            out["speed_signal"] = meas
            out["speed_error_mean_end"] = time_average(t, err, t0)
            out["speed_error_mean_first"] = time_average(t, err, t[0], t[0] + 0.25 * (t[-1] - t[0]))
            out["v_ref_mean"] = time_average(t, result["v_ref"], t0)
    if "orientation_error" in result.signals and len(t) >= 2:
        e = result["orientation_error"]
        out["orientation_error_final"] = float(e[-1])
    if "current_estimate_velocity_x" in result.signals:
        out["current_estimate_final"] = [float(result["current_estimate_velocity_x"][-1]),
                                         float(result["current_estimate_velocity_y"][-1])]
    return out


def _kind_of(sc) -> str:
    return sc.control.guidance_kind


def _speed_signal(sc) -> str:
    """The logged speed the speed layer regulates."""
    cs = sc.control
    if cs.speed_kind == "adaptive":
        return "body_velocity_t"
    if getattr(cs.speed, "measurement", "head_frame") == "forward":
        return "speed_forward_rel"
    return "v_rel_t"


def composition_figures(sc, result, metrics) -> list:
    """The law's own figure, and ``composition.png``: heading against θ_ref, φ0, speed against v_ref."""
    law = GUIDANCE_LAWS[_kind_of(sc)]
    figs = list(law.figures(sc, result, metrics)) if law.figures else []
    from ..plotting import composition_figure
    figs.append(("composition.png", composition_figure(result, title=_title(sc), speed_signal=_speed_signal(sc))))
    return figs


def _title(sc) -> str:
    cs = sc.control
    return f"guidance {_kind_of(sc)} → heading {cs.heading_kind}, speed {cs.speed_kind} ({sc.model} model)"


def _composed_note() -> str:
    return ("a composition takes its layers from [heading] and [speed]; move the [control] keys there "
            "(docs/composition.md)")


register_stack(kind="composed", table="heading", read=_read_composed, blocks=compose_blocks,
               connect=lambda sc: sc.control.connect, aliases=lambda sc: sc.control.aliases,
               metrics=composition_metrics,
               figures=composition_figures, tables=("joint_control", "guidance", "observer", "heading", "speed"),
               joint_kinds=("feedback_linearizing", "pd"), offset_owner="the [heading] layer",
               selected_by=("heading", "speed"), note=_composed_note,
               description="any registered guidance law over any heading / speed layer (docs/composition.md)")
