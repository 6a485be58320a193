"""Component registries: what a scenario file may name, and how each named thing is read and built.

DESIGN.md §3, "Components register themselves". Instead of ``if kind == …`` chains in the loader
and the runner, each component registers an entry under its kind:

* :data:`STACKS` — the guidance layer and the control stack under it, keyed by the kind the
  scenario names (``[guidance] kind = "integral_los"``, ``[control] kind = "vhc"``, … and
  ``"none"`` for a plain gait). A :class:`StackEntry` holds the scenario-table reader, the block
  factory ``(sc, model) -> [blocks]``, the metrics ``(sc, result) -> dict`` and the figures
  ``(sc, result, metrics) -> [(filename, Figure)]`` of its stack, plus the few facts the loader
  checks generically (which tables it reads, whether it sets the gait offset, …).
* :data:`MODELS` — the robot models (``model = "complex"``), as :class:`ModelEntry`.

Parameters of a component are a frozen dataclass deriving from :class:`AbstractParameters` whose
fields carry their unit, bounds and documentation in ``dataclasses.field(metadata=…)`` (write them
with :func:`param`). One generic reader, :func:`read_parameters`, reads any such class from a
scenario table through :class:`~uwsnake.scenarios.reader.TableReader`, so every error is one line
naming key, value and what is allowed; the same metadata validates the dataclass when it is built
from Python.

Registration happens when the module that defines a component is imported. The registries import
the modules of :data:`BUILTIN_MODULES` (and the ``uwsnake.components`` entry points of installed
packages) the first time they are asked for an entry, so a new guidance law is one module (its
kernel, its parameter dataclass, one ``register_*`` call) plus one scenario file, and one line in
:data:`BUILTIN_MODULES` when it ships with uwsnake.

This module imports nothing of uwsnake at import time, so any module may import it.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Callable, Iterator, Mapping, Sequence

__all__ = ["Registry", "StackEntry", "StackSpecs", "StackContext", "ModelEntry", "STACKS", "MODELS",
           "STACK_TABLES", "BUILTIN_MODULES", "ENTRY_POINT_GROUP", "register_stack", "register_model",
           "select_stack", "load_components", "GuidanceLawEntry", "LayerEntry", "GUIDANCE_LAWS", "LAYERS",
           "register_guidance_law", "register_layer", "layer_kinds", "layer", "Param", "param", "AbstractParameters", "read_parameters",
           "parameter_table", "ComponentEntry", "JOINT_CONTROLLERS", "PATHS", "SENSORS", "OBSERVERS", "CURRENTS",
           "OFFSET_FILTERS", "register_component", "component_kinds", "component", "choose_component"]

#: Modules whose import registers the built-in components (imported on the first look-up).
BUILTIN_MODULES: tuple[str, ...] = (
    "uwsnake.scenarios.run",             # the two robot models
    "uwsnake.scenarios.guidance",        # none (plain gait), integral_los, path_following, vhc, set_based
    "uwsnake.scenarios.adaptive",        # adaptive_backstepping
    "uwsnake.guidance.los",              # proportional_los: the worked example of docs/registry.md
    "uwsnake.scenarios.compose",         # composed: guidance laws x heading/speed layers (GUIDANCE_LAWS, LAYERS)
    "uwsnake.currents",                  # current fields (CURRENTS)
    "uwsnake.guidance.implicit",         # path kinds of Chapter 4 (PATHS)
    "uwsnake.scenarios.components",      # joint controllers, sensors, observers, offset filters
)

#: Entry-point group through which installed packages register components.
ENTRY_POINT_GROUP = "uwsnake.components"

#: The scenario tables a stack may read; a stack that does not read one rejects it when given.
STACK_TABLES: tuple[str, ...] = ("joint_control", "guidance", "control", "observer", "heading", "speed")

_LOADED: list[bool] = []


def load_components() -> None:
    """Import :data:`BUILTIN_MODULES` and the ``uwsnake.components`` entry points (once)."""
    if _LOADED:
        return
    _LOADED.append(True)                 # set first: the modules import this one while loading
    try:
        for name in BUILTIN_MODULES:
            importlib.import_module(name)
        from importlib.metadata import entry_points
        for ep in entry_points(group=ENTRY_POINT_GROUP):
            ep.load()
    except BaseException:
        _LOADED.clear()
        raise


def _scenario_error(message: str) -> Exception:
    from .scenarios.reader import ScenarioError
    return ScenarioError(message)


class Registry:
    """Entries keyed by kind, in registration order.

    Parameters
    ----------
    what : str
        What the entries are ("stack", "model"), for messages.
    """

    def __init__(self, what: str) -> None:
        self.what = what
        self._entries: dict[str, Any] = {}

    def register(self, entry: Any, *, replace: bool = False) -> Any:
        """Add ``entry`` under ``entry.kind``; registering a kind twice is an error unless ``replace``."""
        kind = getattr(entry, "registry_key", None) or entry.kind
        if not (isinstance(kind, str) and kind):
            raise ValueError(f"{self.what} kind = {kind!r}: must be a non-empty string")
        old = self._entries.get(kind)
        same_module = old is not None and getattr(old, "module", None) == getattr(entry, "module", None) != ""
        if old is not None and not replace and old is not entry and not same_module:
            raise ValueError(f"{self.what} kind {kind!r} is already registered "
                             f"(by {getattr(self._entries[kind], 'module', '?')}); pass replace=True to override")
        self._entries[kind] = entry
        return entry

    def unregister(self, kind: str) -> None:
        """Remove ``kind`` (tests register toy components and remove them again)."""
        self._entries.pop(kind, None)

    def __getitem__(self, kind: str) -> Any:
        load_components()
        try:
            return self._entries[kind]
        except KeyError:
            raise KeyError(f"{self.what} kind {kind!r} is not registered (registered: "
                           f"{', '.join(repr(k) for k in self._entries)})") from None

    def get(self, kind: str, default: Any = None) -> Any:
        load_components()
        return self._entries.get(kind, default)

    def kinds(self, **where: Any) -> tuple[str, ...]:
        """Registered kinds, optionally only entries whose attributes equal ``where``."""
        load_components()
        return tuple(k for k, e in self._entries.items() if all(getattr(e, a) == v for a, v in where.items()))

    def __contains__(self, kind: object) -> bool:
        load_components()
        return kind in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.kinds())

    def __len__(self) -> int:
        return len(self.kinds())

    def values(self) -> list[Any]:
        load_components()
        return list(self._entries.values())


# ---------------------------------------------------------------------------------------------
# Stacks: guidance layer + control stack


@dataclass(frozen=True)
class StackSpecs:
    """What a stack's reader returns: the validated ``[guidance]``, ``[control]`` and ``[observer]``
    specs (SI units; each ``None`` when the stack has no such layer). They become the
    :class:`~uwsnake.scenarios.run.RunScenario` fields of the same names."""

    guidance: Any = None
    control: Any = None
    observer: Any = None


@dataclass
class StackContext:
    """What a stack's reader may use: the top-level reader and the parts of the scenario read before.

    ``table(name)`` hands out the reader of a top-level table (and marks it known);
    ``warn(message)`` adds a warning that ``summary.json`` records.
    """

    top: Any                          # TableReader of the whole file
    model: str
    robot: Any                        # RobotParameters
    current: tuple[float, float]
    gait: Any                         # GaitSpec
    position: tuple[float, float]
    heading: float
    warnings: list[str] = field(default_factory=list)

    def table(self, name: str):
        return self.top.table(name)

    def warn(self, message: str) -> None:
        self.warnings.append(message)


@dataclass(frozen=True)
class StackEntry:
    """One registered stack (a guidance law with its control stack, or a control stack alone).

    Attributes
    ----------
    kind : str
        The registry key and the value of ``<table>.kind`` in a scenario file.
    table : str
        The table whose ``kind`` selects the entry: ``"guidance"``, ``"control"``, or ``""`` for
        the one entry used when nothing else is selected (the plain gait).
    read : callable
        ``read(ctx: StackContext) -> StackSpecs``: reads and validates the stack's tables.
    blocks : callable
        ``blocks(sc, model) -> list`` of every block of the loop except the plant ``model``
        (which the loop builder appends), in evaluation order as far as it matters for logging.
    connect, aliases : mapping, optional
        The stack's explicit wiring, passed to :class:`~uwsnake.sim.blocks.ClosedLoop`
        (``{"consumer.input": "producer.output"}``, ``{"producer.output": "signal_name"}``); the
        hardware-like form passes the entries among the controller's blocks to its sampled
        controller. Inputs not listed are wired by name. Either may be a callable
        ``(sc) -> mapping`` when the wiring depends on the scenario (the composed stack).
    metrics : callable, optional
        ``metrics(sc, result) -> dict`` added to the run metrics of :func:`uwsnake.metrics.run_metrics`.
        A ``"warnings"`` list in it goes to ``summary.json``'s warnings.
    figures : callable, optional
        ``figures(sc, result, metrics) -> [(filename, Figure)]`` written beside ``overview.png``.
    tables : tuple of str
        The tables of :data:`STACK_TABLES` the reader reads; the others are rejected when given
        (one-line error ``<table>: not used with …``).
    gait_frequency : bool
        False when the gait frequency is a controller state (virtual holonomic constraints):
        ``gait.frequency`` is then rejected.
    offset_owner : str
        Who sets the joint offset φ0 (e.g. "the orientation controller (5.24)"); non-empty means
        ``gait.offset`` / ``gait.offset_schedule`` are rejected.
    joint_kinds : tuple of str
        Allowed ``joint_control.kind`` values, the default first.
    models : tuple of str
        Models the stack is designed on (empty: all); ``model_note`` says why.
    replaces_guidance : bool
        For ``table = "control"``: the stack has no guidance layer, so it is selected even when a
        ``[guidance]`` table is given (which it then rejects). Otherwise a ``[guidance]`` table
        selects the guidance entry and this entry only applies without one.
    note : str or callable
        Appended to the "not used with" errors (a callable is evaluated when the error is raised).
    description : str
        One line for listings and docs.
    selected_by : tuple of str
        Tables whose presence (non-empty) selects this stack before any ``kind`` is looked at
        (the composed stack: ``[heading]`` / ``[speed]``).
    """

    kind: str
    table: str
    read: Callable[[StackContext], StackSpecs]
    blocks: Callable[[Any, Any], list]
    metrics: Callable[[Any, Any], dict] | None = None
    connect: Mapping[str, str] | Callable[[Any], Mapping[str, str]] = field(default_factory=dict)
    aliases: Mapping[str, str] | Callable[[Any], Mapping[str, str]] = field(default_factory=dict)
    figures: Callable[[Any, Any, Mapping[str, Any]], list] | None = None
    tables: tuple[str, ...] = ("joint_control", "guidance", "control")
    gait_frequency: bool = True
    offset_owner: str = ""
    joint_kinds: tuple[str, ...] = ("feedback_linearizing",)
    models: tuple[str, ...] = ()
    model_note: str = ""
    replaces_guidance: bool = False
    note: str | Callable[[], str] = ""
    description: str = ""
    module: str = ""
    selected_by: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.table not in ("guidance", "control", "heading", ""):
            raise ValueError(f"stack {self.kind!r}: table = {self.table!r}: must be 'guidance', 'control', "
                             "'heading' or ''")
        unknown = [t for t in self.tables if t not in STACK_TABLES]
        if unknown:
            raise ValueError(f"stack {self.kind!r}: tables {unknown}: must be among {STACK_TABLES}")
        if not self.joint_kinds:
            raise ValueError(f"stack {self.kind!r}: joint_kinds must name at least one joint controller")

    @property
    def label(self) -> str:
        """How messages name the stack: ``guidance.kind = 'integral_los'`` or ``a plain gait``."""
        if self.selected_by:
            return f"a composition ({' / '.join(f'[{t}]' for t in self.selected_by)})"
        return f"{self.table}.kind = {self.kind!r}" if self.table else "a plain gait"

    def unused_table_error(self, table: str) -> Exception:
        note = self.note() if callable(self.note) else self.note
        return _scenario_error(f"{table}: not used with {self.label}{f' ({note})' if note else ''}; remove it")

    def check_model(self, model: str) -> None:
        if self.models and model not in self.models:
            want = (f'set model = "{self.models[0]}"' if len(self.models) == 1 else
                    f"set model to one of {', '.join(repr(m) for m in self.models)}")
            note = f"{self.model_note}; " if self.model_note else ""
            raise _scenario_error(f"{self.label}: {note}{want} (got {model!r})")


#: Registered stacks, keyed by kind.
STACKS = Registry("stack")


def register_stack(entry: StackEntry | None = None, *, replace: bool = False, **attributes: Any) -> StackEntry:
    """Register a :class:`StackEntry` (given, or built from keyword ``attributes``) in :data:`STACKS`."""
    if entry is None:
        attributes.setdefault("module", _caller_module())
        entry = StackEntry(**attributes)
    elif attributes:
        raise TypeError("register_stack: give an entry or its attributes, not both")
    if entry.table == "" and any(e.table == "" and e.kind != entry.kind for e in STACKS._entries.values()):
        raise ValueError(f"stack {entry.kind!r}: only one entry may have table = '' (the default stack)")
    return STACKS.register(entry, replace=replace)


def _caller_module() -> str:
    import sys
    frame = sys._getframe(2)
    return frame.f_globals.get("__name__", "")


def select_stack(top: Any) -> StackEntry:
    """The stack a scenario file names (``top`` is the :class:`TableReader` of the whole file).

    A stack whose ``selected_by`` tables are given wins first (``[heading]`` / ``[speed]``: the
    composed stack of :mod:`uwsnake.scenarios.compose`). Then a ``[control]`` kind registered with ``table = "control"`` wins when there is no
    ``[guidance]`` table or when its stack ``replaces_guidance``; otherwise a non-empty
    ``[guidance]`` table names the stack by ``guidance.kind``; otherwise the default
    (``table = ""``) stack. Unknown guidance kinds give a one-line error listing the registered
    ones.
    """
    load_components()
    for e in STACKS._entries.values():       # a stack selected by the presence of its own tables
        if any(top.data.get(t) for t in e.selected_by):
            return e
    g_raw = top.data.get("guidance")
    c_raw = top.data.get("control")
    c_kind = c_raw.get("kind") if isinstance(c_raw, Mapping) else None
    c_entry = STACKS.get(c_kind) if isinstance(c_kind, str) else None
    if c_entry is not None and c_entry.table != "control":
        c_entry = None
    if c_entry is not None and (not g_raw or c_entry.replaces_guidance):
        return c_entry
    if not g_raw and c_kind is not None:                 # a [control] kind that names no stack
        import difflib
        from .scenarios.reader import TableReader
        kinds = tuple(sorted(STACKS.kinds(table="control")))
        if not isinstance(c_kind, str) or difflib.get_close_matches(c_kind, kinds, n=1):
            TableReader(c_raw, top.key("control")).choice("kind", kinds)    # a typo: "did you mean"
    if g_raw:
        from .scenarios.reader import TableReader
        gtab = TableReader(g_raw, top.key("guidance"))
        kinds = tuple(sorted(STACKS.kinds(table="guidance")))
        if not gtab.has("kind"):
            raise _scenario_error(f"{gtab.key('kind')}: missing; one of {', '.join(repr(k) for k in kinds)} "
                                  "is required (the registered guidance kinds)")
        return STACKS[gtab.choice("kind", kinds)]
    default = STACKS.kinds(table="")
    if not default:                                       # pragma: no cover - the plain gait is built in
        raise _scenario_error("no default stack is registered")
    return STACKS[default[0]]


# ---------------------------------------------------------------------------------------------
# Composable components: guidance laws and heading / speed layers (docs/composition.md)


@dataclass(frozen=True)
class GuidanceLawEntry:
    """A guidance law that the composed stack can put over any heading layer.

    Its block *publishes* a heading reference: the signal ``heading_output`` (θ_ref, rad) and,
    when the law computes its rate exactly, ``heading_rate_output`` (θ̇_ref, rad/s); a law that
    also sets the speed publishes ``speed_output`` (a forward speed through the water, m/s).
    ``current_input`` names the input through which it reads a current estimate (empty: none).
    The composer wires these ports explicitly to the layers (``ClosedLoop``'s ``connect`` / ``aliases``).

    ``read(ctx, tab) -> spec`` reads the ``[guidance]`` table, ``block(sc, spec) -> block`` builds
    the law, ``metrics(sc, result) -> dict`` and ``figures(sc, result, metrics)`` as for stacks.
    ``derivatives`` is how many time derivatives of θ_ref the law publishes (0 or 1).
    """

    kind: str
    read: Callable[[Any, Any], Any]
    block: Callable[[Any, Any], Any]
    heading_output: str
    heading_rate_output: str = ""
    speed_output: str = ""
    current_input: str = ""
    metrics: Callable[[Any, Any], dict] | None = None
    figures: Callable[[Any, Any, Mapping[str, Any]], list] | None = None
    description: str = ""
    module: str = ""

    @property
    def derivatives(self) -> int:
        return 1 if self.heading_rate_output else 0


@dataclass(frozen=True)
class LayerEntry:
    """A heading layer (consumes θ_ref and ``derivatives`` of its derivatives, sets the joint
    offset φ0) or a speed layer (consumes a speed reference, sets the gait phase λ).

    ``role`` is ``"heading"`` or ``"speed"``. ``read(ctx, tab) -> spec`` reads its table;
    ``models`` are the models its equations are derived on (empty: both), ``model_note`` says why;
    ``partners`` restricts the layer of the other role it can work with (empty: any) and
    ``partner_note`` says why. ``offset`` (heading layers) is how it sets φ0: ``"command"`` (a
    command φ0_cmd that an offset filter shapes), ``"direct"`` (φ0, φ̇0, φ̈0 itself) or
    ``"acceleration"`` (u_φ0 = φ̈0 into the compensators (4.2)). ``phase`` (speed layers) is
    ``"clock"`` (λ = ωt, the gait's frequency) or ``"compensator"`` (λ̈ = u_λ). ``consumes_speed``:
    the speed layer needs a speed reference. ``blocks(sc, model, spec) -> list`` builds the layer's
    own blocks on the composer's signals (docs/composition.md); ``sensors(spec) -> (ε, speed
    measurement)`` sets the sensors of a heading layer that cares (else the CM and v_t,rel).
    """

    kind: str
    role: str
    read: Callable[[Any, Any], Any]
    blocks: Callable[[Any, Any, Any], list] | None = None
    sensors: Callable[[Any], tuple] | None = None
    derivatives: int = 0
    models: tuple[str, ...] = ()
    model_note: str = ""
    partners: tuple[str, ...] = ()
    partner_note: str = ""
    offset: str = ""
    phase: str = ""
    consumes_speed: bool = False
    description: str = ""
    module: str = ""

    def __post_init__(self) -> None:
        if self.role not in ("heading", "speed"):
            raise ValueError(f"layer {self.kind!r}: role = {self.role!r}: must be 'heading' or 'speed'")


#: Registered guidance laws of the composed stack, keyed by ``[guidance] kind``.
GUIDANCE_LAWS = Registry("guidance law")
#: Registered heading and speed layers, keyed by ``"<role>:<kind>"`` (see :func:`register_layer`).
LAYERS = Registry("layer")


def register_guidance_law(entry: GuidanceLawEntry | None = None, *, replace: bool = False,
                          **attributes: Any) -> GuidanceLawEntry:
    """Register a :class:`GuidanceLawEntry` in :data:`GUIDANCE_LAWS`."""
    if entry is None:
        attributes.setdefault("module", _caller_module())
        entry = GuidanceLawEntry(**attributes)
    return GUIDANCE_LAWS.register(entry, replace=replace)


class _Keyed:
    def __init__(self, entry: LayerEntry) -> None:
        self.kind, self.entry, self.module = f"{entry.role}:{entry.kind}", entry, entry.module


def register_layer(entry: LayerEntry | None = None, *, replace: bool = False, **attributes: Any) -> LayerEntry:
    """Register a :class:`LayerEntry` in :data:`LAYERS` under ``"<role>:<kind>"``."""
    if entry is None:
        attributes.setdefault("module", _caller_module())
        entry = LayerEntry(**attributes)
    LAYERS.register(_Keyed(entry), replace=replace)
    return entry


def layer_kinds(role: str) -> tuple[str, ...]:
    """The registered layer kinds of ``role`` ("heading" or "speed")."""
    return tuple(k.split(":", 1)[1] for k in LAYERS.kinds() if k.startswith(role + ":"))


def layer(role: str, kind: str) -> LayerEntry:
    """The registered layer ``kind`` of ``role``."""
    return LAYERS[f"{role}:{kind}"].entry


# ---------------------------------------------------------------------------------------------
# Models


@dataclass(frozen=True)
class ModelEntry:
    """One registered robot model.

    Attributes
    ----------
    kind : str
        ``model = "<kind>"`` in a scenario file.
    cls : type
        The model class.
    build : callable
        ``build(sc) -> model block`` from a :class:`~uwsnake.scenarios.run.RunScenario`.
    revolute : bool
        Joint angles in rad (revolute joints) or joint coordinates in m (prismatic joints);
        decides the unit of ``gait.amplitude`` and ``gait.offset`` and whether ``*_deg`` keys apply.
    amplitude : callable
        ``amplitude(max_link_angle, phase_shift, robot) -> α``: the gait amplitude (model units)
        that gives a maximum link angle (rad) — (2.37) or (2.43).
    forward_speed_signal : str
        The logged forward speed through the water as the model defines it (the crab angle (3.15)
        needs it).
    fluid_switches : bool
        Whether the ``[fluid]`` switches apply.
    label : str
        The model's name in messages ("control-oriented").
    """

    kind: str
    cls: type
    build: Callable[[Any], Any]
    revolute: bool
    amplitude: Callable[[float, float, Any], float]
    forward_speed_signal: str
    fluid_switches: bool = False
    label: str = ""
    description: str = ""
    module: str = ""


#: Registered robot models, keyed by kind.
MODELS = Registry("model")


def register_model(entry: ModelEntry | None = None, *, replace: bool = False, **attributes: Any) -> ModelEntry:
    """Register a :class:`ModelEntry` (given, or built from keyword ``attributes``) in :data:`MODELS`."""
    if entry is None:
        attributes.setdefault("module", _caller_module())
        entry = ModelEntry(**attributes)
    return MODELS.register(entry, replace=replace)


# ---------------------------------------------------------------------------------------------
# Parameter dataclasses: fields with units and bounds, one generic reader

_PARAM = "uwsnake"
_ANGLE_UNITS = {"rad": "deg", "rad/s": "deg_s"}


@dataclass(frozen=True)
class Param:
    """Metadata of one parameter field (see :func:`param`)."""

    unit: str = ""
    doc: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    integer: bool = False
    choices: tuple[str, ...] | None = None
    length: int | None = None
    boolean: bool = False
    read: Callable[[Any, str, Any], Any] | None = None
    dump: Callable[[Any], Any] | None = None

    @property
    def angle(self) -> bool:
        return self.unit in _ANGLE_UNITS

    def allowed(self) -> str:
        """What the field accepts, in the words of the reader's messages."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.boolean:
            return "true or false"
        if self.length is not None:
            return f"a list of {self.length} finite numbers"
        from .scenarios.reader import TableReader
        return TableReader._allowed_num(self.gt, self.ge, self.lt, self.integer)

    def ok(self, v: Any) -> bool:
        if self.choices is not None:
            return v in self.choices
        if self.boolean:
            return isinstance(v, bool)
        if self.length is not None:
            return (isinstance(v, (tuple, list)) and len(v) == self.length
                    and all(_finite_number(a) for a in v))
        if not _finite_number(v) or (self.integer and not float(v).is_integer()):
            return False
        return ((self.gt is None or v > self.gt) and (self.ge is None or v >= self.ge)
                and (self.lt is None or v < self.lt))

    def from_table(self, tab: Any, key: str, default: Any) -> Any:
        """Read the field ``key`` from the :class:`TableReader` ``tab`` (``MISSING``: required)."""
        d = () if default is MISSING else (default,)
        if self.read is not None:
            return self.read(tab, key, *d)
        keys = (key, f"{key}_{_ANGLE_UNITS[self.unit]}") if self.angle else (key,)
        if not any(tab.has(k) for k in keys):
            if default is MISSING and (self.boolean or self.choices is not None):
                from .scenarios.reader import ScenarioError
                raise ScenarioError(f"{tab.key(key)}: missing; {self.allowed()} is required")
            if default is None:                     # optional and not given
                tab.known.extend(keys)
                return None
        if self.choices is not None:
            return tab.choice(key, self.choices, *d)
        if self.boolean:
            return tab.boolean(key, *d)
        if self.length is not None:
            return tuple(tab.vector(key, self.length, *d))
        bounds = {b: getattr(self, b) for b in ("gt", "ge", "lt") if getattr(self, b) is not None}
        if self.angle:
            return tab.angle(key, *d, unit=_ANGLE_UNITS[self.unit], **bounds)
        return tab.number(key, *d, integer=self.integer, **bounds)


def _finite_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def param(default: Any = MISSING, *, unit: str = "", doc: str = "", gt: float | None = None,
          ge: float | None = None, lt: float | None = None, integer: bool = False,
          choices: Sequence[str] | None = None, length: int | None = None, boolean: bool = False,
          read: Callable[..., Any] | None = None, dump: Callable[[Any], Any] | None = None) -> Any:
    """A dataclass field of an :class:`AbstractParameters` class, with its unit and bounds.

    Parameters
    ----------
    default
        The default value (omit: the key is required; ``None``: optional).
    unit : str
        SI unit ("m", "m/s", "1/s", …). ``"rad"`` and ``"rad/s"`` make the field an angle or an
        angular rate: the scenario may give it in degrees under ``<key>_deg`` / ``<key>_deg_s``
        (converted once, when read); bounds are in radians.
    doc : str
        What the parameter is (thesis symbol, equation).
    gt, ge, lt : float, optional
        Bounds (strictly greater, greater or equal, strictly less).
    integer : bool
        Must be an integer.
    choices : sequence of str, optional
        The allowed strings.
    length : int, optional
        A vector of this many finite numbers (stored as a tuple).
    boolean : bool
        A ``true`` / ``false`` switch.
    read : callable, optional
        ``read(table_reader, key[, default]) -> value`` for a composite value (a nested table such
        as a path); its bounds are its own business.
    dump : callable, optional
        ``dump(value) -> JSON-able`` for :meth:`AbstractParameters.config` (with ``read``).
    """
    meta = Param(unit=unit, doc=doc, gt=gt, ge=ge, lt=lt, integer=integer,
                 choices=None if choices is None else tuple(choices), length=length, boolean=boolean,
                 read=read, dump=dump)
    if isinstance(default, (list, dict, set)):
        raise TypeError("param: use a tuple (or an immutable value) as the default")
    return field(default=default, metadata={_PARAM: meta})


def _params(cls_or_obj: Any) -> list[tuple[dataclasses.Field, Param]]:
    return [(f, f.metadata[_PARAM]) for f in fields(cls_or_obj) if _PARAM in f.metadata]


class AbstractParameters:
    """Base class of the frozen parameter dataclasses read from scenario tables.

    Subclasses are ``@dataclass(frozen=True, kw_only=True)`` with fields made by :func:`param`,
    optionally a class attribute ``kind`` (the table's ``kind`` value, written back by
    :meth:`config`) and a class method ``check(values, key)`` for conditions that involve several
    fields (raise ``ValueError`` naming ``key(field)``). Building an instance validates every field
    against its metadata (``ValueError`` naming the parameter, the value and the allowed range).
    """

    kind: str = ""

    def __post_init__(self) -> None:
        for f, p in _params(self):
            v = getattr(self, f.name)
            if p.read is not None or (v is None and f.default is None):
                continue
            if isinstance(v, float) and math.isinf(v) and v == f.default:
                continue                            # an infinite default: "no limit" (phi0_limit)
            if not p.ok(v):
                unit = f" ({p.unit})" if p.unit else ""
                raise ValueError(f"{f.name} = {v!r}: must be {p.allowed()}{unit}")
            if p.length is not None:
                object.__setattr__(self, f.name, tuple(float(a) for a in v))
            elif not (p.choices is not None or p.boolean):
                object.__setattr__(self, f.name, int(v) if p.integer else float(v))
        type(self).check(self.__dict__, str)

    @classmethod
    def check(cls, values: Mapping[str, Any], key: Callable[[str], str]) -> None:
        """Conditions between fields (none by default); ``key(name)`` is how a message names a field."""

    def config(self) -> dict[str, Any]:
        """The resolved parameters (SI, JSON-able) for ``summary.json``: ``kind`` first, then the fields."""
        out: dict[str, Any] = {"kind": self.kind} if self.kind else {}
        for f in fields(self):
            v = getattr(self, f.name)
            p = f.metadata.get(_PARAM)
            if p is not None and p.dump is not None:
                v = p.dump(v)
            elif isinstance(v, tuple):
                v = list(v)
            elif isinstance(v, float) and math.isinf(v):
                v = None
            out[f.name] = v
        return out


def read_parameters(cls: type, tab: Any, **given: Any) -> Any:
    """Read the :class:`AbstractParameters` subclass ``cls`` from the scenario table ``tab``.

    Each field of ``cls`` made by :func:`param` is read under its name with its bounds (angles
    also in degrees), fields not made by :func:`param` come from ``given``; then ``cls.check``
    runs with the table's key names, and unknown keys of the table are rejected. Every error is a
    one-line :class:`~uwsnake.scenarios.reader.ScenarioError`.
    """
    from .scenarios.reader import ScenarioError
    if cls.kind:
        tab.choice("kind", (cls.kind,), cls.kind)
    values: dict[str, Any] = {}
    for f, p in _params(cls):
        if f.name in given:
            continue
        values[f.name] = p.from_table(tab, f.name, f.default)
    values.update(given)
    try:
        cls.check(values, tab.key)                  # its messages name the keys with the table's path
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        obj = cls(**values)
    except ScenarioError:
        raise
    except ValueError as exc:                       # "<field> = …": prefix the table's path
        raise ScenarioError(f"{tab.path}.{exc}" if tab.path else str(exc)) from None
    tab.finish()
    return obj


def parameter_table(cls: type) -> list[dict[str, Any]]:
    """One row per scenario key of ``cls``: ``key``, ``unit``, ``default`` (``"required"``),
    ``allowed``, ``doc`` — for documentation and ``--help`` listings."""
    rows = []
    for f, p in _params(cls):
        default = "required" if f.default is MISSING else f.default
        rows.append({"key": f.name + (f" (or {f.name}_{_ANGLE_UNITS[p.unit]})" if p.angle else ""),
                     "unit": p.unit, "default": default,
                     "allowed": "see doc" if p.read is not None else p.allowed(), "doc": p.doc})
    return rows


# ---------------------------------------------------------------------------------------------
# Component kinds: joint controllers, paths, sensors, observers, current fields


@dataclass(frozen=True)
class ComponentEntry:
    """One registered kind of a component family (:data:`JOINT_CONTROLLERS`, :data:`PATHS`,
    :data:`SENSORS`, :data:`OBSERVERS`, :data:`CURRENTS`).

    Attributes
    ----------
    kind : str
        The value a scenario file gives (``joint_control.kind = "pd"``, ``path = { kind = "circle" }``).
    role : str
        Which choice of the family the kind answers, when a family has several (sensors:
        ``"speed_measurement"`` of the ideal sensors, ``"hardware_speed"`` and
        ``"velocity_estimator"`` of the sampled sensors); empty otherwise. The registry key is then
        ``"<role>:<kind>"``.
    build : callable, optional
        What the family builds from the kind: a block ``build(sc, model)`` (joint controllers), a
        block ``build(sc)`` (observers), the class (currents).
    read : callable, optional
        ``read(table_reader) -> value`` for kinds read from their own table (paths, currents).
    parameters : type, optional
        The kind's :class:`AbstractParameters` dataclass, when it has one.
    code : int
        The index a compiled kernel branches on, for kinds that are kernel modes (-1: none).
    note : str
        Why a stack may not offer the kind (joint controllers), appended to the error.
    options : mapping
        Family-specific facts (joint controllers: ``stiff``, ``feedforward``).
    """

    kind: str
    role: str = ""
    build: Callable[..., Any] | None = None
    read: Callable[..., Any] | None = None
    parameters: type | None = None
    code: int = -1
    note: str = ""
    options: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""
    module: str = ""

    @property
    def registry_key(self) -> str:
        return f"{self.role}:{self.kind}" if self.role else self.kind


#: ``joint_control.kind``: the joint controllers, ``build(sc, model) -> block``.
JOINT_CONTROLLERS = Registry("joint controller")
#: ``path = { kind = … }`` of the path-following guidance (Chapter 4), ``read(tab) -> path``.
PATHS = Registry("path")
#: Sensor kinds, keyed ``"<role>:<kind>"``: the speed measurement of the ideal sensors, the speed and
#: the velocity estimator of the sampled (hardware-like) sensors.
SENSORS = Registry("sensor")
#: ``observer.kind``: current estimates, ``build(sc) -> block``.
OBSERVERS = Registry("observer")
#: ``current.kind``: current fields, ``build`` is the class and ``read(tab)`` its reader.
CURRENTS = Registry("current")
#: ``offset_filter.kind`` of the Chapter 3 orientation controller: how φ0 of (3.11) is shaped,
#: ``parameters`` its dataclass, ``build(spec) -> block``.
OFFSET_FILTERS = Registry("offset filter")


def register_component(registry: Registry, entry: ComponentEntry | None = None, *, replace: bool = False,
                       **attributes: Any) -> ComponentEntry:
    """Register a :class:`ComponentEntry` (given, or built from keyword ``attributes``) in ``registry``."""
    if entry is None:
        attributes.setdefault("module", _caller_module())
        entry = ComponentEntry(**attributes)
    elif attributes:
        raise TypeError("register_component: give an entry or its attributes, not both")
    return registry.register(entry, replace=replace)


def component_kinds(registry: Registry, role: str = "") -> tuple[str, ...]:
    """The registered kinds of ``registry`` (of ``role``), in registration order."""
    return tuple(e.kind for e in registry.values() if getattr(e, "role", "") == role)


def component(registry: Registry, kind: str, role: str = "") -> ComponentEntry:
    """The entry of ``kind`` (of ``role``)."""
    return registry[f"{role}:{kind}" if role else kind]


def choose_component(registry: Registry, tab: Any, key: str = "kind", default: Any = MISSING, *,
                     role: str = "") -> ComponentEntry:
    """Read ``key`` of the :class:`TableReader` ``tab`` as a kind of ``registry`` and return its entry.

    An unregistered value is a one-line :class:`ScenarioError` naming the key, the value and the
    registered kinds (with a "did you mean" hint).
    """
    kinds = component_kinds(registry, role)
    kind = tab.choice(key, kinds) if default is MISSING else tab.choice(key, kinds, default)
    return component(registry, kind, role)
