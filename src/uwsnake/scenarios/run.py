"""A single-run scenario: robot + current + gait + joint control + a registered stack on one model.

``RunScenario.from_dict`` validates a parsed scenario file (all units converted to SI once,
here); ``build_loop`` turns it into the closed loop of blocks; ``config`` is the resolved
scenario that ``summary.json`` records.

The guidance layer and the control stack are not chosen here: the file names a stack kind
(``[guidance] kind``, ``[control] kind``, or neither for a plain gait), and the entry registered
under that kind in :data:`uwsnake.registry.STACKS` reads its tables and builds its blocks
(docs/registry.md). The robot models are registered at the end of this module, in
:data:`uwsnake.registry.MODELS`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..control.joint import JointGains
from ..currents import read_current
from ..gaits import OffsetSchedule, amplitude_profile, joint_amplitude_complex, joint_amplitude_control_oriented
from ..models import FluidModel
from ..models import MODELS as _MODEL_CLASSES
from ..params import PropulsionWarning, RobotParameters, robot_from_mapping
from ..registry import (JOINT_CONTROLLERS, MODELS, STACK_TABLES, STACKS, StackContext, StackEntry, choose_component,
                        register_model, select_stack)
from ..sim.blocks import ClosedLoop
from ..sim.simulate import BACKENDS, COMPILED_METHODS, METHODS, SolverOptions
from .guidance import HardwareSpec, ObserverSpec, read_hardware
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


#: Most entries of gait.offset_schedule (each switch time is a solver restart).
MAX_SCHEDULE_ENTRIES = 1000

#: Most sample instants of one sampled block in a run (each restarts the integrator).
MAX_SAMPLE_INSTANTS = 1_000_000


def check_sample_period(key: str, period: float | None, duration: float) -> None:
    """A sample period no longer than the run and giving at most :data:`MAX_SAMPLE_INSTANTS`."""
    if period is None:
        return
    if period > duration:
        raise ScenarioError(f"{key} = {period:g}: must be <= duration = {duration:g} (no sample would follow "
                            "the first)")
    if duration / period > MAX_SAMPLE_INSTANTS:
        raise ScenarioError(f"{key} = {period:g}: duration / {key.rsplit('.', 1)[-1]} = {duration / period:.3g} "
                            f"sample instants, more than {MAX_SAMPLE_INSTANTS:g} (each restarts the integrator); "
                            "raise it or shorten duration")


#: Memory the output grid of one run may take (states and logged signals, 8 bytes each).
MAX_OUTPUT_BYTES = 4 << 30


def output_grid_bytes(duration: float, output_step: float, n_links: int) -> float:
    """Estimated bytes of a run's output grid: (duration / output_step + 1) points times the
    columns a stack logs (about 20 per link plus 60: states, joint signals, link positions)."""
    return (duration / output_step + 1.0) * (20.0 * n_links + 60.0) * 8.0


def check_output_size(duration: float, output_step: float, n_links: int) -> None:
    """Reject, before anything is allocated, an output grid that cannot be held in memory."""
    need = output_grid_bytes(duration, output_step, n_links)
    if need > MAX_OUTPUT_BYTES:
        points = duration / output_step + 1.0
        raise ScenarioError(f"duration = {duration:g}, output_step = {output_step:g}, robot.n_links = {n_links}: "
                            f"{points:.3g} output points need about {need / 2 ** 30:.3g} GiB, more than "
                            f"{MAX_OUTPUT_BYTES // 2 ** 30} GiB; raise output_step or shorten duration")


#: The built-in ``joint_control.kind`` values (all: ``registry.component_kinds(JOINT_CONTROLLERS)``;
#: they are registered in :mod:`uwsnake.scenarios.components`, with the note why a stack may not offer one).
JOINT_KINDS = ("feedback_linearizing", "pd")


@dataclass(frozen=True)
class RunScenario:
    """A validated single-run scenario (SI units).

    ``stack`` is the registered stack kind (:data:`uwsnake.registry.STACKS`); ``guidance``,
    ``control`` and ``observer`` are the specs its reader returned (``None`` where it has no
    such layer).
    """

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
    guidance: Any = None
    control: Any = None
    observer: ObserverSpec | None = None
    joint_kind: str = "feedback_linearizing"
    feedforward_gains: tuple[float, float] = (0.01, 0.01)
    hardware: HardwareSpec | None = None
    stack: str = "none"
    #: A non-constant current field (uwsnake.currents); None for the constant ``current``.
    current_field: Any = None
    #: the dotted keys changed on the command line (``--set``), for the record and the figure titles
    overrides: tuple[str, ...] = ()

    @property
    def stack_entry(self) -> StackEntry:
        """The registered stack this scenario runs."""
        return STACKS[self.stack]

    # Convenience flags, derived from the registered kind (the loader, build_loop and the runner
    # dispatch through stack_entry, not through these).
    @property
    def adaptive(self) -> bool:
        """Adaptive backstepping from absolute velocities (Chapter 5)."""
        return self.stack == "adaptive_backstepping"

    @property
    def set_based(self) -> bool:
        """Set-based path following with obstacle avoidance (Chapter 6)."""
        return self.stack == "set_based"

    @property
    def vhc(self) -> bool:
        """Control with virtual holonomic constraints (Chapter 4), with or without a path."""
        return self.stack in ("path_following", "vhc")

    @property
    def path_following(self) -> bool:
        """VHC path following along an implicit path (Chapter 4)."""
        return self.stack == "path_following"

    @property
    def hardware_like(self) -> bool:
        return self.hardware is not None and self.hardware.enabled

    # ------------------------------------------------------------------ parsing
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, name: str = "scenario") -> "RunScenario":
        """Validate ``data`` (a parsed TOML scenario); raises :class:`ScenarioError`, or
        ``TypeError`` when ``data`` is not a mapping at all. Values that are valid but implausible
        (degree-sized radians, a gait above a few Hz: :mod:`.plausibility`) become ``warnings``."""
        from dataclasses import replace

        from .plausibility import collecting, current_warnings, gait_warnings
        with collecting() as notes:
            sc = cls._from_dict(data, name=name)
        g = sc.gait
        notes += gait_warnings(frequency=g.frequency if sc.stack_entry.gait_frequency else None,
                               amplitude=g.amplitude, revolute=MODELS[sc.model].revolute, already=notes)
        notes += current_warnings(sc)
        return replace(sc, warnings=tuple(notes) + sc.warnings) if notes else sc

    @classmethod
    def _from_dict(cls, data: Mapping[str, Any], *, name: str = "scenario") -> "RunScenario":
        if not isinstance(data, Mapping):
            raise TypeError(f"RunScenario.from_dict: data must be a mapping (a parsed scenario table, e.g. "
                            f"from tomllib.load), got {type(data).__name__}")
        if not isinstance(name, str):
            raise TypeError(f"RunScenario.from_dict: name must be a str, got {type(name).__name__}")
        from . import check_tree
        check_tree(data)
        top = TableReader(data)
        name = top.string("name", name)
        description = top.string("description", "")
        model = top.choice("model", MODELS.kinds(), "complex")
        mod = MODELS[model]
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
        check_output_size(duration, output_step, robot.n_links)

        if isinstance(data.get("current"), list):     # `current = [V_x, V_y]`: a constant current
            top.data["current"] = {"velocity": data["current"]}
        current_field = read_current(top.table("current"))
        current = current_field.velocity
        note = current_field.assumption_warning()
        if note:
            caught.append(note)

        # the stack: chosen by [guidance] kind / [control] kind through the registry
        stack = select_stack(top)
        stack.check_model(model)
        for table in STACK_TABLES:
            if table not in stack.tables and data.get(table):
                raise stack.unused_table_error(table)

        gtab = top.table("gait")
        if not stack.gait_frequency:
            for k in ("frequency", "frequency_deg_s"):
                if gtab.has(k):
                    raise ScenarioError(f"gait.{k}: with virtual holonomic constraints the gait frequency is the "
                                        "compensator state lambda_dot; set control.lambda_dot0 instead")
        gait = _read_gait(gtab, model, robot)

        jc = top.table("joint_control")
        joint = choose_component(JOINT_CONTROLLERS, jc, "kind", stack.joint_kinds[0])
        joint_kind = joint.kind
        if joint_kind not in stack.joint_kinds:
            note = joint.note or f"{stack.label} uses {', '.join(map(repr, stack.joint_kinds))}"
            raise ScenarioError(f"joint_control.kind = {joint_kind!r}: {note}")
        try:
            gains = JointGains(jc.number("kp", 20.0), jc.number("kd", 5.0))
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
        # the feed-forward gains of (4.3); read (and validated) always, used by the PD law only
        ff = (jc.number("k_u_lambda", 0.01, ge=0), jc.number("k_u_phi", 0.01, ge=0))
        if not joint.options.get("feedforward"):
            ff = (0.0, 0.0)
        jc.finish()

        ini = top.table("initial")
        position = tuple(ini.vector("position", 2, [0.0, 0.0]))
        heading = ini.angle("heading", 0.0)
        ini.finish()

        sol = top.table("solver")
        # (4.3) on the complex model is stiff (joint modes near -4500 1/s): the compiled BDF there.
        # Hardware-like loops (servos, sampled at 10-20 Hz) have their steps bounded by the transient
        # after each zero-order-hold jump, not by stability: the compiled Dormand-Prince is as fast
        # and more accurate there (docs/thesis-decisions.md). Elsewhere Dormand-Prince (ode45).
        hw_raw = data.get("hardware", {})
        hw_on = isinstance(hw_raw, Mapping) and bool(hw_raw) and hw_raw.get("enabled", True) is True
        method = sol.choice("method", METHODS, "BDF" if joint.options.get("stiff") and not hw_on else "RK45")
        backend = sol.choice("backend", BACKENDS, "auto")
        solver = SolverOptions(method=method, rtol=sol.number("rtol", 1e-5, gt=0, lt=1),
                               atol=sol.number("atol", 1e-5, gt=0, lt=1),
                               max_step=sol.number("max_step", math.inf, gt=0) if sol.has("max_step") else math.inf,
                               backend=backend,
                               max_evaluations=sol.number("max_evaluations", None, integer=True, gt=0),
                               max_wall_time=_limit(sol, "max_wall_time", 600.0),
                               divergence_speed=_limit(sol, "divergence_speed", 100.0))
        if backend == "compiled" and method not in COMPILED_METHODS:
            raise ScenarioError(f"solver.backend = 'compiled': needs solver.method = one of "
                                f"{', '.join(COMPILED_METHODS)} (the compiled integrators; got {method!r})")
        sol.finish()

        fl = top.table("fluid")
        fluid = FluidModel(linear_drag=fl.boolean("linear_drag", True),
                           quadratic_drag=fl.boolean("quadratic_drag", True),
                           fluid_torque=fl.boolean("fluid_torque", True),
                           added_mass=fl.boolean("added_mass", False))
        fl.finish()
        if not mod.fluid_switches and (not fluid.linear_drag or not fluid.quadratic_drag or not fluid.fluid_torque
                                       or fluid.added_mass):
            raise ScenarioError(f"fluid: only the complex model has switchable fluid effects (model = {model!r})")

        # the stack's own tables (the initial pose is read before: the set-based layout checks need it)
        ctx = StackContext(top=top, model=model, robot=robot, current=current, gait=gait, position=position,
                           heading=heading, warnings=caught)
        specs = stack.read(ctx)
        for table in STACK_TABLES:
            if table not in top.known:
                top.known.append(table)             # empty (a given, unread table was rejected above)
        if stack.offset_owner and (gait.offset.default != 0.0 or gait.offset.segments):
            raise ScenarioError(f"gait.offset / gait.offset_schedule: {stack.offset_owner} sets the joint offset; "
                                "remove them")

        hardware = read_hardware(top.table("hardware"))
        periods = [("guidance.sample_period", getattr(specs.guidance, "sample_period", None))]
        if hardware is not None and hardware.enabled:
            periods += [("hardware.control_period", hardware.control_period),
                        ("hardware.sensor_period", hardware.sensor_period)]
        for key, period in periods:
            check_sample_period(key, period, duration)
        if hardware is not None and hardware.enabled and hardware.velocity_estimator == "finite_difference":
            from ..hardware import MAX_DIFFERENCE_SAMPLES
            span = hardware.difference_interval / hardware.sensor_period
            if span > MAX_DIFFERENCE_SAMPLES:            # each sample in the interval is a discrete state
                raise ScenarioError(f"hardware.difference_interval = {hardware.difference_interval:g}: spans "
                                    f"{span:.3g} sensor periods of {hardware.sensor_period:g} s, more than "
                                    f"{MAX_DIFFERENCE_SAMPLES} (the estimator keeps one sample per period)")

        met = top.table("metrics")
        average_from = met.number("average_from", min(10.0, 0.25 * duration), ge=0)
        if average_from >= duration:
            raise ScenarioError(f"metrics.average_from = {average_from:g}: must be < duration = {duration:g}")
        met.finish()
        top.finish()
        return cls(name=name, description=description, model=model, duration=duration, output_step=output_step,
                   robot=robot, current=current, gait=gait, gains=gains, position=position, heading=heading,
                   solver=solver, fluid=fluid, average_from=average_from, warnings=tuple(caught),
                   guidance=specs.guidance, control=specs.control, observer=specs.observer, joint_kind=joint_kind,
                   feedforward_gains=ff, hardware=hardware, stack=stack.kind,
                   current_field=None if current_field.kind == "constant" else current_field)

    # ------------------------------------------------------------------ output
    def config(self) -> dict[str, Any]:
        """The resolved scenario in SI units (radians, metres, seconds)."""
        g = self.gait
        return {
            "name": self.name, "description": self.description, "model": self.model,
            "duration": self.duration, "output_step": self.output_step,
            "robot": {k: v for k, v in self.robot.to_dict().items()},
            "current": (self.current_field.config() if self.current_field is not None
                        else {"velocity": list(self.current)}),
            "gait": {"scaling": g.scaling if isinstance(g.scaling, str) else list(g.scaling),
                     "profile": list(g.profile), "amplitude": g.amplitude,
                     "amplitude_unit": "rad" if MODELS[self.model].revolute else "m",
                     "max_link_angle": g.max_link_angle, "frequency": g.frequency, "phase_shift": g.phase_shift,
                     "offset": g.offset.default,
                     "offset_schedule": [{"start": a, "end": b, "value": v} for a, b, v in g.offset.segments]},
            "joint_control": {"kind": self.joint_kind, "kp": self.gains.kp, "kd": self.gains.kd,
                              **({"k_u_lambda": self.feedforward_gains[0], "k_u_phi": self.feedforward_gains[1]}
                                 if JOINT_CONTROLLERS[self.joint_kind].options.get("feedforward") else {})},
            "initial": {"position": list(self.position), "heading": self.heading},
            "solver": {"method": self.solver.method, "backend": self.solver.backend,
                       **({"max_evaluations": self.solver.max_evaluations}
                          if self.solver.max_evaluations is not None else {}),
                       "max_wall_time": self.solver.max_wall_time, "divergence_speed": self.solver.divergence_speed,
                       "rtol": self.solver.rtol, "atol": self.solver.atol,
                       "max_step": None if math.isinf(self.solver.max_step) else self.solver.max_step},
            "fluid": {"linear_drag": self.fluid.linear_drag, "quadratic_drag": self.fluid.quadratic_drag,
                      "fluid_torque": self.fluid.fluid_torque,
                      **({"added_mass": True} if self.fluid.added_mass else {})},
            "metrics": {"average_from": self.average_from},
            **({"guidance": self.guidance.config()} if self.guidance else {}),
            **({"control": self.control.config()} if self.control else {}),
            **({"observer": self.observer.config()} if self.observer else {}),
            **({"hardware": self.hardware.config()} if self.hardware_like else {}),
            **({"overrides": list(self.overrides)} if self.overrides else {}),
        }


def _read_gait(tab: TableReader, model: str, robot: RobotParameters) -> GaitSpec:
    n = robot.n_links
    mod = MODELS[model]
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
        amplitude = mod.amplitude(max_link_angle, phase_shift, robot)             # (2.37) or (2.43)
    elif given[0] == "amplitude_deg":
        if not mod.revolute:
            raise ScenarioError(f"gait.amplitude_deg = {tab.data['amplitude_deg']}: the {mod.label} model's "
                                "joints are prismatic; give gait.amplitude in metres or gait.max_link_angle_deg")
        amplitude = tab.angle("amplitude", gt=0)
    else:
        amplitude = tab.number("amplitude", gt=0)

    unit_ok = "deg" if mod.revolute else None
    default_offset = _read_offset_value(tab, "offset", model, amplitude, default=0.0, allow_deg=unit_ok)
    segments = []
    schedule = tab.tables("offset_schedule")
    if len(schedule) > MAX_SCHEDULE_ENTRIES:
        raise ScenarioError(f"gait.offset_schedule: {len(schedule)} entries; at most {MAX_SCHEDULE_ENTRIES} "
                            "(each one restarts the solver)")
    for entry in schedule:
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
        raise ScenarioError(f"{tab.key(key + '_deg')}: the {MODELS[model].label} model's joint offset is a length; "
                            f"give {tab.key(key)} in metres")
    if fraction_key is not None and tab.has(fraction_key):
        if tab.has(key) or tab.has(f"{key}_deg"):
            raise ScenarioError(f"{tab.path}: give one of {key}, {key}_deg, {fraction_key}")
        return tab.number(fraction_key) * amplitude
    if tab.has(key) or tab.has(f"{key}_deg"):
        return tab.angle(key) if MODELS[model].revolute else tab.number(key)
    tab.known.extend([key, f"{key}_deg"] + ([fraction_key] if fraction_key else []))
    return default


def require_scenario(sc: Any, where: str) -> None:
    """``TypeError`` naming the argument unless ``sc`` is a validated :class:`RunScenario`."""
    if not isinstance(sc, RunScenario):
        hint = " (validate it first: RunScenario.from_dict(data))" if isinstance(sc, Mapping) else ""
        raise TypeError(f"{where}: sc must be a RunScenario, got {type(sc).__name__}{hint}")


def build_loop(sc: RunScenario) -> ClosedLoop:
    """The closed loop of a scenario (DESIGN.md §2), in its ideal or hardware-like form.

    Blocks validate their parameters; their ``ValueError`` becomes a :class:`ScenarioError`.
    """
    require_scenario(sc, "build_loop")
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
    inner = {b.name for b in stack}
    # the stack's wiring among its own blocks; a source outside the stack becomes the bare signal
    # name, a measurement of the sampled sensors (which replace the ideal ones under the same names)
    connect = {k: (v if v.partition(".")[0] in inner else v.partition(".")[2] or v)
               for k, v in loop.connect.items() if k.partition(".")[0] in inner}
    aliases = {k: v for k, v in loop.aliases.items() if k.partition(".")[0] in inner}
    controller = SampledController(stack, period=hw.control_period, probe=probe, substeps=hw.substeps,
                                   connect=connect, aliases=aliases)
    servo = ServoJoints(model, gain=hw.servo_gain, damping=hw.servo_damping, torque_limit=hw.torque_limit)
    return ClosedLoop([sensors, controller, servo, model], name=sc.name)


def _ideal_loop(sc: RunScenario) -> ClosedLoop:
    """The registered stack's blocks (:attr:`StackEntry.blocks`) around the registered model."""
    model = MODELS[sc.model].build(sc)
    entry = sc.stack_entry
    connect, aliases = ((w(sc) if callable(w) else w) for w in (entry.connect, entry.aliases))
    return ClosedLoop(list(entry.blocks(sc, model)) + [model], name=sc.name, connect=connect, aliases=aliases)


