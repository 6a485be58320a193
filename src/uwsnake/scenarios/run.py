"""A single-run scenario: robot + current + gait + joint control on one model.

``RunScenario.from_dict`` validates a parsed scenario file (all units converted to SI once,
here); ``build_loop`` turns it into the closed loop of blocks; ``config`` is the resolved
scenario that ``summary.json`` records.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..control.joint import JointGains, joint_controller_for
from ..gaits import (OffsetSchedule, SinusoidalGait, amplitude_profile, joint_amplitude_complex,
                     joint_amplitude_control_oriented)
from ..models import MODELS, FluidModel
from ..params import PropulsionWarning, RobotParameters, robot_from_mapping
from ..sim.blocks import AbstractBlock, ClosedLoop
from ..sim.simulate import BACKENDS, SOLVERS, SolverOptions
from .guidance import (HardwareSpec, HeadingPDSpec, ILOSSpec, read_hardware, ObserverSpec, OrientationControlSpec, SetBasedSpec,
                       VectorFieldSpec, VHCControlSpec, read_guidance, read_heading_pd, read_observer,
                       read_orientation_control, read_path_following, read_set_based, read_vhc_control)
from .reader import ScenarioError, TableReader

__all__ = ["RunScenario", "GaitSpec", "build_loop", "build_controller"]



@dataclass(frozen=True)
class GaitSpec:
    """The gait of a scenario, resolved to the model's joint units (rad or m)."""

    profile: tuple[float, ...]
    scaling: Any
    amplitude: float
    frequency: float
    phase_shift: float
    offset: OffsetSchedule
    max_link_angle: float | None = None


