"""The ``[guidance]``, ``[control]`` and ``[observer]`` tables of a scenario, and the built-in stacks.

Model-dependent defaults follow the thesis: on the control-oriented model the stack of
Section 3.5 (shifted point ε of (3.3), v_t,rel measured, third-order filters (3.13) for θ_ref and
φ0); on the complex model the stack of Section 3.6.2 (ε = 0, θ̄, v_t,rel approximated by the
relative speed, φ0 saturated at ±20° and low-pass filtered at 1.25 Hz).

The end of the module registers the built-in stacks in :data:`uwsnake.registry.STACKS`
(docs/registry.md): ``none`` (a plain gait), ``integral_los`` (Chapter 3), ``path_following`` and
``vhc`` (Chapter 4), ``set_based`` (Chapter 6). :func:`register_orientation_guidance` registers a
straight-path guidance law with the Chapter 3 control stack in one call; integral LOS and the
proportional LOS of :mod:`uwsnake.guidance.los` use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from ..guidance.paths import StraightLine
from ..params import RobotParameters
from ..registry import (MODELS, OBSERVERS, SENSORS, STACKS, AbstractParameters, StackContext, StackEntry, StackSpecs,
                        choose_component, param, read_parameters, register_stack)
from .reader import ScenarioError, TableReader

__all__ = ["ILOSSpec", "OrientationControlSpec", "read_guidance", "read_orientation_control", "epsilon_3_3",
           "read_straight_line", "describe_straight_line", "register_orientation_guidance",
           "orientation_guidance_stack", "orientation_guidance_blocks", "cross_track_metrics",
           "cross_track_figures", "hopeless_current_warnings", "VectorFieldSpec", "ObserverSpec", "VHCControlSpec",
           "read_path_following", "read_observer", "read_vhc_control", "SetBasedSpec", "HeadingPDSpec",
           "read_set_based", "read_heading_pd", "HardwareSpec", "read_hardware"]


def epsilon_3_3(robot: RobotParameters) -> float:
    """ε of (3.3): ``−2(N−1) c_p / (N m λ2)``, m (−0.343 m for Mamba)."""
    n = robot.n_links
    return -2.0 * (n - 1) * robot.c_p / (n * robot.link_mass * robot.lambda_2)


def read_straight_line(tab: TableReader, key: str = "path", default: StraightLine = StraightLine()) -> StraightLine:
    """``path = { kind = "line", point = [x, y], direction_deg = γ }`` (m, rad; degrees converted here).

    The reader of a :func:`~uwsnake.registry.param` field holding a :class:`StraightLine`; a missing
    table gives ``default`` (the x axis).
    """
    if not tab.has(key):
        tab.known.append(key)
        return default
    path = tab.table(key)
    path.choice("kind", ("line",), "line")
    point = tuple(path.vector("point", 2, [0.0, 0.0]))
    direction = path.angle("direction", 0.0)
    path.finish()
    return StraightLine(point, direction)


def describe_straight_line(path: StraightLine) -> dict[str, Any]:
    """The resolved ``path`` table of a straight line (SI) for ``summary.json``."""
    return {"kind": "line", "point": list(path.point), "direction": path.angle}


@dataclass(frozen=True, kw_only=True)
class ILOSSpec(AbstractParameters):
    """``[guidance] kind = "integral_los"``: the parameters of (3.10), and Theorem 3.1's speed bounds.

    ``v_min``, ``v_max``, ``v_c_max`` are only used by ``uwsnake check-ilos`` (3.14); when not
    given it estimates them from the gait and the current.
    """

    kind = "integral_los"

    path: StraightLine = param(StraightLine(), read=read_straight_line, dump=describe_straight_line,
                               doc="the straight path: point (m) and direction γ (rad)")
    lookahead: float = param(unit="m", gt=0, doc="lookahead distance Δ of (3.10a)")
    integral_gain: float = param(unit="m/s", gt=0, doc="integral gain σ of (3.10)")
    v_min: float | None = param(None, unit="m/s", gt=0, doc="V_min of Theorem 3.1 (check-ilos only)")
    v_max: float | None = param(None, unit="m/s", gt=0, doc="V_max of Theorem 3.1 (check-ilos only)")
    v_c_max: float | None = param(None, unit="m/s", ge=0, doc="V_c,max of Theorem 3.1 (check-ilos only)")

    @classmethod
    def check(cls, values: Mapping[str, Any], key: Callable[[str], str]) -> None:
        lo, hi = values.get("v_min"), values.get("v_max")
        if lo is not None and hi is not None and hi < lo:
            raise ValueError(f"{key('v_max')} = {hi:g}: must be >= {key('v_min')} = {lo:g}")

    @property
    def point(self) -> tuple[float, float]:
        """A point of the path, m."""
        return self.path.point

    @property
    def direction(self) -> float:
        """The path angle γ, rad."""
        return self.path.angle


def _speed_measurement_kind(tab: TableReader, key: str, default: Any = None) -> str:
    """``speed_measurement``: a kind of :data:`~uwsnake.registry.SENSORS` of role ``speed_measurement``
    (``None``: the model's default, filled in by :func:`read_orientation_control`)."""
    if not tab.has(key):
        tab.known.append(key)
        return default
    return choose_component(SENSORS, tab, key, role="speed_measurement").kind


@dataclass(frozen=True, kw_only=True)
class OrientationControlSpec(AbstractParameters):
    """``[control] kind = "model_based_orientation"``: the orientation controller (3.11), its
    reference filter (3.13) and its offset filter (:data:`~uwsnake.registry.OFFSET_FILTERS`).

    The fields whose default is ``None`` take the model's and the robot's values
    (:func:`read_orientation_control`): λ1, λ2 of the robot, ε = 0 on the complex model and (3.3)
    on the control-oriented one, the speed measured as the relative speed (Section 3.6.2) or
    v_t,rel. The nested tables ``reference_filter`` and ``offset_filter`` are read by their own
    dataclasses; the flat ``reference_*`` / ``offset_*`` fields are their resolved values (as
    ``summary.json`` lists them).
    """

    kind = "model_based_orientation"

    k_theta: float = param(0.5, gt=0, doc="gain k_θ of (3.11)")
    lambda_1: float | None = param(None, unit="1/s", ge=0, doc="λ1 of (3.11) (default: the robot's)")
    lambda_2: float | None = param(None, unit="m/s", gt=0, doc="λ2 of (3.11) (default: the robot's)")
    epsilon: float | None = param(None, unit="m", doc="the shifted point ε of (3.2) (default: 0 on the complex "
                                                      "model, (3.3) on the control-oriented one)")
    speed_measurement: str | None = param(None, read=_speed_measurement_kind,
                                          doc="a SENSORS kind of role speed_measurement")
    speed_scale: float = param(1.0, gt=0, doc="scale of the measured speed in (3.11) (100: cm/s, Table 3.1)")
    start_time: float = param(2.0, unit="s", ge=0, doc="the controller starts here")
    min_speed: float = param(0.005, unit="m/s", gt=0, doc="lower bound of the speed dividing (3.11)")
    reference_omega: float = 2 * math.pi
    reference_zeta: float = 1.0
    offset_filter: str = "low_pass"
    offset_omega: float = math.pi / 2
    offset_zeta: float = 1.0
    offset_limit: float = math.inf
    offset_cutoff_hz: float = 1.25
    #: the offset filter's own parameters (a dataclass of the OFFSET_FILTERS kind)
    offset: Any = None
    #: the clip of φ0 at (2.60) (m; inf: off): the key ``offset_saturation = true`` (the default on the
    #: control-oriented model) gives OFFSET_SATURATION_FRACTION x (2.60) of the robot
    offset_saturation: float = math.inf

    def config(self) -> dict[str, Any]:
        return {"kind": "model_based_orientation", **{k: (None if isinstance(v, float) and math.isinf(v) else v)
                                                      for k, v in self.__dict__.items() if k != "offset"}}


def _read_straight_path(tab: TableReader) -> tuple[tuple[float, float], float]:
    """``(point, direction)`` of the ``path`` table of a straight-path guidance (see :func:`read_straight_line`)."""
    line = read_straight_line(tab)
    return line.point, line.angle


def read_guidance(tab: TableReader) -> ILOSSpec | None:
    """``[guidance] kind = "integral_los"`` (None for an empty table): :func:`~uwsnake.registry.read_parameters`."""
    if not tab.data:
        tab.finish()
        return None
    return read_parameters(ILOSSpec, tab)


@dataclass(frozen=True, kw_only=True)
class ReferenceFilterSpec(AbstractParameters):
    """``reference_filter``: the third-order filter (3.13) on θ_ref (its default ω is the model's)."""

    omega: float | None = param(None, unit="rad/s", gt=0, doc="natural frequency of (3.13) (default: 2π rad/s on "
                                                              "the complex model, π/2 on the control-oriented one)")
    zeta: float = param(1.0, gt=0, doc="damping ratio of (3.13)")


def read_orientation_control(tab: TableReader, model: str, robot: RobotParameters) -> OrientationControlSpec:
    """``[control] kind = "model_based_orientation"``: :class:`OrientationControlSpec` through
    :func:`~uwsnake.registry.read_parameters`, with the model's and robot's defaults, the filter
    tables and the offset filter kind from :data:`~uwsnake.registry.OFFSET_FILTERS`."""
    from dataclasses import replace
    from .components import read_offset_filter
    revolute = MODELS[model].revolute
    ref = read_parameters(ReferenceFilterSpec, tab.table("reference_filter"))
    off = read_offset_filter(tab.table("offset_filter"), revolute=revolute)
    flat = {"offset_filter": off.kind, "offset": off,
            "offset_omega": getattr(off, "omega", math.pi / 2), "offset_zeta": getattr(off, "zeta", 1.0),
            "offset_limit": getattr(off, "limit", math.inf), "offset_cutoff_hz": getattr(off, "cutoff_hz", 1.25)}
    saturate = tab.boolean("offset_saturation", not revolute)
    if saturate and revolute:
        raise ScenarioError("control.offset_saturation = true: the bound (2.60) is the control-oriented model's; "
                            "on the complex model limit the offset with control.offset_filter.limit_deg")
    spec = read_parameters(OrientationControlSpec, tab, reference_omega=ref.omega or (2 * math.pi if revolute
                                                                                     else math.pi / 2),
                           reference_zeta=ref.zeta, **flat)
    return replace(spec,
                   lambda_1=robot.lambda_1 if spec.lambda_1 is None else spec.lambda_1,
                   lambda_2=robot.lambda_2 if spec.lambda_2 is None else spec.lambda_2,
                   epsilon=(0.0 if revolute else epsilon_3_3(robot)) if spec.epsilon is None else spec.epsilon,
                   speed_measurement=spec.speed_measurement or ("relative_speed" if revolute else "v_t_rel"),
                   offset_saturation=offset_saturation_limit(robot) if saturate else math.inf)


#: φ0 is clipped at this fraction of the bound (2.60) (``control.offset_saturation``).
OFFSET_SATURATION_FRACTION = 0.8


def offset_saturation_limit(robot: RobotParameters) -> float:
    """The default clip of φ0 on the control-oriented model, m: ``OFFSET_SATURATION_FRACTION``
    times the bound (2.60) of the averaged model (a deviation from the thesis, issue 15; see
    :class:`~uwsnake.control.orientation.ModelBasedOrientationController`). At the bound itself
    the slowest averaged eigenvalue (2.59) is zero and the averaged speeds (2.61) are unbounded;
    the margin keeps the averaged velocity dynamics stable with a finite turning rate."""
    from ..analysis.averaging import offset_bound
    return OFFSET_SATURATION_FRACTION * offset_bound(robot)


# ---------------------------------------------------------------------------------------------
# Chapter 4: path following with virtual holonomic constraints


def _read_implicit_path(tab: TableReader, key: str) -> Any:
    """The ``path`` table of the vector field (:func:`~uwsnake.guidance.implicit.path_from_mapping`;
    a missing table is the x axis, as an empty one)."""
    from ..guidance.implicit import path_from_mapping
    return path_from_mapping(tab.table(key))


@dataclass(frozen=True, kw_only=True)
class VectorFieldSpec(AbstractParameters):
    """``[guidance] kind = "path_following"`` (4.13)–(4.15), (4.18)."""

    kind = "path_following"

    path: Any = param(read=_read_implicit_path, dump=lambda p: p.describe(),
                      doc="the implicit path h(p) = 0 (a kind of registry.PATHS)")
    speed: float = param(0.08, unit="m/s", gt=0, doc="desired speed along the path U_d of (4.13)")
    k_tran: float = param(0.25, unit="1/s", gt=0, doc="transversal gain k_tran of (4.14)")
    k_int: float = param(0.002, unit="1/s", ge=0, doc="integral gain of (4.18)")
    anti_windup: bool = param(False, boolean=True, doc="anti-windup of the integral state (4.18)")


def _read_observer_kind(tab: TableReader, key: str, default: Any = None) -> str | None:
    """``observer.kind``: a kind of :data:`uwsnake.registry.OBSERVERS` (None when not given)."""
    if not tab.has(key):
        tab.known.append(key)
        return None
    return choose_component(OBSERVERS, tab, key).kind


@dataclass(frozen=True, kw_only=True)
class ObserverSpec(AbstractParameters):
    """``[observer]``: the current estimate (:data:`uwsnake.registry.OBSERVERS`).

    ``kind = "current_observer"`` is the observer (4.10)–(4.11); ``kind = "known_current"`` feeds
    the known current instead (as the experiments of Section 4.4.5 did). ``enabled = false`` is the
    older spelling of ``kind = "known_current"``; without ``kind`` it decides.
    """

    kind: str | None = param(None, read=_read_observer_kind, doc="a registered observer kind")
    gain: float = param(0.05, unit="1/s", gt=0, doc="observer gain k_o of (4.10)")
    z0: tuple[float, float] | None = param(None, unit="m/s", length=2, doc="observer state z(0) of (4.11)")
    initial_estimate: tuple[float, float] | None = param(None, unit="m/s", length=2,
                                                          doc="v_c_hat(0); z(0) = v_c_hat(0) - k_o p(0) (4.11)")
    enabled: bool | None = param(None, boolean=True, doc="false: the known current (kind = 'known_current')")

    def __post_init__(self) -> None:
        kind = self.kind if self.kind is not None else (
            "known_current" if self.enabled is False else "current_observer")
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "enabled", kind != "known_current")
        super().__post_init__()

    @classmethod
    def check(cls, values: Mapping[str, Any], key: Callable[[str], str]) -> None:
        kind, enabled = values.get("kind"), values.get("enabled")
        if kind is not None and kind not in OBSERVERS:
            raise ValueError(f"{key('kind')} = {kind!r}: must be one of "
                             f"{', '.join(repr(k) for k in OBSERVERS.kinds())}")
        if kind is not None and enabled is not None and enabled != (kind != "known_current"):
            raise ValueError(f"{key('enabled')} = {str(enabled).lower()}: contradicts {key('kind')} = {kind!r}; "
                             "remove observer.enabled")
        if values.get("z0") is not None and values.get("initial_estimate") is not None:
            raise ValueError(f"{key('z0')} and {key('initial_estimate')}: give one of them, not both")

    def initial_state(self, position) -> tuple[float, float]:
        """The observer state z(0): given, or from the initial estimate, ``z0 = v̂_c(0) − k_o p(0)`` (4.11)."""
        if self.z0 is not None:
            return self.z0
        est = self.initial_estimate if self.initial_estimate is not None else (0.0, 0.0)
        return (est[0] - self.gain * position[0], est[1] - self.gain * position[1])


