"""The ``[guidance]`` and ``[control]`` tables of a scenario (Chapter 3: integral LOS).

Model-dependent defaults follow the thesis: on the control-oriented model the stack of
Section 3.5 (shifted point ε of (3.3), v_t,rel measured, third-order filters (3.13) for θ_ref and
φ0); on the complex model the stack of Section 3.6.2 (ε = 0, θ̄, v_t,rel approximated by the
relative speed, φ0 saturated at ±20° and low-pass filtered at 1.25 Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..params import RobotParameters
from ..sensors import SPEED_MEASUREMENTS
from .reader import ScenarioError, TableReader

__all__ = ["ILOSSpec", "OrientationControlSpec", "read_guidance", "read_orientation_control", "epsilon_3_3"]


def epsilon_3_3(robot: RobotParameters) -> float:
    """ε of (3.3): ``−2(N−1) c_p / (N m λ2)``, m (−0.343 m for Mamba)."""
    n = robot.n_links
    return -2.0 * (n - 1) * robot.c_p / (n * robot.link_mass * robot.lambda_2)


@dataclass(frozen=True)
class ILOSSpec:
    """``[guidance] kind = "integral_los"``."""

    point: tuple[float, float]
    direction: float
    lookahead: float
    integral_gain: float
    v_min: float | None
    v_max: float | None
    v_c_max: float | None

    def config(self) -> dict[str, Any]:
        return {"kind": "integral_los", "path": {"kind": "line", "point": list(self.point),
                                                 "direction": self.direction},
                "lookahead": self.lookahead, "integral_gain": self.integral_gain,
                "v_min": self.v_min, "v_max": self.v_max, "v_c_max": self.v_c_max}


@dataclass(frozen=True)
class OrientationControlSpec:
    """``[control]`` for the model-based orientation controller (3.11)."""

    k_theta: float
    lambda_1: float
    lambda_2: float
    epsilon: float
    speed_measurement: str
    speed_scale: float
    start_time: float
    min_speed: float
    reference_omega: float
    reference_zeta: float
    offset_filter: str
    offset_omega: float
    offset_zeta: float
    offset_limit: float
    offset_cutoff_hz: float

    def config(self) -> dict[str, Any]:
        return {"kind": "model_based_orientation", **{k: (None if isinstance(v, float) and math.isinf(v) else v)
                                                      for k, v in self.__dict__.items()}}


def _read_straight_path(tab: TableReader) -> tuple[tuple[float, float], float]:
    """``path = { kind = "line", point = [x, y], direction_deg = γ }`` of a straight-path guidance."""
    path = tab.table("path")
    path.choice("kind", ("line",), "line")
    point = tuple(path.vector("point", 2, [0.0, 0.0]))
    direction = path.angle("direction", 0.0)
    path.finish()
    return point, direction


def read_guidance(tab: TableReader) -> ILOSSpec | None:
    if not tab.data:
        tab.finish()
        return None
    tab.choice("kind", ("integral_los",))
    point, direction = _read_straight_path(tab)
    lookahead = tab.number("lookahead", gt=0)
    integral_gain = tab.number("integral_gain", gt=0)
    v_min = tab.number("v_min", None, gt=0)
    v_max = tab.number("v_max", None, gt=0)
    v_c_max = tab.number("v_c_max", None, ge=0)
    if v_min is not None and v_max is not None and v_max < v_min:
        raise ScenarioError(f"guidance.v_max = {v_max:g}: must be >= guidance.v_min = {v_min:g}")
    tab.finish()
    return ILOSSpec(point=point, direction=direction, lookahead=lookahead, integral_gain=integral_gain,
                    v_min=v_min, v_max=v_max, v_c_max=v_c_max)


def read_orientation_control(tab: TableReader, model: str, robot: RobotParameters) -> OrientationControlSpec:
    complex_ = model == "complex"
    tab.choice("kind", ("model_based_orientation",), "model_based_orientation")
    k_theta = tab.number("k_theta", 0.5, gt=0)
    lambda_1 = tab.number("lambda_1", robot.lambda_1, ge=0)
    lambda_2 = tab.number("lambda_2", robot.lambda_2, gt=0)
    epsilon = tab.number("epsilon", 0.0 if complex_ else epsilon_3_3(robot))
    speed = tab.choice("speed_measurement", SPEED_MEASUREMENTS, "relative_speed" if complex_ else "v_t_rel")
    speed_scale = tab.number("speed_scale", 1.0, gt=0)
    start_time = tab.number("start_time", 2.0, ge=0)
    min_speed = tab.number("min_speed", 0.005, gt=0)
    ref = tab.table("reference_filter")
    r_omega = ref.number("omega", 2 * math.pi if complex_ else math.pi / 2, gt=0)
    r_zeta = ref.number("zeta", 1.0, gt=0)
    ref.finish()
    off = tab.table("offset_filter")
    kind = off.choice("kind", ("reference", "low_pass"), "low_pass" if complex_ else "reference")
    o_omega = off.number("omega", math.pi / 2, gt=0)
    o_zeta = off.number("zeta", 1.0, gt=0)
    if complex_:
        limit = off.angle("limit", math.radians(20.0), gt=0)
    else:
        limit = off.number("limit", math.inf, gt=0)
        if off.has("limit_deg"):
            raise ScenarioError("control.offset_filter.limit_deg: the control-oriented model's offset is a length; "
                                "give control.offset_filter.limit in metres")
    cutoff = off.number("cutoff_hz", 1.25, gt=0)
    off.finish()
    tab.finish()
    return OrientationControlSpec(k_theta=k_theta, lambda_1=lambda_1, lambda_2=lambda_2, epsilon=epsilon,
                                  speed_measurement=speed, speed_scale=speed_scale, start_time=start_time,
                                  min_speed=min_speed, reference_omega=r_omega, reference_zeta=r_zeta,
                                  offset_filter=kind, offset_omega=o_omega, offset_zeta=o_zeta, offset_limit=limit,
                                  offset_cutoff_hz=cutoff)


# ---------------------------------------------------------------------------------------------
# Chapter 4: path following with virtual holonomic constraints


@dataclass(frozen=True)
class VectorFieldSpec:
    """``[guidance] kind = "path_following"`` (4.13)–(4.15), (4.18)."""

    path: Any
    speed: float
    k_tran: float
    k_int: float
    anti_windup: bool

    def config(self) -> dict[str, Any]:
        return {"kind": "path_following", "path": self.path.describe(), "speed": self.speed, "k_tran": self.k_tran,
                "k_int": self.k_int, "anti_windup": self.anti_windup}


@dataclass(frozen=True)
class ObserverSpec:
    """``[observer]``: the current observer (4.10)–(4.11)."""

    gain: float
    z0: tuple[float, float] | None
    initial_estimate: tuple[float, float] | None
    enabled: bool

    def initial_state(self, position) -> tuple[float, float]:
        """The observer state z(0): given, or from the initial estimate, ``z0 = v̂_c(0) − k_o p(0)`` (4.11)."""
        if self.z0 is not None:
            return self.z0
        est = self.initial_estimate if self.initial_estimate is not None else (0.0, 0.0)
        return (est[0] - self.gain * position[0], est[1] - self.gain * position[1])

    def config(self) -> dict[str, Any]:
        return {"gain": self.gain, "z0": None if self.z0 is None else list(self.z0),
                "initial_estimate": None if self.initial_estimate is None else list(self.initial_estimate),
                "enabled": self.enabled}


@dataclass(frozen=True)
class VHCControlSpec:
    """``[control] kind = "vhc"``: heading (4.5) and speed (4.6) controllers, compensator start."""

    epsilon: float
    k_n: float
    k_1: float
    k_2: float
    k_z: float
    k_lambda: float
    k_speed_integral: float
    lambda_dot0: float
    heading_control: bool = True
    speed_control: bool = True
    heading_ref: float | None = None
    speed_ref: float | None = None
    phi0_limit: float = math.inf
    speed_start_time: float = 0.0
    speed_scale: float = 1.0

    def config(self) -> dict[str, Any]:
        return {"kind": "vhc", **{k: (None if isinstance(v, float) and math.isinf(v) else v)
                                  for k, v in self.__dict__.items()}}


def read_path_following(tab: TableReader) -> VectorFieldSpec:
    from ..guidance.implicit import path_from_mapping
    tab.choice("kind", ("path_following",))
    path = path_from_mapping(tab.table("path"))
    speed = tab.number("speed", 0.08, gt=0)
    k_tran = tab.number("k_tran", 0.25, gt=0)
    k_int = tab.number("k_int", 0.002, ge=0)
    anti = tab.boolean("anti_windup", False)
    tab.finish()
    return VectorFieldSpec(path=path, speed=speed, k_tran=k_tran, k_int=k_int, anti_windup=anti)


def read_observer(tab: TableReader) -> ObserverSpec:
    """``[observer]``: ``enabled = false`` uses the known current instead of an estimate (as the
    experiments of Section 4.4.5 did)."""
    enabled = tab.boolean("enabled", True)
    gain = tab.number("gain", 0.05, gt=0)
    z0 = tab.vector("z0", 2, None) if tab.has("z0") else None
    est = tab.vector("initial_estimate", 2, None) if tab.has("initial_estimate") else None
    tab.known.extend(["z0", "initial_estimate"])
    if z0 is not None and est is not None:
        raise ScenarioError("observer.z0 and observer.initial_estimate: give one of them, not both")
    tab.finish()
    return ObserverSpec(gain=gain, z0=None if z0 is None else tuple(z0),
                        initial_estimate=None if est is None else tuple(est), enabled=enabled)


def read_vhc_control(tab: TableReader, *, with_guidance: bool = True) -> VHCControlSpec:
    """``[control] kind = "vhc"``. Without ``[guidance]`` (Stage 2 tested alone, Section 4.4.2–4.4.3)
    the references are constant: ``heading_ref_deg`` and ``speed_ref`` (m/s)."""
    tab.choice("kind", ("vhc",), "vhc")
    heading_ref = tab.angle("heading_ref", None)
    speed_ref = tab.number("speed_ref", None, gt=0)
    if with_guidance and (heading_ref is not None or speed_ref is not None):
        raise ScenarioError("control.heading_ref / control.speed_ref: with [guidance] the references come from the "
                            "path-following vector field; remove them or the [guidance] table")
    spec = VHCControlSpec(epsilon=tab.number("epsilon", 0.01, gt=0), k_n=tab.number("k_n", 10.0, gt=0),
                          k_1=tab.number("k_1", 0.1, gt=0), k_2=tab.number("k_2", 0.1, gt=0),
                          k_z=tab.number("k_z", 1.0, gt=0), k_lambda=tab.number("k_lambda", 22.5, gt=0),
                          k_speed_integral=tab.number("k_speed_integral", 0.0, ge=0),
                          lambda_dot0=tab.angle("lambda_dot0", math.pi / 2, unit="deg_s"),
                          heading_control=tab.boolean("heading_control", True),
                          speed_control=tab.boolean("speed_control", True),
                          heading_ref=heading_ref, speed_ref=speed_ref,
                          phi0_limit=tab.angle("phi0_limit", math.inf, gt=0),
                          speed_start_time=tab.number("speed_start_time", 0.0, ge=0),
                          speed_scale=tab.number("speed_scale", 1.0, gt=0))
    tab.finish()
    return spec


# ---------------------------------------------------------------------------------------------
# Chapter 6: set-based path following with obstacle avoidance


@dataclass(frozen=True)
class SetBasedSpec:
    """``[guidance] kind = "set_based"`` (Algorithm 1, (6.4)–(6.7))."""

    point: tuple[float, float]
    direction: float
    obstacles: tuple[Any, ...]
    path_gain: float
    circle_gain: float
    path_speed: float
    circle_speed: float
    smoothing_gain: float
    smoothing_delay: float
    sample_period: float
    current_compensation: bool

    def config(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k not in ("obstacles", "point", "direction")}
        return {"kind": "set_based", "path": {"kind": "line", "point": list(self.point), "direction": self.direction},
                "obstacles": [{"centre": list(o.centre), "safe_radius": o.safe_radius,
                               "mode_change_radius": o.mode_change_radius} for o in self.obstacles], **d}


@dataclass(frozen=True)
class HeadingPDSpec:
    """``[control] kind = "heading_pd"`` (6.8) with the θ_ref filter (3.13)."""

    k_p: float
    k_d: float
    offset_limit: float
    reference_omega: float
    reference_zeta: float

    def config(self) -> dict[str, Any]:
        return {"kind": "heading_pd", **self.__dict__}


def read_set_based(tab: TableReader, robot: RobotParameters, start) -> SetBasedSpec:
    from ..guidance.set_based import Obstacle, check_layout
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
        e.finish()
        obstacles.append(Obstacle(centre=centre, safe_radius=r_s, mode_change_radius=r_m))
    try:
        check_layout(obstacles, start)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    spec = SetBasedSpec(point=point, direction=direction, obstacles=tuple(obstacles),
                        path_gain=tab.number("path_gain", 0.02, gt=0), circle_gain=tab.number("circle_gain", 0.012, gt=0),
                        path_speed=tab.number("path_speed", 0.05, gt=0),
                        circle_speed=tab.number("circle_speed", 0.05, gt=0),
                        smoothing_gain=tab.number("smoothing_gain", 0.8, gt=0),
                        smoothing_delay=tab.number("smoothing_delay", 2.0, ge=0),
                        sample_period=tab.number("sample_period", 0.1, gt=0),
                        current_compensation=tab.boolean("current_compensation", False))
    tab.finish()
    return spec


def read_heading_pd(tab: TableReader) -> HeadingPDSpec:
    tab.choice("kind", ("heading_pd",), "heading_pd")
    ref = tab.table("reference_filter")
    spec = HeadingPDSpec(k_p=tab.number("k_p", 0.56, ge=0), k_d=tab.number("k_d", 0.03, ge=0),
                         offset_limit=tab.angle("offset_limit", math.radians(20.0), gt=0),
                         reference_omega=ref.number("omega", math.pi / 2, gt=0), reference_zeta=ref.number("zeta", 1.0, gt=0))
    ref.finish()
    tab.finish()
    return spec


# ---------------------------------------------------------------------------------------------
# The hardware-like loop (sampled control, position servos, motion-capture sensing)


@dataclass(frozen=True)
class HardwareSpec:
    """``[hardware]``: sampled control, sensing and position servos (Sections 3.6.2, 4.4, 6.4.1)."""

    enabled: bool
    control_period: float
    sensor_period: float
    velocity_estimator: str
    difference_interval: float
    cutoff_hz: float
    speed: str
    head_frame_speed: bool
    position_noise: float
    angle_noise: float
    seed: int
    servo_gain: float
    servo_damping: float
    torque_limit: float
    substeps: int

    def config(self) -> dict[str, Any]:
        return dict(self.__dict__)


def read_hardware(tab: TableReader) -> HardwareSpec:
    from ..hardware import VELOCITY_ESTIMATORS
    enabled = tab.boolean("enabled", bool(tab.data))
    spec = HardwareSpec(
        enabled=enabled,
        control_period=tab.number("control_period", 0.1, gt=0),
        sensor_period=tab.number("sensor_period", 0.1, gt=0),
        velocity_estimator=tab.choice("velocity_estimator", VELOCITY_ESTIMATORS, "finite_difference"),
        difference_interval=tab.number("difference_interval", 2.0, gt=0),
        cutoff_hz=tab.number("cutoff_hz", 0.2, gt=0),
        speed=tab.choice("speed", ("relative_speed", "v_t_rel"), "relative_speed"),
        head_frame_speed=tab.boolean("head_frame_speed", False),
        position_noise=tab.number("position_noise", 0.0, ge=0),
        angle_noise=tab.angle("angle_noise", 0.0, ge=0),
        seed=tab.number("seed", 0, integer=True),
        servo_gain=tab.number("servo_gain", 30.0, gt=0),
        servo_damping=tab.number("servo_damping", 0.8, ge=0),
        torque_limit=tab.number("torque_limit", 5.0, gt=0),
        substeps=tab.number("substeps", 4, integer=True, ge=1))
    tab.finish()
    return spec
