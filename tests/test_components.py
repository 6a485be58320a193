"""Registered component kinds (issue 11, "Registry coverage"; docs/registry.md).

Joint controllers, path kinds, sensor kinds, observers and current fields are entries of the
registries of :mod:`uwsnake.registry`; the scenario reader picks them by lookup. Every registered
kind must be reachable from a scenario file (the loaded scenario carries it and the built loop
contains the block its entry builds), and an unknown kind is a one-line error naming every
registered kind. No simulation runs here: loading and building a loop compile nothing.
"""

from __future__ import annotations

import copy

import pytest

from uwsnake.registry import (CURRENTS, JOINT_CONTROLLERS, OBSERVERS, OFFSET_FILTERS, PATHS, SENSORS, component,
                              component_kinds, register_component)
from uwsnake.scenarios import ScenarioError, load_scenario_data
from uwsnake.scenarios.run import RunScenario, build_loop

#: A minimal table per built-in path kind (a newly registered kind must add its example here).
PATH_EXAMPLES = {
    "line": {"kind": "line", "point": [0.0, 1.0], "direction_deg": 10.0},
    "circle": {"kind": "circle", "centre": [4.0, 0.0], "radius": 3.0},
    "sinusoid": {"kind": "sinusoid", "amplitude": 0.5, "wavelength": 6.0},
    "implicit": {"kind": "implicit", "h": "p_y - 0.1*p_x"},
}
#: A minimal [current] table per built-in current kind.
CURRENT_EXAMPLES = {
    "constant": {"kind": "constant", "velocity": [0.01, 0.02]},
    "tidal": {"kind": "tidal", "velocity": [0.01, 0.0], "amplitude": [0.01, 0.0], "period": 60.0},
    "shear": {"kind": "shear", "velocity": [0.01, 0.0], "gradient": [[0.0, 0.001], [0.0, 0.0]]},
    "vortex": {"kind": "vortex", "velocity": [0.0, 0.0], "circulation": 0.01},
}


def _data(name):
    return copy.deepcopy(load_scenario_data(name)[1])


def _load(data, name="t"):
    return RunScenario.from_dict(data, name=name)


def _block_types(sc):
    return {type(b) for b in build_loop(sc).blocks}


def _model(sc):
    from uwsnake.registry import MODELS
    return MODELS[sc.model].build(sc)


# ---------------------------------------------------------------------------------------------
# every registered kind is reachable from a scenario file

def _with_joint(kind):
    d = _data("vhc-straight-line")
    d.setdefault("joint_control", {})["kind"] = kind
    d.pop("solver", None)                      # the solver default follows the joint controller
    return d


@pytest.mark.parametrize("kind", component_kinds(JOINT_CONTROLLERS))
def test_every_joint_controller_is_reachable(kind):
    sc = _load(_with_joint(kind))
    entry = JOINT_CONTROLLERS[kind]
    assert sc.joint_kind == kind
    assert type(entry.build(sc, _model(sc))) in _block_types(sc)
    # the entry's facts drive the loader: feed-forward gains of (4.3) and the stiff-solver default
    assert (sc.feedforward_gains != (0.0, 0.0)) == bool(entry.options.get("feedforward"))
    assert (sc.solver.method == "BDF") == bool(entry.options.get("stiff"))


@pytest.mark.parametrize("kind", component_kinds(PATHS))
def test_every_path_kind_is_reachable(kind):
    assert kind in PATH_EXAMPLES, f"path kind {kind!r}: add a minimal table to PATH_EXAMPLES"
    d = _data("vhc-circle")
    d["guidance"]["path"] = PATH_EXAMPLES[kind]
    sc = _load(d)
    assert isinstance(sc.guidance.path, PATHS[kind].build)
    assert sc.guidance.path.describe()["kind"] == kind
    assert sc.guidance.config()["path"]["kind"] == kind


#: role -> (scenario, table, key): the ideal sensors of an ideal loop, the sampled ones of a hardware-like loop
_SENSOR_KEYS = {"speed_measurement": ("ilos-complex-lateral", "control", "speed_measurement"),
                "velocity_estimator": ("ilos-experiment-lateral", "hardware", "velocity_estimator"),
                "hardware_speed": ("ilos-experiment-lateral", "hardware", "speed")}