@dataclass(frozen=True, kw_only=True)
class VHCControlSpec(AbstractParameters):
    """``[control] kind = "vhc"``: heading (4.5) and speed (4.6) controllers, compensator start."""

    kind = "vhc"

    epsilon: float = param(0.01, unit="m", gt=0, doc="look-ahead ε of the heading controller (4.5)")
    k_n: float = param(10.0, gt=0, doc="gain k_n of (4.5)")
    k_1: float = param(0.1, gt=0, doc="gain k_1 of (4.5)")
    k_2: float = param(0.1, gt=0, doc="gain k_2 of (4.5)")
    k_z: float = param(1.0, gt=0, doc="gain k_z of the speed controller (4.6)")
    k_lambda: float = param(22.5, gt=0, doc="gain k_λ of (4.6)")
    k_speed_integral: float = param(0.0, ge=0, doc="integral gain of the speed controller (beyond (4.6))")
    lambda_dot0: float = param(math.pi / 2, unit="rad/s", doc="gait frequency λ̇(0) of the compensators (4.2)")
    heading_control: bool = param(True, boolean=True, doc="false: u_φ0 = 0")
    speed_control: bool = param(True, boolean=True, doc="false: u_λ = 0")
    heading_ref: float | None = param(None, unit="rad", doc="constant heading reference (without [guidance])")
    speed_ref: float | None = param(None, unit="m/s", gt=0, doc="constant speed reference (without [guidance])")
    phi0_limit: float = param(math.inf, unit="rad", gt=0, doc="saturation of the offset φ0 of (4.1)")
    speed_start_time: float = param(0.0, unit="s", ge=0, doc="the speed controller starts here")
    speed_scale: float = param(1.0, gt=0, doc="scale of the measured speed")