@dataclass(frozen=True)
class RunScenario:
    """A validated single-run scenario (SI units)."""

    name: str
    description: str
    model: str
    duration: float
    output_step: float
    robot: RobotParameters
    current: tuple[float, float]
    gait: GaitSpec
    gains: JointGains
    position: tuple[float, float]
    heading: float
    solver: SolverOptions
    fluid: FluidModel
    average_from: float
    warnings: tuple[str, ...] = field(default=())
    guidance: ILOSSpec | VectorFieldSpec | SetBasedSpec | None = None
    control: OrientationControlSpec | VHCControlSpec | HeadingPDSpec | None = None
    observer: ObserverSpec | None = None
    joint_kind: str = "feedback_linearizing"
    feedforward_gains: tuple[float, float] = (0.01, 0.01)
    hardware: HardwareSpec | None = None

    @property
    def adaptive(self) -> bool:
        """Adaptive backstepping from absolute velocities (Chapter 5)."""
        from .adaptive import AdaptiveSpec
        return isinstance(self.control, AdaptiveSpec)

    @property
    def set_based(self) -> bool:
        """Set-based path following with obstacle avoidance (Chapter 6)."""
        return isinstance(self.guidance, SetBasedSpec)

    @property
    def vhc(self) -> bool:
        """Control with virtual holonomic constraints (Chapter 4), with or without a path."""
        return isinstance(self.control, VHCControlSpec)

    @property
    def path_following(self) -> bool:
        """VHC path following along an implicit path (Chapter 4)."""
        return isinstance(self.guidance, VectorFieldSpec)

    @property
    def hardware_like(self) -> bool:
        return self.hardware is not None and self.hardware.enabled

    # ------------------------------------------------------------------ parsing
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, name: str = "scenario") -> "RunScenario":
        """Validate ``data`` (a parsed TOML scenario); raises :class:`ScenarioError`."""
        top = TableReader(data)
        name = top.string("name", name)
        description = top.string("description", "")
        model = top.choice("model", tuple(MODELS), "complex")
        duration = top.number("duration", 40.0, gt=0)
        output_step = top.number("output_step", 0.01, gt=0)
        if output_step > duration:
            raise ScenarioError(f"output_step = {output_step:g}: must be <= duration = {duration:g}")

        robot_tab = top.table("robot")
        caught: list[str] = []
        with warnings.catch_warnings(record=True) as wlist:
            warnings.simplefilter("always", PropulsionWarning)
            try:
                robot = robot_from_mapping(robot_tab.data)
            except ValueError as exc:
                raise ScenarioError(str(exc)) from None
        caught.extend(str(w.message) for w in wlist if issubclass(w.category, PropulsionWarning))

        cur = top.table("current")
        current = tuple(cur.vector("velocity", 2, [0.0, 0.0]))
        cur.finish()

        g_raw = data.get("guidance", {})
        g_kind = g_raw.get("kind") if isinstance(g_raw, Mapping) else None
        c_raw = data.get("control", {})
        c_kind = c_raw.get("kind") if isinstance(c_raw, Mapping) else None
        vhc = g_kind == "path_following" or (not g_raw and c_kind == "vhc")
        adaptive = c_kind == "adaptive_backstepping"
        if adaptive:
            if model != "control_oriented":
                raise ScenarioError(f"control.kind = 'adaptive_backstepping': the Chapter 5 controllers are designed on "
                                    f"the control-oriented model; set model = \"control_oriented\" (got {model!r})")
            for table in ("joint_control", "guidance", "observer"):
                if data.get(table):
                    raise ScenarioError(f"{table}: not used with control.kind = 'adaptive_backstepping' (the adaptive "
                                        "stack has its own joint, velocity and orientation controllers); remove it")
        set_based = g_kind == "set_based"
        gtab = top.table("gait")
        if vhc or adaptive:
            for k in ("frequency", "frequency_deg_s"):
                if gtab.has(k):
                    raise ScenarioError(f"gait.{k}: with virtual holonomic constraints the gait frequency is the "
                                        "compensator state lambda_dot; set control.lambda_dot0 instead")
        gait = _read_gait(gtab, model, robot)

        jc = top.table("joint_control")
        joint_kind = jc.choice("kind", ("feedback_linearizing", "pd"), "pd" if vhc else "feedback_linearizing")
        if joint_kind == "pd" and not vhc:
            raise ScenarioError("joint_control.kind = 'pd': the PD body-shape controller (4.3) enforces virtual "
                                "holonomic constraints; use it with [guidance] kind = \"path_following\"")
        try:
            gains = JointGains(jc.number("kp", 20.0), jc.number("kd", 5.0))
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
        # the feed-forward gains of (4.3); read (and validated) always, used by the PD law only
        ff = (jc.number("k_u_lambda", 0.01, ge=0), jc.number("k_u_phi", 0.01, ge=0))
        if joint_kind != "pd":
            ff = (0.0, 0.0)
        jc.finish()

        ini = top.table("initial")
        position = tuple(ini.vector("position", 2, [0.0, 0.0]))
        heading = ini.angle("heading", 0.0)
        ini.finish()

        sol = top.table("solver")
        # (4.3) and stiff position servos make the loop stiff: LSODA there, Dormand-Prince elsewhere
        hw_raw = data.get("hardware", {})
        hw_on = isinstance(hw_raw, Mapping) and bool(hw_raw) and hw_raw.get("enabled", True) is True
        method = sol.choice("method", tuple(SOLVERS), "LSODA" if joint_kind == "pd" or hw_on else "RK45")
        backend = sol.choice("backend", BACKENDS, "auto")
        solver = SolverOptions(method=method, rtol=sol.number("rtol", 1e-5, gt=0, lt=1),
                               atol=sol.number("atol", 1e-5, gt=0, lt=1),
                               max_step=sol.number("max_step", math.inf, gt=0) if sol.has("max_step") else math.inf,
                               backend=backend,
                               max_evaluations=sol.number("max_evaluations", 10_000_000, integer=True, gt=0))
        if backend == "compiled" and method != "RK45":
            raise ScenarioError(f"solver.backend = 'compiled': needs solver.method = 'RK45' (got {method!r})")
        sol.finish()

        fl = top.table("fluid")
        fluid = FluidModel(linear_drag=fl.boolean("linear_drag", True),
                           quadratic_drag=fl.boolean("quadratic_drag", True),
                           fluid_torque=fl.boolean("fluid_torque", True))
        fl.finish()
        if model != "complex" and (not fluid.linear_drag or not fluid.quadratic_drag or not fluid.fluid_torque):
            raise ScenarioError(f"fluid: only the complex model has switchable fluid effects (model = {model!r})")

        # the initial pose is needed by the set-based layout checks, so it is read before guidance
        ctab = top.table("control")
        control = None
        observer = None
        if adaptive:
            from .adaptive import read_adaptive_control
            guidance = None
            control = read_adaptive_control(ctab, robot=robot, current=current, gait_amplitude=gait.amplitude,
                                            gait_phase_shift=gait.phase_shift, gait_profile=gait.profile)
            if gait.offset.default != 0.0 or gait.offset.segments:
                raise ScenarioError("gait.offset / gait.offset_schedule: the orientation controller (5.24) sets the "
                                    "joint offset; remove them")
            for k in ("guidance", "observer"):
                top.known.append(k)
        elif vhc:
            with_guidance = bool(g_raw)
            guidance = read_path_following(top.table("guidance")) if with_guidance else None
            top.known.append("guidance")
            control = read_vhc_control(ctab, with_guidance=with_guidance)
            observer = read_observer(top.table("observer"))
        elif set_based:
            guidance = read_set_based(top.table("guidance"), robot, position)
            control = read_heading_pd(ctab)
            otab = top.table("observer")
            if guidance.current_compensation:
                observer = read_observer(otab)
            elif otab.data:
                raise ScenarioError("observer: set guidance.current_compensation = true to use the current observer")
        else:
            guidance = read_guidance(top.table("guidance"))
            if top.table("observer").data:
                raise ScenarioError("observer: the current observer belongs to [guidance] kind = \"path_following\"")
        if adaptive:
            pass
        elif vhc or set_based:
            if gait.offset.default != 0.0 or gait.offset.segments:
                raise ScenarioError("gait.offset / gait.offset_schedule: with [guidance] the heading controller "
                                    "sets the joint offset; remove them")
        elif guidance is not None:
            control = read_orientation_control(ctab, model, robot)
            if gait.offset.default != 0.0 or gait.offset.segments:
                raise ScenarioError("gait.offset / gait.offset_schedule: with [guidance] the orientation controller "
                                    "sets the joint offset; remove them")
        elif ctab.data:
            raise ScenarioError("control: a [control] table needs a [guidance] table (kind = \"integral_los\"), "
                                "kind = \"vhc\" or kind = \"adaptive_backstepping\"")
        if isinstance(guidance, ILOSSpec):
            caught.extend(_hopeless(model, robot, gait, current))
        if set_based and any(current) and not guidance.current_compensation:
            caught.append("current.velocity: set-based guidance assumes no current (Assumption 12); consider "
                          "guidance.current_compensation = true")

        hardware = read_hardware(top.table("hardware"))

        met = top.table("metrics")
        average_from = met.number("average_from", min(10.0, 0.25 * duration), ge=0)
        if average_from >= duration:
            raise ScenarioError(f"metrics.average_from = {average_from:g}: must be < duration = {duration:g}")
        met.finish()
        top.finish()
        return cls(name=name, description=description, model=model, duration=duration, output_step=output_step,
                   robot=robot, current=current, gait=gait, gains=gains, position=position, heading=heading,
                   solver=solver, fluid=fluid, average_from=average_from, warnings=tuple(caught),
                   guidance=guidance, control=control, observer=observer, joint_kind=joint_kind,
                   feedforward_gains=ff, hardware=hardware)

    # ------------------------------------------------------------------ output
    def config(self) -> dict[str, Any]:
        """The resolved scenario in SI units (radians, metres, seconds)."""
        g = self.gait
        return {
            "name": self.name, "description": self.description, "model": self.model,
            "duration": self.duration, "output_step": self.output_step,
            "robot": {k: v for k, v in self.robot.to_dict().items()},
            "current": {"velocity": list(self.current)},
            "gait": {"scaling": g.scaling if isinstance(g.scaling, str) else list(g.scaling),
                     "profile": list(g.profile), "amplitude": g.amplitude,
                     "amplitude_unit": "rad" if self.model == "complex" else "m",
                     "max_link_angle": g.max_link_angle, "frequency": g.frequency, "phase_shift": g.phase_shift,
                     "offset": g.offset.default,
                     "offset_schedule": [{"start": a, "end": b, "value": v} for a, b, v in g.offset.segments]},
            "joint_control": {"kind": self.joint_kind, "kp": self.gains.kp, "kd": self.gains.kd,
                              **({"k_u_lambda": self.feedforward_gains[0], "k_u_phi": self.feedforward_gains[1]}
                                 if self.joint_kind == "pd" else {})},
            "initial": {"position": list(self.position), "heading": self.heading},
            "solver": {"method": self.solver.method, "backend": self.solver.backend,
                       "max_evaluations": self.solver.max_evaluations,
                       "rtol": self.solver.rtol, "atol": self.solver.atol,
                       "max_step": None if math.isinf(self.solver.max_step) else self.solver.max_step},
            "fluid": {"linear_drag": self.fluid.linear_drag, "quadratic_drag": self.fluid.quadratic_drag,
                      "fluid_torque": self.fluid.fluid_torque},
            "metrics": {"average_from": self.average_from},
            **({"guidance": self.guidance.config()} if self.guidance else {}),
            **({"control": self.control.config()} if self.control else {}),
            **({"observer": self.observer.config()} if self.observer else {}),
            **({"hardware": self.hardware.config()} if self.hardware_like else {}),
        }


