"""The component registry (issue 11, item 4; DESIGN.md §3 "Components register themselves").

A stack is chosen by the kind a scenario names, through :data:`uwsnake.registry.STACKS`; a new
guidance law is one module plus one scenario file. The worked example is proportional LOS
(:mod:`uwsnake.guidance.los`, ``los-straight-line``), checked here against the closed form of its
steady cross-track error in a current, and against integral LOS, which removes that error.
"""

from __future__ import annotations

import json
import math
from dataclasses import FrozenInstanceError, dataclass

import numpy as np
import pytest

from uwsnake import models, registry
from uwsnake.cli import main
from uwsnake.guidance.ilos import IntegralLOSGuidance, ilos_equilibrium
from uwsnake.guidance.los import (ProportionalLOSGuidance, ProportionalLOSParameters, los_equilibrium,
                                  los_outputs)
from uwsnake.guidance.paths import StraightLine, straight_line_path_frame
from uwsnake.registry import (MODELS, STACKS, AbstractParameters, param, parameter_table, read_parameters,
                              register_stack)
from uwsnake.runner import simulate_scenario
from uwsnake.scenarios import ScenarioError, load_scenario_data
from uwsnake.scenarios.guidance import (ILOSSpec, describe_straight_line, read_straight_line,
                                        register_orientation_guidance)
from uwsnake.scenarios.reader import TableReader
from uwsnake.scenarios.run import RunScenario, build_loop
from uwsnake.sim.kernel import Kernel, KernelBlock, njit


def _scenario(name, *sets):
    _, data = load_scenario_data(name, list(sets))
    return RunScenario.from_dict(data, name=name)


# ---------------------------------------------------------------------------------------------
# What dispatches through the registry

BUILTIN_STACKS = {"none", "integral_los", "proportional_los", "path_following", "vhc", "set_based",
                  "adaptive_backstepping"}


def test_builtin_stacks_and_models_are_registered():
    assert BUILTIN_STACKS <= set(STACKS.kinds())
    assert set(STACKS.kinds(table="guidance")) >= {"integral_los", "proportional_los", "path_following", "set_based"}
    assert set(STACKS.kinds(table="control")) >= {"vhc", "adaptive_backstepping"}
    assert STACKS.kinds(table="") == ("none",)
    assert set(MODELS.kinds()) == set(models.MODELS)
    for kind, cls in models.MODELS.items():
        assert MODELS[kind].cls is cls
    for entry in STACKS.values():
        assert callable(entry.read) and callable(entry.blocks)


@pytest.mark.parametrize("name, kind, flags", [
    ("showcase", "none", (False, False, False, False)),
    ("ilos-straight-line", "integral_los", (False, False, False, False)),
    ("los-straight-line", "proportional_los", (False, False, False, False)),
    ("vhc-circle", "path_following", (False, True, False, True)),
    ("heading-experiment", "vhc", (False, True, False, False)),
    ("obstacle-left", "set_based", (False, False, True, False)),
    ("adaptive-delta40", "adaptive_backstepping", (True, False, False, False)),
])
def test_scenarios_name_their_stack_and_the_flags_derive_from_it(name, kind, flags):
    sc = _scenario(name)
    assert sc.stack == kind and sc.stack_entry is STACKS[kind]
    assert (sc.adaptive, sc.vhc, sc.set_based, sc.path_following) == flags


def test_unknown_guidance_kind_is_one_line_listing_the_registered_kinds():
    with pytest.raises(ScenarioError) as exc:
        _scenario("ilos-straight-line", 'guidance.kind="pure_pursuit"')
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("guidance.kind = 'pure_pursuit': must be one of ")
    for kind in STACKS.kinds(table="guidance"):
        assert repr(kind) in msg


def test_missing_guidance_kind_lists_the_registered_kinds():
    with pytest.raises(ScenarioError, match=r"^guidance\.kind: missing; one of 'integral_los', .*'proportional_los'"):
        _scenario("showcase", "guidance.lookahead=1")