def read_path_following(tab: TableReader) -> VectorFieldSpec:
    return read_parameters(VectorFieldSpec, tab)


def read_observer(tab: TableReader) -> ObserverSpec:
    """``[observer]``: :class:`ObserverSpec` through :func:`~uwsnake.registry.read_parameters`."""
    return read_parameters(ObserverSpec, tab)


def read_vhc_control(tab: TableReader, *, with_guidance: bool = True) -> VHCControlSpec:
    """``[control] kind = "vhc"``. Without ``[guidance]`` (Stage 2 tested alone, Section 4.4.2–4.4.3)
    the references are constant: ``heading_ref_deg`` and ``speed_ref`` (m/s)."""
    spec = read_parameters(VHCControlSpec, tab)
    if with_guidance and (spec.heading_ref is not None or spec.speed_ref is not None):
        raise ScenarioError("control.heading_ref / control.speed_ref: with [guidance] the references come from the "
                            "path-following vector field; remove them or the [guidance] table")
    return spec


# ---------------------------------------------------------------------------------------------
# Chapter 6: set-based path following with obstacle avoidance


@dataclass(frozen=True, kw_only=True)
class SetBasedSpec(AbstractParameters):
    """``[guidance] kind = "set_based"`` (Algorithm 1, (6.4)–(6.7)).

    The scalar keys are :func:`~uwsnake.registry.param` fields; the path (``point``, ``direction``),
    the obstacles (whose radii default from the robot, Remark 6.3, and whose layout is checked
    against the start) and the range sensor are read by :func:`read_set_based` and passed in.
    """

    kind = "set_based"

    point: tuple[float, float]
    direction: float
    obstacles: tuple[Any, ...]
    path_gain: float = param(0.02, unit="1/s", gt=0, doc="k_tran of Mode 1 (path), (6.4)")
    circle_gain: float = param(0.012, unit="1/s", gt=0, doc="k_tran of Mode 2 (safety circle), (6.4)")
    path_speed: float = param(0.05, unit="m/s", gt=0, doc="v of Mode 1, (6.4)")
    circle_speed: float = param(0.05, unit="m/s", gt=0, doc="v of Mode 2, (6.4)")
    smoothing_gain: float = param(0.8, unit="1/s", gt=0, doc="gain of the mode-switch smoothing f_s (6.7)")
    smoothing_delay: float = param(2.0, unit="s", ge=0, doc="delay of the mode-switch smoothing f_s (6.7)")
    sample_period: float = param(0.1, unit="s", gt=0, doc="sample period of Algorithm 1")
    current_compensation: bool = param(False, boolean=True, doc="compensate the observed current")
    sensor: Any = None              # RangeSensorSpec (uwsnake.obstacle_sensor) or None: obstacles known
    speed_filter_time: float = param(4.0, unit="s", ge=0,
                                     doc="V̄_r filter of the safety test for moving or sensed obstacles")

    def config(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k not in ("obstacles", "point", "direction", "sensor")}
        return {"kind": "set_based", "path": {"kind": "line", "point": list(self.point), "direction": self.direction},
                "obstacles": [{"centre": list(o.centre), "safe_radius": o.safe_radius,
                               "mode_change_radius": o.mode_change_radius, "velocity": list(o.velocity)}
                              for o in self.obstacles], **d,
                "sensor": None if self.sensor is None else self.sensor.config()}