def _read_gait(tab: TableReader, model: str, robot: RobotParameters) -> GaitSpec:
    n = robot.n_links
    scaling = tab.raw("scaling", "lateral_undulation")
    try:
        profile = amplitude_profile(scaling, n)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    frequency = tab.angle("frequency", math.radians(120.0), unit="deg_s", gt=0)
    phase_shift = tab.angle("phase_shift", math.radians(40.0), gt=0, lt=2 * math.pi)

    given = [k for k in ("max_link_angle", "max_link_angle_deg", "amplitude", "amplitude_deg") if tab.has(k)]
    if len(given) != 1:
        raise ScenarioError(f"gait: give exactly one of max_link_angle_deg, amplitude_deg (complex) or amplitude "
                            f"(rad for complex, m for control_oriented); got {', '.join(given) or 'none'}")
    max_link_angle = None
    if given[0].startswith("max_link_angle"):
        max_link_angle = tab.angle("max_link_angle", gt=0, lt=math.pi / 2)
        if model == "complex":
            amplitude = joint_amplitude_complex(max_link_angle, phase_shift)                    # (2.37)
        else:
            amplitude = joint_amplitude_control_oriented(max_link_angle, phase_shift, robot.link_length)  # (2.43)
    elif given[0] == "amplitude_deg":
        if model != "complex":
            raise ScenarioError(f"gait.amplitude_deg = {tab.data['amplitude_deg']}: the control-oriented model's "
                                "joints are prismatic; give gait.amplitude in metres or gait.max_link_angle_deg")
        amplitude = tab.angle("amplitude", gt=0)
    else:
        amplitude = tab.number("amplitude", gt=0)

    unit_ok = "deg" if model == "complex" else None
    default_offset = _read_offset_value(tab, "offset", model, amplitude, default=0.0, allow_deg=unit_ok)
    segments = []
    for entry in tab.tables("offset_schedule"):
        start = entry.number("start", 0.0, ge=0)
        end = entry.number("end", math.inf, gt=start)
        value = _read_offset_value(entry, "value", model, amplitude, default=None, allow_deg=unit_ok,
                                   fraction_key="amplitude_fraction")
        if value is None:
            raise ScenarioError(f"{entry.path}: give value, value_deg (complex) or amplitude_fraction")
        entry.finish()
        segments.append((start, end, value))
    tab.finish()
    return GaitSpec(profile=tuple(float(v) for v in profile), scaling=scaling, amplitude=float(amplitude),
                    frequency=frequency, phase_shift=phase_shift,
                    offset=OffsetSchedule(default=default_offset, segments=tuple(segments)),
                    max_link_angle=max_link_angle)