@pytest.mark.parametrize("role,kind", [(r, k) for r in _SENSOR_KEYS for k in component_kinds(SENSORS, r)])
def test_every_sensor_kind_is_reachable(role, kind):
    base, table, key = _SENSOR_KEYS[role]
    d = _data(base)
    d[table][key] = kind
    sc = _load(d)
    loop = build_loop(sc)
    if role == "speed_measurement":
        assert sc.control.speed_measurement == kind
    else:
        assert getattr(sc.hardware, key if role != "hardware_speed" else "speed") == kind
    # the kind reaches the sensor block (whose kernel branches on the entry's code)
    blocks = list(loop.blocks)
    attr = {"speed_measurement": "speed", "velocity_estimator": "velocity", "hardware_speed": "speed"}[role]
    owner = "IdealSensors" if role == "speed_measurement" else "SampledSensors"
    assert any(type(b).__name__ == owner and getattr(b, attr) == kind for b in blocks)
    assert component(SENSORS, kind, role).code >= 0


@pytest.mark.parametrize("kind", component_kinds(OBSERVERS))
def test_every_observer_kind_is_reachable(kind):
    d = _data("vhc-circle")
    d.setdefault("observer", {})["kind"] = kind
    sc = _load(d)
    assert sc.observer.kind == kind
    assert sc.config()["observer"]["kind"] == kind
    assert type(OBSERVERS[kind].build(sc)) in _block_types(sc)


@pytest.mark.parametrize("kind", component_kinds(CURRENTS))
def test_every_current_kind_is_reachable(kind):
    assert kind in CURRENT_EXAMPLES, f"current kind {kind!r}: add a minimal table to CURRENT_EXAMPLES"
    d = _data("vhc-circle")
    d["current"] = CURRENT_EXAMPLES[kind]
    sc = _load(d)
    field = sc.current_field if sc.current_field is not None else None
    if kind == "constant":
        assert field is None and sc.current == (0.01, 0.02)
    else:
        assert type(field) is CURRENTS[kind].build and field.kind == kind
        assert field.packed()[0] == CURRENTS[kind].code


@pytest.mark.parametrize("base", ["ilos-complex-lateral", "ilos-straight-line"])
@pytest.mark.parametrize("kind", component_kinds(OFFSET_FILTERS))
def test_every_offset_filter_kind_is_reachable_on_either_model(base, kind):
    """``control.offset_filter.kind`` picks the entry of OFFSET_FILTERS; its parameter dataclass
    reads the table (with the model's defaults) and its block shapes φ0 in the built loop."""
    d = _data(base)
    d["control"]["offset_filter"] = {"kind": kind}
    sc = _load(d)
    entry = OFFSET_FILTERS[kind]
    assert sc.control.offset_filter == kind and type(sc.control.offset) is entry.parameters
    block = entry.build(sc.control.offset)
    assert type(block) in _block_types(sc) and block.name == "offset_filter"
    assert sc.control.config()["offset_filter"] == kind