@dataclass(frozen=True, kw_only=True)
class HeadingPDSpec(AbstractParameters):
    """``[control] kind = "heading_pd"`` (6.8) with the θ_ref filter (3.13)."""

    kind = "heading_pd"

    k_p: float = param(0.56, ge=0, doc="proportional gain k_p of (6.8)")
    k_d: float = param(0.03, unit="s", ge=0, doc="derivative gain k_d of (6.8)")
    offset_limit: float = param(math.radians(20.0), unit="rad", gt=0, doc="saturation of the offset φ0")
    reference_omega: float = param(math.pi / 2, unit="rad/s", gt=0,
                                   doc="reference_filter.omega: natural frequency of (3.13)")
    reference_zeta: float = param(1.0, gt=0, doc="reference_filter.zeta: damping of (3.13)")


def read_set_based(tab: TableReader, robot: RobotParameters, start, top: TableReader | None = None) -> SetBasedSpec:
    from ..guidance.set_based import Obstacle, check_layout
    from ..obstacle_sensor import read_range_sensor
    tab.choice("kind", ("set_based",))
    point, direction = _read_straight_path(tab)
    default_margin = tab.number("mode_change_margin", 1.0, gt=0)
    default_radius = tab.number("mode_change_radius", None, gt=0)     # r_m for every obstacle; wins over the margin
    obstacles = []
    entries = tab.tables("obstacles")
    if not entries:
        raise ScenarioError("guidance.obstacles: at least one [[guidance.obstacles]] entry (centre and radius or "
                            "safe_radius) is required")
    for e in entries:
        centre = tuple(e.vector("centre", 2))
        if e.has("radius") and e.has("safe_radius"):
            raise ScenarioError(f"{e.path}: give radius (r_o) or safe_radius (r_s), not both")
        if e.has("safe_radius"):
            r_s = e.number("safe_radius", gt=0)
            e.known.append("radius")
        else:
            r_o = e.number("radius", gt=0)
            e.known.append("safe_radius")
            r_s = r_o + robot.body_length / 2.0                    # Remark 6.3
        r_m = e.number("mode_change_radius", default_radius if default_radius is not None else r_s + default_margin,
                       gt=0)
        velocity = tuple(e.vector("velocity", 2, [0.0, 0.0]))       # m/s, constant (beyond the thesis)
        e.finish()
        obstacles.append(Obstacle(centre=centre, safe_radius=r_s, mode_change_radius=r_m, velocity=velocity))
    try:
        check_layout(obstacles, start)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    return read_parameters(SetBasedSpec, tab, point=point, direction=direction, obstacles=tuple(obstacles),
                           sensor=read_range_sensor(tab.table("sensor"), top))