def _read_offset_value(tab: TableReader, key: str, model: str, amplitude: float, *, default, allow_deg,
                       fraction_key: str | None = None):
    """An offset in joint units: ``key`` (rad or m), ``key_deg`` (complex only) or a fraction of α."""
    if not allow_deg and tab.has(f"{key}_deg"):
        raise ScenarioError(f"{tab.key(key + '_deg')}: the control-oriented model's joint offset is a length; "
                            f"give {tab.key(key)} in metres")
    if fraction_key is not None and tab.has(fraction_key):
        if tab.has(key) or tab.has(f"{key}_deg"):
            raise ScenarioError(f"{tab.path}: give one of {key}, {key}_deg, {fraction_key}")
        return tab.number(fraction_key) * amplitude
    if tab.has(key) or tab.has(f"{key}_deg"):
        return tab.angle(key) if model == "complex" else tab.number(key)
    tab.known.extend([key, f"{key}_deg"] + ([fraction_key] if fraction_key else []))
    return default


def build_loop(sc: RunScenario) -> ClosedLoop:
    """The closed loop of a scenario (DESIGN.md §2), in its ideal or hardware-like form.

    Blocks validate their parameters; their ``ValueError`` becomes a :class:`ScenarioError`.
    """
    try:
        loop = _ideal_loop(sc)
        return _hardware_loop(sc, loop) if sc.hardware_like else loop
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