def test_unknown_kind_from_the_command_line(capsys):
    assert main(["run", "los-straight-line", "--set", 'guidance.kind="proportional_las"', "--set", "duration=1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean 'proportional_los'" in err


@pytest.mark.parametrize("name, sets, match", [
    ("showcase", ["control.k_theta=1"], r"^control: not used with a plain gait \(give \[guidance\] kind = one of "),
    ("ilos-straight-line", ["observer.gain=1"],
     r"^observer: not used with guidance\.kind = 'integral_los' \(the current observer belongs to .*'path_following'"),
    ("adaptive-delta40", ["guidance={kind='integral_los'}"],
     r"^guidance: not used with control\.kind = 'adaptive_backstepping' \(the adaptive stack has its own"),
    ("los-straight-line", ["gait.offset=0.01"], r"^gait\.offset / gait\.offset_schedule: with \[guidance\] the "
                                                r"orientation controller sets the joint offset; remove them$"),
    ("los-straight-line", ["joint_control.kind='pd'"], r"^joint_control\.kind = 'pd': the PD body-shape controller"),
    ("adaptive-delta40", ["model='complex'"], r"^control\.kind = 'adaptive_backstepping': the Chapter 5 controllers"),
])
def test_generic_stack_checks_are_one_line(name, sets, match):
    with pytest.raises(ScenarioError, match=match) as exc:
        _scenario(name, *sets)
    assert "\n" not in str(exc.value)


def test_registering_a_kind_twice_is_an_error():
    entry = STACKS["integral_los"]
    with pytest.raises(ValueError, match="already registered"):
        register_stack(kind="integral_los", table="guidance", read=entry.read, blocks=entry.blocks)
    assert STACKS["integral_los"] is entry
    with pytest.raises(KeyError, match="'no_such_kind' is not registered"):
        STACKS["no_such_kind"]


# ---------------------------------------------------------------------------------------------
# Parameter dataclasses: fields with units and bounds, one generic reader


@pytest.mark.parametrize("table, match", [
    ({"kind": "proportional_los"}, r"^guidance\.lookahead: missing; a finite number > 0 is required$"),
    ({"lookahead": 0}, r"^guidance\.lookahead = 0: must be a finite number > 0$"),
    ({"lookahead": "far"}, r"^guidance\.lookahead = 'far': must be a finite number > 0$"),
    ({"lookahead": 1, "lookahed": 2}, r"^guidance\.lookahed: unknown key; did you mean 'guidance\.lookahead'\?"),
    ({"lookahead": 1, "integral_gain": 0.02}, r"^guidance\.integral_gain: unknown key"),
    ({"lookahead": 1, "path": {"kind": "circle"}}, r"^guidance\.path\.kind = 'circle': must be one of 'line'"),
    ({"lookahead": 1, "path": {"direction": 1, "direction_deg": 5}}, r"give one of them, not both"),
    ({"kind": "integral_los", "lookahead": 1}, r"^guidance\.kind = 'integral_los': must be one of 'proportional_los'"),
])
def test_generic_reader_errors_name_key_value_and_what_is_allowed(table, match):
    with pytest.raises(ScenarioError, match=match) as exc:
        read_parameters(ProportionalLOSParameters, TableReader(table, "guidance"))
    assert "\n" not in str(exc.value)


def test_generic_reader_converts_degrees_once_and_keeps_si_inside():
    spec = read_parameters(ProportionalLOSParameters, TableReader(
        {"kind": "proportional_los", "lookahead": 2.5,
         "path": {"kind": "line", "point": [1, 2], "direction_deg": 90}}, "guidance"))
    assert spec.lookahead == 2.5 and spec.path == StraightLine((1.0, 2.0), math.pi / 2)
    assert spec.config() == {"kind": "proportional_los", "path": {"kind": "line", "point": [1.0, 2.0],
                                                                  "direction": math.pi / 2}, "lookahead": 2.5}
    with pytest.raises(FrozenInstanceError):
        spec.lookahead = 1.0


def test_cross_field_check_names_both_keys():
    tab = TableReader({"kind": "integral_los", "lookahead": 1, "integral_gain": 0.02, "v_min": 0.2, "v_max": 0.1},
                      "guidance")
    with pytest.raises(ScenarioError, match=r"^guidance\.v_max = 0\.1: must be >= guidance\.v_min = 0\.2$"):
        read_parameters(ILOSSpec, tab)


def test_parameters_validate_when_built_from_python():
    with pytest.raises(ValueError, match=r"^lookahead = -1: must be a finite number > 0 \(m\)$"):
        ProportionalLOSParameters(lookahead=-1)
    with pytest.raises(ValueError, match=r"^v_max = 0\.1: must be >= v_min = 0\.2$"):
        ILOSSpec(lookahead=1.0, integral_gain=0.02, v_min=0.2, v_max=0.1)
    spec = ILOSSpec(lookahead=0.9, integral_gain=0.02)
    assert spec.point == (0.0, 0.0) and spec.direction == 0.0 and spec.v_min is None


def test_ilos_spec_resolves_as_before():
    sc = _scenario("ilos-straight-line")
    assert sc.config()["guidance"] == {"kind": "integral_los", "path": {"kind": "line", "point": [0.0, 0.0],
                                                                        "direction": 0.0},
                                       "lookahead": 0.9, "integral_gain": 0.02, "v_min": None, "v_max": None,
                                       "v_c_max": None}


def test_parameter_table_documents_units_and_bounds():
    rows = {r["key"]: r for r in parameter_table(ILOSSpec)}
    assert rows["lookahead"]["unit"] == "m" and rows["lookahead"]["default"] == "required"
    assert rows["lookahead"]["allowed"] == "a finite number > 0"
    assert rows["v_c_max"]["allowed"] == "a finite number >= 0" and rows["v_c_max"]["default"] is None


@dataclass(frozen=True, kw_only=True)
class _Angles(AbstractParameters):
    heading: float = param(0.0, unit="rad", ge=-math.pi, lt=math.pi, doc="a heading")
    rate: float = param(0.0, unit="rad/s", doc="a turn rate")
    mode: str = param("fast", choices=("fast", "slow"))
    on: bool = param(True, boolean=True)
    offset: tuple[float, float] | None = param(None, unit="m", length=2)
    count: int = param(3, integer=True, ge=1)


def test_units_drive_the_reader():
    spec = read_parameters(_Angles, TableReader({"heading_deg": 90, "rate_deg_s": 180, "offset": [1, 2]}, "x"))
    assert spec.heading == pytest.approx(math.pi / 2) and spec.rate == pytest.approx(math.pi)
    assert spec.offset == (1.0, 2.0) and spec.mode == "fast" and spec.on is True and spec.count == 3
    assert read_parameters(_Angles, TableReader({}, "x")).offset is None
    for table, match in (({"heading_deg": 200}, r"^x\.heading_deg = 200: must be a finite number >= -180 and < 180 "
                                                 r"\(degrees\)$"),
                         ({"mode": "medium"}, r"^x\.mode = 'medium': must be one of 'fast', 'slow'"),
                         ({"on": 1}, r"^x\.on = 1: must be true or false$"),
                         ({"offset": [1]}, r"^x\.offset = \[1\]: must be a list of 2 finite numbers$"),
                         ({"count": 0.5}, r"^x\.count = 0\.5: must be an integer >= 1$")):
        with pytest.raises(ScenarioError, match=match):
            read_parameters(_Angles, TableReader(table, "x"))
    with pytest.raises(ValueError, match=r"^mode = 'medium': must be one of 'fast', 'slow'$"):
        _Angles(mode="medium")


# ---------------------------------------------------------------------------------------------
# The worked example: proportional LOS


def test_los_kernel_is_3_10a_with_sigma_zero():
    path = StraightLine((1.0, -2.0), 0.7)
    los = ProportionalLOSGuidance(path, lookahead=1.3)
    assert los.kernel().outputs is los_outputs and los.kernel().derivatives is None
    ilos = IntegralLOSGuidance(path, lookahead=1.3, integral_gain=0.05)
    for p in ([0.0, 0.0], [3.0, 1.0], [-4.0, 7.5]):
        e = path.cross_track(p)
        out = los.outputs(0.0, np.zeros(0), {"guidance_position": np.array(p)})
        assert out["cross_track_error"] == pytest.approx(e, abs=1e-15)
        assert out["theta_ref_cmd"] == pytest.approx(0.7 - math.atan(e / 1.3), abs=1e-15)
        # integral LOS with its integral state at zero is the proportional law
        ref = ilos.outputs(0.0, np.zeros(1), {"guidance_position": np.array(p)})
        assert out["theta_ref_cmd"] == pytest.approx(ref["theta_ref_cmd"], abs=1e-15)
    assert los.state_names == () and los.derivatives(0.0, np.zeros(0), {"guidance_position": [0, 0]}).shape == (0,)
    with pytest.raises(ValueError, match=r"guidance\.lookahead = 0\.0: must be a finite number > 0 \(m\)"):
        ProportionalLOSGuidance(path, lookahead=0.0)


def test_los_equilibrium_is_minus_lookahead_tan_of_the_crab_angle():
    from uwsnake.guidance.ilos import crab_angle
    U, vy, d, sigma = 0.1, 0.05, 0.9, 0.02
    e = los_equilibrium(U, vy, lookahead=d)
    assert e == pytest.approx(-d * math.tan(crab_angle(U, vy)), rel=1e-14)
    assert e == pytest.approx(sigma * ilos_equilibrium(U, vy, lookahead=d, integral_gain=sigma), rel=1e-14)
    assert math.sin(-math.atan(e / d)) == pytest.approx(-vy / U, rel=1e-14)     # ẏ = U sin θ + V_y = 0
    with pytest.raises(ValueError, match="must be below the forward speed"):
        los_equilibrium(0.04, 0.05, lookahead=d)


@pytest.fixture(scope="module")
def los_and_ilos_runs():
    return {name: simulate_scenario(_scenario(name)) for name in ("los-straight-line", "ilos-straight-line")}


def test_los_scenario_settles_at_the_offset_integral_los_removes(los_and_ilos_runs):
    """In the [-5, 5] cm/s current of Section 3.5 (V_y = 5 cm/s across the x-axis path) the
    proportional law settles at e = Δ V_y / √(U² − V_y²) to the left of the path, U the mean forward
    speed through the water over the settling window; integral LOS drives e to zero.

    The control-oriented model makes the relation exact up to the gait's oscillation, which its
    time mean removes: the simulation matches the closed form to about 2e-5 relative."""
    los, ilos = los_and_ilos_runs["los-straight-line"], los_and_ilos_runs["ilos-straight-line"]
    assert los.result.ok and ilos.result.ok
    m, mi = los.metrics, ilos.metrics
    sc = _scenario("los-straight-line")
    vy = sc.current[1]                                   # the path is the x axis
    e_pred = los_equilibrium(m["forward_speed_rel_mean"], vy, lookahead=sc.guidance.lookahead)
    assert e_pred == pytest.approx(0.508, abs=0.005)       # half a metre: the order of Δ V_y / U
    assert m["cross_track_error_mean"] == pytest.approx(e_pred, rel=1e-3)
    assert m["cross_track_error_final"] == pytest.approx(e_pred, rel=5e-3)
    assert m["cross_track_error_max_abs"] - abs(e_pred) < 0.01        # settled, not still drifting
    # the heading is the crab angle (3.15) either way: only where the robot swims differs
    assert m["crab_angle_achieved"] == pytest.approx(m["crab_angle_predicted"], abs=1e-3)
    assert abs(m["cross_track_error_final"]) > 20 * abs(mi["cross_track_error_final"])
    assert abs(mi["cross_track_error_mean"]) < 0.02
    # integral LOS carries the same offset in its state: σ y_int → Δ V_y / √(U² − V_y²) (3.17)
    sigma = _scenario("ilos-straight-line").guidance.integral_gain
    assert sigma * ilos.result["y_int"][-1] == pytest.approx(e_pred, rel=0.02)


def test_los_scenario_files_and_figure(tmp_path):
    out = tmp_path / "los"
    assert main(["run", "los-straight-line", "--out", str(out), "--set", "duration=20"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["guidance"]["kind"] == "proportional_los"
    assert "cross_track_error_mean" in s["metrics"] and "crab_angle_predicted" in s["metrics"]
    assert (out / "path_following.png").stat().st_size > 0


# ---------------------------------------------------------------------------------------------
# A toy law registered in the test: one kernel, one dataclass, one call, one scenario file


@njit
def _heading_hold_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """θ_ref = γ (no cross-track feedback), and the cross-track error."""
    y[0] = p[2]
    y[1] = straight_line_path_frame(u[0], u[1], p[0], p[1], p[2])[1]


class _HeadingHold(KernelBlock):
    name = "guidance"
    input_names = ("guidance_position",)
    output_names = ("theta_ref_cmd", "cross_track_error")
    output_shapes = {"theta_ref_cmd": (), "cross_track_error": ()}
    feedthrough = True

    def __init__(self, path: StraightLine) -> None:
        self.path = path

    def kernel(self) -> Kernel:
        return Kernel(params=self.path.parameters(), outputs=_heading_hold_outputs)


@dataclass(frozen=True, kw_only=True)
class _HeadingHoldParameters(AbstractParameters):
    kind = "toy_heading_hold"
    path: StraightLine = param(StraightLine(), read=read_straight_line, dump=describe_straight_line)


TOY = """
model = "control_oriented"
duration = 30.0
output_step = 0.05
[gait]
amplitude = 0.07
[guidance]
kind = "toy_heading_hold"
path = { kind = "line", point = [0.0, 0.0], direction_deg = 0.0 }
[initial]
position = [0.3432, 1.0]
"""


@pytest.fixture
def toy_law():
    entry = register_orientation_guidance("toy_heading_hold", parameters=_HeadingHoldParameters,
                                          block=lambda spec: _HeadingHold(spec.path), description="test toy")
    yield entry
    STACKS.unregister("toy_heading_hold")


def test_a_toy_law_registered_in_a_test_runs_end_to_end(toy_law, tmp_path):
    assert "toy_heading_hold" in STACKS.kinds(table="guidance")
    src = tmp_path / "toy.toml"
    src.write_text(TOY)
    out = tmp_path / "toy"
    assert main(["run", str(src), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["config"]["guidance"] == {
        "kind": "toy_heading_hold", "path": {"kind": "line", "point": [0.0, 0.0], "direction": 0.0}}
    m = s["metrics"]
    # heading hold has no cross-track feedback: in still water the robot keeps its 1 m offset
    assert m["cross_track_error_final"] == pytest.approx(1.0, abs=0.1)
    assert abs(m["crab_angle_achieved"]) < 0.02
    assert (out / "path_following.png").stat().st_size > 0
    _, data = load_scenario_data(str(src))
    loop = build_loop(RunScenario.from_dict(data))
    assert isinstance(loop.blocks[1], _HeadingHold)
    with pytest.raises(ScenarioError, match=r"^guidance\.kind = 'pure_pursuit': must be one of .*'toy_heading_hold'"):
        RunScenario.from_dict({**data, "guidance": {"kind": "pure_pursuit"}})


def test_a_toy_stack_selected_by_control_kind(tmp_path):
    """A stack with its own reader, block factory, metrics and figure, chosen by [control] kind."""
    from uwsnake.gaits import SinusoidalGait
    from uwsnake.control.joint import joint_controller_for

    @dataclass(frozen=True, kw_only=True)
    class Spec(AbstractParameters):
        kind = "toy_open_loop"
        frequency_scale: float = param(1.0, gt=0, lt=2, doc="gait frequency factor")

    def read(ctx):
        return registry.StackSpecs(control=read_parameters(Spec, ctx.table("control")))

    def blocks(sc, model):
        g = sc.gait
        return [SinusoidalGait(g.amplitude, np.asarray(g.profile), g.frequency * sc.control.frequency_scale,
                               g.phase_shift, g.offset), joint_controller_for(model, sc.gains)]

    def figures(sc, result, metrics):
        from uwsnake import plotting
        return [("toy.png", plotting.overview_figure(result))]

    register_stack(kind="toy_open_loop", table="control", read=read, blocks=blocks,
                   metrics=lambda sc, r: {"toy_scale": sc.control.frequency_scale}, figures=figures,
                   tables=("joint_control", "control"))
    try:
        src = tmp_path / "open.toml"
        src.write_text('model = "control_oriented"\nduration = 2.0\noutput_step = 0.05\n[gait]\namplitude = 0.07\n'
                       '[control]\nkind = "toy_open_loop"\nfrequency_scale = 0.5\n')
        out = tmp_path / "o"
        assert main(["run", str(src), "--out", str(out)]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["metrics"]["toy_scale"] == 0.5 and s["config"]["control"] == {"kind": "toy_open_loop",
                                                                               "frequency_scale": 0.5}
        assert (out / "toy.png").exists()
        _, data = load_scenario_data(str(src), ["observer.gain=1"])
        with pytest.raises(ScenarioError, match=r"^observer: not used with control\.kind = 'toy_open_loop'; remove"):
            RunScenario.from_dict(data)
        _, data = load_scenario_data(str(src), ["control.frequency_scale=3"])
        with pytest.raises(ScenarioError, match=r"^control\.frequency_scale = 3: must be a finite number > 0 and < 2$"):
            RunScenario.from_dict(data)
    finally:
        STACKS.unregister("toy_open_loop")
    assert "toy_open_loop" not in STACKS.kinds()