def read_heading_pd(tab: TableReader) -> HeadingPDSpec:
    """``[control] kind = "heading_pd"``: :class:`HeadingPDSpec`; the filter gains are in the nested
    ``reference_filter`` table (``omega``, ``zeta``)."""
    ref = tab.table("reference_filter")
    given = {"reference_omega": ref.number("omega", math.pi / 2, gt=0), "reference_zeta": ref.number("zeta", 1.0, gt=0)}
    ref.finish()
    return read_parameters(HeadingPDSpec, tab, **given)


# ---------------------------------------------------------------------------------------------
# The hardware-like loop (sampled control, position servos, motion-capture sensing)


def _sensor_kind(role: str, default: str) -> Callable[..., str]:
    """The reader of a field holding a sensor kind of :data:`uwsnake.registry.SENSORS` (``role``)."""
    def read(tab: TableReader, key: str, *_: Any) -> str:
        return choose_component(SENSORS, tab, key, default, role=role).kind
    return read


@dataclass(frozen=True, kw_only=True)
class HardwareSpec(AbstractParameters):
    """``[hardware]``: sampled control, sensing and position servos (Sections 3.6.2, 4.4, 6.4.1).

    ``enabled`` defaults to "the table is given" (:func:`read_hardware` passes it in). The servo
    gains are per joint coordinate: N m/rad, N m s/rad, N m on the complex model (revolute joints),
    N/m, N s/m, N on the control-oriented model (prismatic joints).
    """

    enabled: bool = param(False, boolean=True, doc="the hardware-like loop is used")
    control_period: float = param(0.1, unit="s", gt=0, doc="period of the sampled controller")
    sensor_period: float = param(0.1, unit="s", gt=0, doc="period of the motion-capture samples")
    velocity_estimator: str = param("finite_difference", read=_sensor_kind("velocity_estimator", "finite_difference"),
                                    doc="a SENSORS kind of role velocity_estimator")
    difference_interval: float = param(2.0, unit="s", gt=0, doc="interval of the finite-difference velocity")
    cutoff_hz: float = param(0.2, unit="Hz", gt=0, doc="cut-off of the low-pass velocity estimate")
    speed: str = param("relative_speed", read=_sensor_kind("hardware_speed", "relative_speed"),
                       doc="a SENSORS kind of role hardware_speed")
    head_frame_speed: bool = param(False, boolean=True, doc="the speed in the head frame")
    position_noise: float = param(0.0, unit="m", ge=0, doc="standard deviation of the position noise")
    angle_noise: float = param(0.0, unit="rad", ge=0, doc="standard deviation of the angle noise")
    seed: int = param(0, integer=True, doc="seed of the noise")
    servo_gain: float = param(30.0, gt=0, doc="servo gain k_s (N m/rad; N/m on the control-oriented model)")
    servo_damping: float = param(0.8, ge=0, doc="servo damping d_s (N m s/rad; N s/m)")
    torque_limit: float = param(5.0, gt=0, doc="servo saturation u_max (N m; N)")
    substeps: int = param(4, integer=True, ge=1, lt=1001, doc="integrator restarts per control period")


def read_hardware(tab: TableReader) -> HardwareSpec:
    """``[hardware]``: :class:`HardwareSpec` through :func:`~uwsnake.registry.read_parameters`."""
    return read_parameters(HardwareSpec, tab, enabled=tab.boolean("enabled", bool(tab.data)))


# ---------------------------------------------------------------------------------------------
# The built-in stacks (docs/registry.md). Each registers its reader, its block factory
# (every block but the plant), its metrics and its figures in uwsnake.registry.STACKS.