def build_controller(sc: RunScenario):
    """The scenario's control stack as a :class:`~uwsnake.hardware.SampledController` (whatever
    ``[hardware] enabled`` says), ready for :class:`~uwsnake.hardware.RealTimeController`."""
    from ..hardware import SampledController
    loop = _hardware_loop(sc, _ideal_loop(sc))
    return next(b for b in loop.blocks if isinstance(b, SampledController))


def _hardware_loop(sc: RunScenario, loop: ClosedLoop) -> ClosedLoop:
    """Sampled sensors + sampled controller (zero-order hold) + position servos around the same stack."""
    from ..hardware import SampledController, SampledSensors, ServoJoints
    from ..models.base import AbstractRobotModel
    from ..sensors import IdealSensors
    hw = sc.hardware if sc.hardware is not None else read_hardware(TableReader({}, "hardware"))
    model = next(b for b in loop.blocks if isinstance(b, AbstractRobotModel))
    ideal = next((b for b in loop.blocks if isinstance(b, IdealSensors)), None) or IdealSensors(model)
    probe = ideal.outputs(0.0, None, {"plant_state": model.initial_state()})
    sensors = SampledSensors(model, period=hw.sensor_period, velocity=hw.velocity_estimator,
                             interval=hw.difference_interval, cutoff_hz=hw.cutoff_hz, speed=hw.speed,
                             head_frame_speed=hw.head_frame_speed, current=sc.current, epsilon=ideal.epsilon,
                             position_noise=hw.position_noise, angle_noise=hw.angle_noise, seed=hw.seed)
    stack = [b for b in loop.blocks if b is not model and b is not ideal and b.name != "joint_control"]
    controller = SampledController(stack, period=hw.control_period, probe=probe, substeps=hw.substeps)
    servo = ServoJoints(model, gain=hw.servo_gain, damping=hw.servo_damping, torque_limit=hw.torque_limit)
    return ClosedLoop([sensors, controller, servo, model], name=sc.name)


