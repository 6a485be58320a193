"""Physics guards on every built-in control stack (issue 15): rigid motions of the whole scene,
a Galilean boost where the stack measures only relative quantities, and the power balance of
the complex model under closed-loop control.

Rigid motion. Every plant, guidance law, controller and sensor of the built-in stacks is
written in terms of relative positions, the heading and body-frame velocities, so rotating the
whole scene by a about the origin and translating it by d (path, obstacles and their
velocities, start pose, current, the observer's initial estimate) must map the trajectory by the
same rigid motion: positions ``p -> R p + d``, θ -> θ + a, and leave every scalar (joint angles,
torques, body-frame speeds, compensator states, cross-track and heading errors) unchanged. The two
runs are two floating-point computations of one problem: each is within the solver's global
error of the exact one, so they agree to a small multiple of it (the tolerance below: the
solver's rtol = atol times a factor for the horizon, see ``TOL``). The hardware-like stacks
(servos, sampled sensors, sampled controller) run with their noise off: the seeded noise adds
the same (n_x, n_y) sample to the measured position in both runs, which is not the rotated
sample, so the noisy runs are rotation-equivariant only in distribution, not sample by sample.

Galilean boost. Without added mass the complex model feels the water only through velocities
relative to it (Assumption 3), so a uniform current with ṗ(0) = v_c adds v_c t to the still-water
motion. A closed loop keeps that property only if its controller reads no absolute position or
velocity: the VHC heading controller (4.5) at a constant gait frequency (heading-experiment) does
(it reads θ_N, θ̇_N and φ0); path following, obstacle avoidance and the observer do not (the path
does not drift with the water), nor do the adaptive controllers (they estimate the current).

Power balance. For the complex model (2.18) without current, ``dT/dt = φ̇ᵀu − P_fluid`` with
``P_fluid ≥ 0``: whatever the controller, the joint work minus the kinetic energy, ``∫φ̇ᵀu dt −
(T − T(0))``, the energy dissipated in the water, never decreases.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from uwsnake.batch import simulate_batch
from uwsnake.scenarios import load_scenario_data

A_DEG = 120.0
D = np.array([3.0, -2.0])
SOLVER = {"solver.rtol": 1e-7, "solver.atol": 1e-7}
#: Two runs each within the global error of the exact one: over these 5-12 s horizons at most a
#: few hundred times the local tolerance 1e-7 (measured: up to 1.4e-5 in θ_N; the errors grow
#: with the horizon through the heading loop). Positions (m) and angles (rad) to TOL.
TOL = 5e-5
#: Every other signal to this fraction of its range: joint angles, rates and torques (modes near
#: -4500 1/s under the PD law (4.3) and the servos) vary fastest, and the VHC law (4.5) multiplies
#: the heading error by 1/ε = 100 (measured: up to 7e-5 of the range, u_φ0 of ilos-vhc-complex).
JOINT_RTOL = 2e-4


def _rot(a_deg: float) -> np.ndarray:
    a = math.radians(a_deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _expression(h: str, a_deg: float, d) -> str:
    """h'(p) = h(Rᵀ(p − d)): the implicit path moved by the rigid motion."""
    c, s = math.cos(math.radians(a_deg)), math.sin(math.radians(a_deg))
    d = [float(v) for v in d]
    x = f"({c!r}*(p_x - {d[0]!r}) + {s!r}*(p_y - {d[1]!r}))"
    y = f"({-s!r}*(p_x - {d[0]!r}) + {c!r}*(p_y - {d[1]!r}))"
    return re.sub(r"\bp_[xy]\b", lambda m: x if m.group(0) == "p_x" else y, h)