def _joint_controller(sc, model):
    """The joint controller ``joint_control.kind`` names (:data:`uwsnake.registry.JOINT_CONTROLLERS`):
    (2.46)/(3.8) for the stacks without virtual holonomic constraints."""
    from .components import joint_controller
    return joint_controller(sc, model)


def hopeless_current_warnings(model: str, robot: RobotParameters, gait: Any, current) -> list[str]:
    """Assumption 9: warn when the averaged relative forward speed (2.63) cannot beat the current."""
    from ..analysis.averaging import relative_forward_speed
    from ..gaits import joint_amplitude_control_oriented
    if not MODELS[model].revolute:
        amp = gait.amplitude
    else:
        th = gait.max_link_angle if gait.max_link_angle is not None else gait.amplitude / (
            2.0 * math.sin(gait.phase_shift / 2.0))
        amp = joint_amplitude_control_oriented(th, gait.phase_shift, robot.link_length)
    v = float(relative_forward_speed(robot, amplitude=amp, frequency=gait.frequency, profile=gait.profile,
                                     phase_shift=gait.phase_shift))
    vc = math.hypot(*current)
    if vc >= v:
        return [f"current.velocity: |v_c| = {vc:.4g} m/s is not below the gait's averaged relative forward speed "
                f"{v:.4g} m/s (2.63); Assumption 9 fails and the robot cannot be expected to hold the path"]
    return []


# ----------------------------------------------------------------- a plain gait (no guidance)

def _read_plain(ctx: StackContext) -> StackSpecs:
    return StackSpecs()


def _plain_blocks(sc, model) -> list:
    """Gait (1.3) with its offset schedule, joint control (2.46)/(3.8)."""
    from ..gaits import SinusoidalGait
    g = sc.gait
    return [SinusoidalGait(g.amplitude, np.asarray(g.profile), g.frequency, g.phase_shift, g.offset),
            _joint_controller(sc, model)]


def _plain_note() -> str:
    guid = ", ".join(repr(k) for k in sorted(STACKS.kinds(table="guidance")))
    ctrl = ", ".join(repr(k) for k in sorted(STACKS.kinds(table="control")))
    return f"give [guidance] kind = one of {guid}, or [control] kind = one of {ctrl}"


def _observer_note() -> str:
    users = [e.label for e in STACKS.values() if "observer" in e.tables]
    return f"the current observer belongs to {', '.join(sorted(users))}"


register_stack(kind="none", table="", read=_read_plain, blocks=_plain_blocks, tables=("joint_control",),
               note=_plain_note, description="a sinusoidal gait (1.3) with its offset schedule, no guidance")


# ----------------------------------------------------------------- Chapter 3: straight-path guidance

def orientation_guidance_stack(ctx: StackContext, guidance: Any) -> StackSpecs:
    """The ``[control]`` table of a straight-path guidance law (the orientation controller (3.11)
    with its filters) next to the law's own spec, and the Assumption 9 warning."""
    control = read_orientation_control(ctx.table("control"), ctx.model, ctx.robot)
    for w in hopeless_current_warnings(ctx.model, ctx.robot, ctx.gait, ctx.current):
        ctx.warn(w)
    return StackSpecs(guidance=guidance, control=control)


def orientation_guidance_blocks(sc, model, guidance_block) -> list:
    """Sensors -> ``guidance_block`` -> θ_ref filter (3.13) -> orientation controller (3.11) -> φ0
    shaping -> gait (3.7) -> joint control (3.8).

    ``guidance_block`` reads ``guidance_position`` (the controlled point (3.2)) and writes
    ``theta_ref_cmd`` (rad) and ``cross_track_error`` (m).
    """
    from ..control.filters import ThirdOrderReferenceFilter
    from ..control.orientation import ModelBasedOrientationController
    from ..gaits import OffsetInputGait
    from ..sensors import IdealSensors
    cs, g = sc.control, sc.gait
    blocks = [
        IdealSensors(model, epsilon=cs.epsilon, speed=cs.speed_measurement),
        guidance_block,
        ThirdOrderReferenceFilter("theta_ref_filter", input="theta_ref_cmd",
                                  outputs=("theta_ref", "dtheta_ref", "ddtheta_ref"), omega=cs.reference_omega,
                                  zeta=cs.reference_zeta, x0=sc.heading),
        ModelBasedOrientationController(k_theta=cs.k_theta, lambda_1=cs.lambda_1, lambda_2=cs.lambda_2,
                                        amplitude=g.amplitude, profile=g.profile, frequency=g.frequency,
                                        phase_shift=g.phase_shift, start_time=cs.start_time,
                                        min_speed=cs.min_speed, speed_scale=cs.speed_scale,
                                        offset_limit=cs.offset_saturation),
    ]
    from .components import offset_filter_block
    shaper = offset_filter_block(cs.offset)          # OFFSET_FILTERS: (3.13) or the saturated low-pass
    gait = OffsetInputGait(g.amplitude, np.asarray(g.profile), g.frequency, g.phase_shift)
    return blocks + [shaper, gait, _joint_controller(sc, model)]


def cross_track_metrics(sc, result) -> dict[str, Any]:
    """Cross-track statistics and crab angles (3.15) of a straight-path guidance run."""
    from ..metrics import path_following_metrics
    # the forward speed through the water, as the model defines it (the crab angle (3.15) needs it)
    return path_following_metrics(result, path_angle=sc.guidance.path.angle, current=sc.current,
                                  speed_signal=MODELS[sc.model].forward_speed_signal)