def _ideal_loop(sc: RunScenario) -> ClosedLoop:
    cls = MODELS[sc.model]
    kwargs = dict(current=sc.current, position=sc.position, heading=sc.heading)
    if sc.model == "complex":
        kwargs["fluid"] = sc.fluid
    model = cls(sc.robot, **kwargs)
    g = sc.gait
    if sc.adaptive:
        from ..control.adaptive import adaptive_blocks
        return ClosedLoop(adaptive_blocks(model, sc.control) + [model], name=sc.name)
    if sc.vhc:
        return ClosedLoop(_vhc_blocks(sc, model), name=sc.name)
    if sc.set_based:
        return ClosedLoop(_set_based_blocks(sc, model) + [joint_controller_for(model, sc.gains), model], name=sc.name)
    if sc.guidance is None:
        gait = SinusoidalGait(g.amplitude, np.asarray(g.profile), g.frequency, g.phase_shift, g.offset)
        return ClosedLoop([gait, joint_controller_for(model, sc.gains), model], name=sc.name)
    return ClosedLoop(_ilos_blocks(sc, model) + [joint_controller_for(model, sc.gains), model], name=sc.name)


def _ilos_blocks(sc: RunScenario, model) -> list:
    """Sensors -> integral LOS (3.10) -> θ_ref filter (3.13) -> orientation controller (3.11) -> φ0 shaping -> gait."""
    from ..control.filters import SaturatedLowPass, ThirdOrderReferenceFilter
    from ..control.orientation import ModelBasedOrientationController
    from ..gaits import OffsetInputGait
    from ..guidance import IntegralLOSGuidance, StraightLine
    from ..sensors import IdealSensors
    gs, cs, g = sc.guidance, sc.control, sc.gait
    blocks = [
        IdealSensors(model, epsilon=cs.epsilon, speed=cs.speed_measurement),
        IntegralLOSGuidance(StraightLine(gs.point, gs.direction), lookahead=gs.lookahead,
                            integral_gain=gs.integral_gain),
        ThirdOrderReferenceFilter("theta_ref_filter", input="theta_ref_cmd",
                                  outputs=("theta_ref", "dtheta_ref", "ddtheta_ref"), omega=cs.reference_omega,
                                  zeta=cs.reference_zeta, x0=sc.heading),
        ModelBasedOrientationController(k_theta=cs.k_theta, lambda_1=cs.lambda_1, lambda_2=cs.lambda_2,
                                        amplitude=g.amplitude, profile=g.profile, frequency=g.frequency,
                                        phase_shift=g.phase_shift, start_time=cs.start_time,
                                        min_speed=cs.min_speed, speed_scale=cs.speed_scale),
    ]
    outs = ("phi0", "dphi0", "ddphi0")
    if cs.offset_filter == "reference":
        shaper = ThirdOrderReferenceFilter("offset_filter", input="phi0_cmd", outputs=outs, omega=cs.offset_omega,
                                           zeta=cs.offset_zeta)
        if math.isfinite(cs.offset_limit):
            raise ScenarioError("control.offset_filter.limit: saturation is only available with kind = \"low_pass\"")
    else:
        shaper = SaturatedLowPass("offset_filter", input="phi0_cmd", outputs=outs, limit=cs.offset_limit,
                                  cutoff_hz=cs.offset_cutoff_hz)
    gait = OffsetInputGait(g.amplitude, np.asarray(g.profile), g.frequency, g.phase_shift)
    return blocks + [shaper, gait]