# ---------------------------------------------------------------------------------------------
# The robot models (uwsnake.models), registered here because the registry entry needs the
# scenario's units; their classes stay in uwsnake.models.MODELS.


def _build_complex(sc: RunScenario):
    return _MODEL_CLASSES["complex"](sc.robot, current=_current_of(sc), position=sc.position,
                                     heading=sc.heading, fluid=sc.fluid)


def _build_control_oriented(sc: RunScenario):
    return _MODEL_CLASSES["control_oriented"](sc.robot, current=_current_of(sc), position=sc.position,
                                              heading=sc.heading)


def _current_of(sc: RunScenario):
    """The scenario's current field (uwsnake.currents), or its constant ``current``."""
    return sc.current_field if sc.current_field is not None else sc.current


register_model(kind="complex", cls=_MODEL_CLASSES["complex"], build=_build_complex, revolute=True,
               amplitude=lambda theta_max, delta, robot: joint_amplitude_complex(theta_max, delta),     # (2.37)
               forward_speed_signal="speed_rel", fluid_switches=True, label="complex",
               description="the complex model (2.18): revolute joints, drag and added mass per link")
register_model(kind="control_oriented", cls=_MODEL_CLASSES["control_oriented"], build=_build_control_oriented,
               revolute=False,
               amplitude=lambda theta_max, delta, robot: joint_amplitude_control_oriented(theta_max, delta,
                                                                                          robot.link_length),  # (2.43)
               forward_speed_signal="v_t_rel", label="control-oriented",
               description="the control-oriented model (2.33): prismatic joints, linear drag")


def _limit(tab, key: str, default: float) -> float:
    """A limit of ``[solver]`` (``max_wall_time`` s, ``divergence_speed`` body lengths/s): a
    number > 0, or ``inf`` for none (see :class:`~uwsnake.sim.simulate.SolverOptions`)."""
    v = tab.raw(key, default)
    if isinstance(v, float) and v == math.inf:
        return v
    return tab.number(key, default, gt=0)