def cross_track_figures(sc, result, metrics) -> list:
    """``path_following.png``: path, cross-track error, orientation against θ_eq (3.15)."""
    from .. import plotting
    return [("path_following.png", plotting.path_following_figure(result, metrics))]


def register_orientation_guidance(kind: str, *, parameters: type, block: Callable[[Any], Any],
                                  description: str = "", replace: bool = False) -> StackEntry:
    """Register a straight-path guidance law that drives the Chapter 3 control stack.

    Parameters
    ----------
    kind : str
        ``[guidance] kind`` of the law (``parameters.kind`` must equal it).
    parameters : type
        Its :class:`~uwsnake.registry.AbstractParameters` dataclass, read from ``[guidance]`` by
        :func:`~uwsnake.registry.read_parameters`; it has a ``path`` field holding a
        :class:`StraightLine` (read with :func:`read_straight_line`).
    block : callable
        ``block(spec) -> block`` with input ``guidance_position`` and outputs ``theta_ref_cmd``,
        ``cross_track_error`` (named ``"guidance"``).
    description : str
        One line for listings.

    The stack is :func:`orientation_guidance_blocks` (reference filter (3.13), model-based
    orientation controller (3.11), offset filter, gait (3.7), joint control), the metrics
    :func:`cross_track_metrics`, the figure :func:`cross_track_figures`.
    """
    if getattr(parameters, "kind", None) != kind:
        raise ValueError(f"register_orientation_guidance({kind!r}): {parameters.__name__}.kind = "
                         f"{getattr(parameters, 'kind', None)!r} must be {kind!r}")
    import sys
    module = sys._getframe(1).f_globals.get("__name__", "")

    def read(ctx: StackContext) -> StackSpecs:
        return orientation_guidance_stack(ctx, read_parameters(parameters, ctx.table("guidance")))

    def blocks(sc, model) -> list:
        return orientation_guidance_blocks(sc, model, block(sc.guidance))

    return register_stack(StackEntry(kind=kind, table="guidance", read=read, blocks=blocks,
                                     metrics=cross_track_metrics, figures=cross_track_figures,
                                     offset_owner="with [guidance] the orientation controller",
                                     note=_observer_note, description=description, module=module),
                          replace=replace)


def _integral_los_block(spec: ILOSSpec):
    from ..guidance.ilos import IntegralLOSGuidance
    return IntegralLOSGuidance(spec.path, lookahead=spec.lookahead, integral_gain=spec.integral_gain)


register_orientation_guidance("integral_los", parameters=ILOSSpec, block=_integral_los_block,
                              description="Chapter 3: integral LOS (3.10) with the orientation controller (3.11)")


# ----------------------------------------------------------------- Chapter 4: virtual holonomic constraints

def _read_path_following_stack(ctx: StackContext) -> StackSpecs:
    return StackSpecs(guidance=read_path_following(ctx.table("guidance")),
                      control=read_vhc_control(ctx.table("control"), with_guidance=True),
                      observer=read_observer(ctx.table("observer")))


def _read_vhc_stack(ctx: StackContext) -> StackSpecs:
    return StackSpecs(control=read_vhc_control(ctx.table("control"), with_guidance=False),
                      observer=read_observer(ctx.table("observer")))


def _vhc_blocks(sc, model) -> list:
    """Sensors, observer (4.10), vector field (4.13)-(4.15), heading (4.5) and speed (4.6) control,
    compensators (4.2), VHC gait (4.1), body-shape control (4.3) or (2.46)."""
    from ..control.manoeuvring import ConstantReferences, Disabled, HeadingController, SpeedController
    from ..control.vhc import VHCCompensators, VHCGait
    from ..guidance.vector_field import PathFollowingGuidance
    from ..sensors import IdealSensors
    from .components import observer_block
    gs, cs, g = sc.guidance, sc.control, sc.gait
    blocks = [IdealSensors(model)]
    if gs is None:
        pass                                    # constant references: no current estimate needed
    else:                                       # (4.10), or the known current (Section 4.4.5)
        blocks.append(observer_block(sc))
    if gs is not None:
        blocks.append(PathFollowingGuidance(gs.path, speed=gs.speed, k_tran=gs.k_tran, k_int=gs.k_int,
                                            anti_windup=gs.anti_windup))
    else:
        blocks.append(ConstantReferences(heading=cs.heading_ref if cs.heading_ref is not None else sc.heading,
                                         speed=cs.speed_ref if cs.speed_ref is not None else 0.05))
    blocks += [
        HeadingController(epsilon=cs.epsilon, k_n=cs.k_n, k_1=cs.k_1, k_2=cs.k_2) if cs.heading_control
        else Disabled("heading_control", ("u_phi0",)),
        SpeedController(k_z=cs.k_z, k_lambda=cs.k_lambda, k_i=cs.k_speed_integral, start_time=cs.speed_start_time,
                        speed_scale=cs.speed_scale)
        if cs.speed_control else Disabled("speed_control", ("u_lambda",)),
        VHCCompensators(lambda_dot0=cs.lambda_dot0),
        VHCGait(g.amplitude, g.profile, g.phase_shift, phi0_limit=cs.phi0_limit),
    ]
    blocks.append(_joint_controller(sc, model))  # (4.3) or (2.46)
    return blocks


def _path_following_metrics(sc, result) -> dict[str, Any]:
    """The distance to the implicit path as the signal ``path_error`` (m), then :func:`vhc_metrics`."""
    from ..metrics import vhc_metrics
    path = sc.guidance.path
    result.signals["path_error"] = path.distances(np.column_stack([result["p_x"], result["p_y"]]))
    result.units["path_error"] = "m"
    return vhc_metrics(result, current=sc.current)