def _set_based_blocks(sc: RunScenario, model) -> list:
    """Sensors, [observer], Algorithm 1 (sampled), θ_ref filter (3.13), heading PD (6.8), gait (6.1)."""
    from ..control.filters import ThirdOrderReferenceFilter
    from ..control.manoeuvring import HeadingPD
    from ..gaits import OffsetInputGait
    from ..guidance import StraightLine
    from ..guidance.set_based import SetBasedGuidance
    from ..observers import CurrentObserver
    from ..sensors import IdealSensors
    gs, cs, g = sc.guidance, sc.control, sc.gait
    blocks = [IdealSensors(model)]
    if gs.current_compensation:
        obs = sc.observer
        blocks.append(CurrentObserver(gain=obs.gain, z0=obs.initial_state(sc.position)))
    blocks += [
        SetBasedGuidance(StraightLine(gs.point, gs.direction), gs.obstacles, path_gain=gs.path_gain,
                         circle_gain=gs.circle_gain, path_speed=gs.path_speed, circle_speed=gs.circle_speed,
                         smoothing_gain=gs.smoothing_gain, smoothing_delay=gs.smoothing_delay,
                         sample_period=gs.sample_period, current_compensation=gs.current_compensation),
        ThirdOrderReferenceFilter("theta_ref_filter", input="theta_ref",
                                  outputs=("theta_ref_filtered", "dtheta_ref", "ddtheta_ref"),
                                  omega=cs.reference_omega, zeta=cs.reference_zeta, x0=sc.heading),
        HeadingPD(k_p=cs.k_p, k_d=cs.k_d, limit=cs.offset_limit),
        OffsetInputGait(g.amplitude, np.asarray(g.profile), g.frequency, g.phase_shift),
    ]
    return blocks


def _vhc_blocks(sc: RunScenario, model) -> list:
    """Sensors, observer (4.10), vector field (4.13)-(4.15), heading (4.5) and speed (4.6) control,
    compensators (4.2), VHC gait (4.1), body-shape control (4.3) or (2.46), plant."""
    from ..control.manoeuvring import ConstantReferences, Disabled, HeadingController, SpeedController
    from ..control.vhc import BodyShapeController, VHCCompensators, VHCGait
    from ..guidance.vector_field import PathFollowingGuidance
    from ..observers import CurrentObserver
    from ..sensors import IdealSensors
    gs, cs, obs, g = sc.guidance, sc.control, sc.observer, sc.gait
    blocks = [IdealSensors(model)]
    if gs is None:
        pass                                    # constant references: no current estimate needed
    elif obs.enabled:
        blocks.append(CurrentObserver(gain=obs.gain, z0=obs.initial_state(sc.position)))
    else:                                       # Section 4.4.5: the known current replaces the observer
        blocks.append(_KnownCurrent(np.asarray(sc.current)))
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
    if sc.joint_kind == "pd":
        blocks.append(BodyShapeController(model, kp=sc.gains.kp, kd=sc.gains.kd, k_u_lambda=sc.feedforward_gains[0],
                                          k_u_phi=sc.feedforward_gains[1]))
    else:
        blocks.append(joint_controller_for(model, sc.gains))
    return blocks + [model]


class _KnownCurrent(AbstractBlock):
    """The known current in place of an estimate (``[observer] enabled = false``, as Section 4.4.5)."""

    name = "observer"
    output_names = ("current_estimate",)
    output_columns = {"current_estimate": ("current_estimate_x", "current_estimate_y")}
    feedthrough = False

    def __init__(self, value) -> None:
        self.value = np.asarray(value, dtype=float)

    def outputs(self, t, x, u):
        return {"current_estimate": self.value}


def _hopeless(model: str, robot: RobotParameters, gait: GaitSpec, current) -> list[str]:
    """Assumption 9: warn when the averaged relative forward speed (2.63) cannot beat the current."""
    from ..analysis.averaging import relative_forward_speed
    if model == "control_oriented":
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