def _get(data: dict, key: str, default=None):
    node = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def moved(name: str, base: dict, a_deg: float = A_DEG, d=D) -> dict:
    """The overrides that move scenario ``name`` (with ``base`` overrides) by the rigid motion."""
    _, data = load_scenario_data(name)
    R = _rot(a_deg)
    mv = lambda p: (R @ np.asarray(p, float) + d).tolist()       # noqa: E731
    rt = lambda v: (R @ np.asarray(v, float)).tolist()            # noqa: E731
    val = lambda key, default=None: base.get(key, _get(data, key, default))   # noqa: E731
    out = dict(base)
    path = val("guidance.path")
    if path is not None:
        path = dict(path)
        if path["kind"] == "line":
            path["point"] = mv(path.get("point", [0.0, 0.0]))
            path["direction_deg"] = path.get("direction_deg", 0.0) + a_deg
        elif path["kind"] == "circle":
            path["centre"] = mv(path["centre"])
        elif path["kind"] == "implicit":
            path["h"] = _expression(path["h"], a_deg, d)
        else:                                                      # pragma: no cover - test misuse
            raise ValueError(path["kind"])
        out["guidance.path"] = path
    obstacles = val("guidance.obstacles")
    if obstacles:
        out["guidance.obstacles"] = [{**o, "centre": mv(o["centre"]),
                                      **({"velocity": rt(o["velocity"])} if "velocity" in o else {})}
                                     for o in obstacles]
    out["initial.position"] = mv(val("initial.position", [0.0, 0.0]))
    out["initial.heading_deg"] = val("initial.heading_deg", 0.0) + a_deg
    vc = val("current.velocity")
    if vc is not None:
        out["current.velocity"] = rt(vc)
    z0 = val("observer.z0")
    if z0 is not None:                       # estimate z + k_o p (4.11) rotates: z -> R z - k_o d
        out["observer.z0"] = (R @ np.asarray(z0, float) - val("observer.gain") * np.asarray(d)).tolist()
    for key in ("control.orientation_ref_deg", "control.heading_ref_deg"):
        if val(key) is not None:
            out[key] = val(key) + a_deg
    return out


ANGLES = ("theta", "theta_head", "theta_ref")
VECTORS = (("v_x", "v_y"),)
POSITIONS = (("p_x", "p_y"),)
SCALARS = ("v_t", "v_n", "v_t_rel", "v_n_rel", "speed", "speed_rel", "lambda", "lambda_dot", "phi0",
           "phi0_dot", "heading_error", "cross_track_error", "path_error", "path_value", "u_phi0",
           "u_lambda", "y_int", "mode", "guidance_mode")


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def assert_rigid(r0, r1, a_deg=A_DEG, d=D, tol=TOL) -> list[str]:
    """r1 is r0 moved by the rigid motion; returns the names compared."""
    assert r0.ok and r1.ok, (r0.message, r1.message)
    assert len(r0.t) == len(r1.t)
    R, a = _rot(a_deg), math.radians(a_deg)
    names = set(r0.signals) & set(r1.signals)
    seen = []
    for x, y in POSITIONS:
        p0 = np.stack([r0[x], r0[y]], axis=1)
        np.testing.assert_allclose(p0 @ R.T + d, np.stack([r1[x], r1[y]], axis=1), atol=tol, err_msg=x)
        seen.append(x)
    for x, y in VECTORS:
        if x in names:
            v0 = np.stack([r0[x], r0[y]], axis=1)
            np.testing.assert_allclose(v0 @ R.T, np.stack([r1[x], r1[y]], axis=1), atol=tol, err_msg=x)
            seen.append(x)
    for n in ANGLES:
        if n in names:
            np.testing.assert_allclose(_wrap(r1[n] - r0[n] - a), 0.0, atol=tol, err_msg=n)
            seen.append(n)
    for n in SCALARS:
        if n in names:
            np.testing.assert_allclose(r1[n], r0[n], atol=max(tol, JOINT_RTOL * float(np.abs(r0[n]).max())),
                                       err_msg=n)
            seen.append(n)
    for n in names:                           # the fast joint signals: to JOINT_RTOL of their range
        if re.fullmatch(r"(phi|u|phi_dot)_\d+", n):
            np.testing.assert_allclose(r1[n], r0[n], atol=JOINT_RTOL * float(np.abs(r0[n]).max()), err_msg=n)
            seen.append(n)
    return seen