def _vhc_metrics(sc, result) -> dict[str, Any]:
    from ..metrics import vhc_metrics
    return vhc_metrics(result, current=sc.current, path=False)


def _manoeuvring_figures(sc, result, metrics) -> list:
    from .. import plotting
    path = sc.guidance.path if sc.guidance is not None else None
    return [("manoeuvring.png", plotting.manoeuvring_figure(result, path))]


_VHC = dict(blocks=_vhc_blocks, figures=_manoeuvring_figures, gait_frequency=False,
            joint_kinds=("pd", "feedback_linearizing"))

register_stack(kind="path_following", table="guidance", read=_read_path_following_stack,
               metrics=_path_following_metrics, tables=("joint_control", "guidance", "control", "observer"),
               offset_owner="with [guidance] the heading controller",
               description="Chapter 4: path-following vector field (4.13)-(4.15) with VHC control (4.1)-(4.6)",
               **_VHC)
register_stack(kind="vhc", table="control", read=_read_vhc_stack, metrics=_vhc_metrics,
               tables=("joint_control", "control", "observer"), offset_owner="the heading controller (4.5)",
               description="Chapter 4, Stage 2 alone: VHC heading and speed control to constant references",
               **_VHC)


# ----------------------------------------------------------------- Chapter 6: set-based guidance

def _read_set_based_stack(ctx: StackContext) -> StackSpecs:
    guidance = read_set_based(ctx.table("guidance"), ctx.robot, ctx.position, ctx.top)
    control = read_heading_pd(ctx.table("control"))
    otab = ctx.table("observer")
    observer = None
    if guidance.current_compensation:
        observer = read_observer(otab)
    elif otab.data:
        raise ScenarioError("observer: set guidance.current_compensation = true to use the current observer")
    if any(ctx.current) and not guidance.current_compensation:
        ctx.warn("current.velocity: set-based guidance assumes no current (Assumption 12); consider "
                 "guidance.current_compensation = true")
    return StackSpecs(guidance=guidance, control=control, observer=observer)


def _set_based_blocks(sc, model) -> list:
    """Sensors, [observer], Algorithm 1 (sampled), θ_ref filter (3.13), heading PD (6.8), gait (6.1),
    joint control."""
    from ..control.filters import ThirdOrderReferenceFilter
    from ..control.manoeuvring import HeadingPD
    from ..gaits import OffsetInputGait
    from ..guidance.set_based import SetBasedGuidance
    from ..sensors import IdealSensors
    from .components import observer_block
    gs, cs, g = sc.guidance, sc.control, sc.gait
    blocks = [IdealSensors(model)] + ([] if gs.sensor is None else [gs.sensor.block(model, gs.obstacles)])
    if gs.current_compensation:
        blocks.append(observer_block(sc))
    blocks += [
        SetBasedGuidance(StraightLine(gs.point, gs.direction), gs.obstacles, path_gain=gs.path_gain,
                         circle_gain=gs.circle_gain, path_speed=gs.path_speed, circle_speed=gs.circle_speed,
                         smoothing_gain=gs.smoothing_gain, smoothing_delay=gs.smoothing_delay,
                         sample_period=gs.sample_period, current_compensation=gs.current_compensation,
                         sensed=gs.sensor is not None, speed_filter_time=gs.speed_filter_time),
        ThirdOrderReferenceFilter("theta_ref_filter", input="theta_ref",
                                  outputs=("theta_ref", "dtheta_ref", "ddtheta_ref"),
                                  omega=cs.reference_omega, zeta=cs.reference_zeta, x0=sc.heading),
        HeadingPD(k_p=cs.k_p, k_d=cs.k_d, limit=cs.offset_limit),
        OffsetInputGait(g.amplitude, np.asarray(g.profile), g.frequency, g.phase_shift),
        _joint_controller(sc, model),
    ]
    return blocks


def _set_based_metrics(sc, result) -> dict[str, Any]:
    from ..metrics import set_based_metrics
    return set_based_metrics(result)


def _obstacle_figures(sc, result, metrics) -> list:
    from .. import plotting
    return [("obstacle_avoidance.png", plotting.obstacle_figure(result, sc.guidance, metrics))]


# Explicit wiring (ClosedLoop's connect/aliases): the filter (3.13) smooths Algorithm 1's θ_ref into
# θ̇_ref for the PD law (6.8), which takes θ_ref itself from Algorithm 1 (smoothed by (6.7)); the
# filtered angle is logged as theta_ref_filtered.
_SET_BASED_CONNECT = {"theta_ref_filter.theta_ref": "guidance.theta_ref",
                      "heading_control.theta_ref": "guidance.theta_ref",
                      "heading_control.dtheta_ref": "theta_ref_filter.dtheta_ref"}
_SET_BASED_ALIASES = {"guidance.theta_ref": "theta_ref", "theta_ref_filter.theta_ref": "theta_ref_filtered"}

register_stack(kind="set_based", table="guidance", read=_read_set_based_stack, blocks=_set_based_blocks,
               connect=_SET_BASED_CONNECT, aliases=_SET_BASED_ALIASES,
               metrics=_set_based_metrics, figures=_obstacle_figures,
               tables=("joint_control", "guidance", "control", "observer"),
               offset_owner="with [guidance] the heading controller",
               description="Chapter 6: set-based path following with obstacle avoidance (Algorithm 1)")