def test_orientation_control_is_a_parameter_dataclass_with_the_model_defaults():
    """[control] kind = "model_based_orientation" goes through read_parameters: robot and model
    defaults fill the fields not given, the low-pass limit is an angle on the complex model and a
    length on the control-oriented one, and every bad key is one line naming it."""
    from uwsnake.scenarios.guidance import OrientationControlSpec, epsilon_3_3
    cx = _load(_data("ilos-complex-lateral"))
    co = _load(_data("ilos-straight-line"))
    assert isinstance(cx.control, OrientationControlSpec) and isinstance(co.control, OrientationControlSpec)
    assert cx.control.epsilon == 0.0 and co.control.epsilon == pytest.approx(epsilon_3_3(co.robot))
    assert co.control.lambda_1 == co.robot.lambda_1 and co.control.lambda_2 == co.robot.lambda_2
    assert (cx.control.speed_measurement, co.control.speed_measurement) == ("relative_speed", "v_t_rel")
    d = _data("ilos-complex-lateral")
    d["control"]["offset_filter"] = {"kind": "low_pass", "limit_deg": 10.0}
    assert _load(d).control.offset_limit == pytest.approx(0.17453292519943295)
    for base, edit, pattern in [
        ("ilos-complex-lateral", {"k_thet": 1.0}, r"^control\.k_thet: unknown key.*did you mean 'control\.k_theta'"),
        ("ilos-complex-lateral", {"k_theta": 0.0}, r"^control\.k_theta = 0(\.0)?: must be a finite number > 0"),
        ("ilos-complex-lateral", {"offset_filter": {"kind": "reference", "cutoff_hz": 1.0}},
         r"^control\.offset_filter\.cutoff_hz: unknown key"),
        ("ilos-straight-line", {"offset_filter": {"kind": "low_pass", "limit_deg": 5.0}},
         r"^control\.offset_filter\.limit_deg: the control-oriented model's offset is a length"),
        ("ilos-complex-lateral", {"reference_filter": {"zeta": -1.0}}, r"^control\.reference_filter\.zeta = -1"),
    ]:
        d = _data(base)
        d["control"].update(edit)
        with pytest.raises(ScenarioError, match=pattern) as err:
            _load(d)
        assert "\n" not in str(err.value)


# ---------------------------------------------------------------------------------------------
# unknown kinds: one line naming the key and every registered kind

def _set(path, value):
    def edit(d):
        t = d
        for k in path[:-1]:
            t = t.setdefault(k, {})
        t[path[-1]] = value
        return d
    return edit


@pytest.mark.parametrize("base,path,registry,role", [
    ("vhc-straight-line", ("joint_control", "kind"), JOINT_CONTROLLERS, ""),
    ("vhc-circle", ("guidance", "path", "kind"), PATHS, ""),
    ("ilos-complex-lateral", ("control", "speed_measurement"), SENSORS, "speed_measurement"),
    ("ilos-experiment-lateral", ("hardware", "velocity_estimator"), SENSORS, "velocity_estimator"),
    ("ilos-experiment-lateral", ("hardware", "speed"), SENSORS, "hardware_speed"),
    ("vhc-circle", ("observer", "kind"), OBSERVERS, ""),
    ("vhc-circle", ("current", "kind"), CURRENTS, ""),
    ("ilos-complex-lateral", ("control", "offset_filter", "kind"), OFFSET_FILTERS, ""),
])
def test_unknown_kind_names_the_allowed_ones(base, path, registry, role):
    d = _set(path, "no_such_kind")(_data(base))
    with pytest.raises(ScenarioError) as err:
        _load(d)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"{'.'.join(path)} = 'no_such_kind': must be one of ")
    kinds = component_kinds(registry, role)
    assert len(kinds) >= 2 and all(repr(k) in msg for k in kinds)


# ---------------------------------------------------------------------------------------------
# the observer table: kind, and the older enabled switch

def test_observer_enabled_false_is_the_known_current_and_contradictions_are_rejected():
    d = _data("vhc-circle")
    d.setdefault("observer", {})["enabled"] = False
    sc = _load(d)
    assert sc.observer.kind == "known_current" and sc.observer.enabled is False
    d["observer"]["kind"] = "current_observer"
    with pytest.raises(ScenarioError, match=r"^observer\.enabled = false: contradicts observer\.kind = "
                                            r"'current_observer'"):
        _load(d)


def test_a_registered_observer_kind_is_reachable_without_touching_the_loader():
    """A new kind is one register_component call: the reader lists it and the stacks build it."""
    from uwsnake.observers import KnownCurrent

    class ToyEstimate(KnownCurrent):
        pass

    register_component(OBSERVERS, kind="toy_estimate", build=lambda sc: ToyEstimate(sc.current))
    try:
        d = _data("vhc-circle")
        d.setdefault("observer", {})["kind"] = "toy_estimate"
        sc = _load(d)
        assert ToyEstimate in _block_types(sc)
        d["observer"]["kind"] = "toy_estimat"
        with pytest.raises(ScenarioError, match=r"did you mean 'toy_estimate'"):
            _load(d)
    finally:
        OBSERVERS.unregister("toy_estimate")
    assert "toy_estimate" not in component_kinds(OBSERVERS)