# name -> (built-in scenario, overrides shared by the original and the moved run, signals that must be compared)
STACKS = {
    # Chapter 4: VHC (4.1)-(4.6) with the vector field (4.13)-(4.15) of an implicit path and the
    # current observer (4.10)-(4.11), on a line, a circle and a path given by an expression
    "vhc-line": ("vhc-straight-line", {"duration": 8.0}, ("path_error", "lambda_dot", "phi0")),
    "vhc-circle": ("vhc-circle", {"duration": 8.0}, ("lambda_dot", "phi0")),
    "vhc-implicit": ("vhc-straight-line", {"duration": 8.0, "guidance.path": {
        "kind": "implicit", "h": "p_y - 0.5*sin(0.5*p_x) - 0.1*p_x"}}, ("lambda_dot", "phi0")),
    # Chapter 5: adaptive backstepping (5.13), (5.17), (5.24) on the control-oriented model
    "adaptive": ("adaptive-delta40", {"duration": 10.0}, ("lambda_dot",)),
    # Chapter 6: Algorithm 1, started 2.14 m from the obstacle's centre (inside r_m: Mode 2 at once)
    "set-based": ("obstacle-left", {"duration": 10.0, "initial.position": [3.0, 0.0]}, ("phi0",)),
    # a moving obstacle found by the range sensor (noise off), the tracker and the observer
    "moving-obstacle": ("moving-obstacle", {"duration": 10.0, "initial.position": [9.0, 0.0],
                                            "guidance.sensor.range_noise": 0.0,
                                            "guidance.sensor.bearing_noise_deg": 0.0}, ("phi0",)),
    # the composed stacks (scenarios/compose.py)
    "setbased-vhc": ("setbased-vhc", {"duration": 8.0, "initial.position": [3.0, 0.0]}, ("lambda_dot", "phi0")),
    "ilos-vhc-complex": ("ilos-vhc-complex", {"duration": 8.0}, ("cross_track_error", "lambda_dot")),
    "ilos-speed-control": ("ilos-speed-control", {"duration": 8.0}, ("cross_track_error", "lambda_dot")),
    "adaptive-ilos": ("adaptive-ilos", {"duration": 10.0}, ("cross_track_error", "lambda_dot")),
    "adaptive-ilos-complex": ("adaptive-ilos-complex", {"duration": 8.0}, ("cross_track_error",)),
    # hardware-like: servos, sampled sensors and a sampled controller (noise is off in the built-ins)
    "hw-ilos": ("ilos-experiment-lateral", {"duration": 8.0}, ("cross_track_error",)),
    "hw-vhc": ("vhc-experiment-lateral", {"duration": 12.0}, ("lambda_dot",)),
    "hw-set-based": ("obstacle-experiment-left", {"duration": 8.0, "initial.position": [3.0, 0.0]}, ("phi0",)),
}


@pytest.mark.parametrize("stack", sorted(STACKS))
def test_rigid_motion_of_the_scene_moves_the_run(stack):
    name, base, required = STACKS[stack]
    base = {**base, **SOLVER}
    r0, r1 = (run.outcome.result for run in simulate_batch(name, [base, moved(name, base)], dataset=False))
    seen = assert_rigid(r0, r1)
    assert set(required) <= set(seen), (required, seen)
    assert np.ptp(r0["p_x"]) + np.ptp(r0["p_y"]) > 0.05          # the robot moved


def _plant(res):
    idx = [i for i, n in enumerate(res.state_names) if n.startswith("plant.")]
    return res.states[:, idx]


def test_heading_controller_alone_is_galilean_in_a_uniform_current():
    """heading-experiment (the VHC heading law (4.5) at a constant gait frequency, servos, sampled
    head markers) reads only θ_N, θ̇_N and φ0, so with ṗ(0) = v_c a uniform current only adds
    v_c t to the positions: angles, joint angles and rates are unchanged (to the solver error,
    as in the rigid-motion test). ṗ(0) is not a scenario key, hence the Python API."""
    from uwsnake.runner import build_loop
    from uwsnake.scenarios import RunScenario
    from uwsnake.sim import simulate
    vc = np.array([0.03, -0.02])
    _, data = load_scenario_data("heading-experiment")
    data = {**data, "duration": 8.0, "solver": {"rtol": 1e-7, "atol": 1e-7}}
    runs = []
    for v in (np.zeros(2), vc):
        sc = RunScenario.from_dict({**data, "current": {"velocity": v.tolist()}}, name="heading-experiment")
        loop = build_loop(sc)
        x0 = np.array(loop.initial_state())
        names = list(loop.state_names)
        x0[names.index("plant.p_x_dot")], x0[names.index("plant.p_y_dot")] = v
        runs.append(simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver, x0=x0))
    r0, r1 = runs
    assert r0.ok and r1.ok, (r0.message, r1.message)
    names = list(r0.state_names)
    ix, iy = names.index("plant.p_x"), names.index("plant.p_y")
    np.testing.assert_allclose(r1.states[:, ix], r0.states[:, ix] + vc[0] * r0.t, atol=TOL)
    np.testing.assert_allclose(r1.states[:, iy], r0.states[:, iy] + vc[1] * r0.t, atol=TOL)
    rest = [i for i, n in enumerate(names) if n.startswith("plant.") and i not in (ix, iy)
            and not n.endswith(("p_x_dot", "p_y_dot"))]
    np.testing.assert_allclose(r1.states[:, rest], r0.states[:, rest], atol=TOL)
    ivx, ivy = names.index("plant.p_x_dot"), names.index("plant.p_y_dot")
    np.testing.assert_allclose(r1.states[:, [ivx, ivy]], r0.states[:, [ivx, ivy]] + vc, atol=TOL)
    th = r0.states[:, names.index("plant.theta_10")]
    assert np.ptp(th) > 0.1                                       # the controller turned the robot


@pytest.mark.parametrize("name, base", [
    ("vhc-straight-line", {"duration": 5.0, "current.velocity": [0.0, 0.0]}),
    ("obstacle-left", {"duration": 5.0, "initial.position": [3.0, 0.0]}),
    ("obstacle-experiment-left", {"duration": 5.0, "initial.position": [3.0, 0.0]}),
])
def test_closed_loop_power_balance_of_the_complex_model(name, base):
    """(2.18) in still water: dT/dt = φ̇ᵀu − P_fluid with P_fluid ≥ 0 (drag and fluid torques only
    dissipate, Assumption 3), whatever the controller (PD (4.3), (2.46), position servos). So the
    energy the water took, ``∫φ̇ᵀu dt − (T − T(0))``, never decreases and ends positive, to the error
    of the trapezoidal rule on the 2 ms grid."""
    from uwsnake.models import ComplexModel
    from uwsnake.params import PRESETS
    run, = simulate_batch(name, [{**base, **SOLVER, "output_step": 0.002}], dataset=False)
    res = run.outcome.result
    assert res.ok, res.message
    m = ComplexModel(PRESETS["mamba"])
    X = _plant(res)
    T = np.array([m.kinetic_energy(x) for x in X])
    _, dphi = m.joint_coordinates(X)
    u = np.stack([res[f"u_{i}"] for i in range(1, m.n)], axis=1)
    P = np.sum(dphi * u, axis=1)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(res.t))])
    dissipated = work - (T - T[0])
    steps = np.diff(dissipated)
    # the trapezoidal rule's error on a grid step: h³/12 |P''|, P'' from second differences (the
    # largest of the neighbouring ones, ten times over: the joint modes are faster than the grid)
    h = np.diff(res.t)
    d2 = np.abs(np.diff(P, 2)) / h[0] ** 2
    d2 = np.maximum(np.concatenate([d2[:1], d2]), np.concatenate([d2, d2[-1:]]))
    err = 10.0 * h ** 3 / 12.0 * d2 + 1e-9 * np.abs(P).max() * h
    assert np.all(steps >= -err), (steps + err).min()
    assert dissipated[-1] > 0.1 * work.max() > 0
