"""``simulate()``: integrate a closed loop and log it on a uniform time grid."""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.integrate import BDF, DOP853, LSODA, RK23, RK45, Radau

from .blocks import ClosedLoop
from .guards import check_guards, evaluation_budget, guard_message, loop_guards

__all__ = ["SolverOptions", "Result", "simulate", "runs_compiled", "SOLVERS", "BACKENDS"]

BACKENDS = ("auto", "compiled", "python")
SOLVERS = {"RK45": RK45, "RK23": RK23, "DOP853": DOP853, "LSODA": LSODA, "BDF": BDF, "Radau": Radau}
#: methods with a compiled integrator (sim/fuse.py, sim/stiff.py, sim/rosenbrock.py, sim/radau.py); ROS34PW2
#: and RADAU5 (compiled Radau IIA; SciPy's "Radau" stays SciPy's) have no SciPy path
COMPILED_METHODS = ("RK45", "BDF", "ROS34PW2", "RADAU5")
METHODS = (*SOLVERS, "ROS34PW2", "RADAU5")


@dataclass(frozen=True)
class SolverOptions:
    """How to integrate.

    The thesis used Matlab's ode15s/ode45 with ``rtol = atol = 1e-5``; those tolerances are
    the default. The feedback-linearised loops of Chapter 2 are not stiff, so the default
    method is Dormand–Prince ``RK45`` (as ode45); ``BDF`` (as ode15s) suits stiff loops (PD
    joint laws on the complex model, position servos). Both run compiled on fused loops; SciPy's
    ``LSODA``, ``Radau``, ``RK23`` and ``DOP853`` stay selectable, fed by the compiled loop.

    What stops a run before its end (:mod:`uwsnake.sim.guards`, docs/reliability.md):

    ``max_evaluations`` bounds the right-hand-side evaluations: a problem so stiff (or so badly
    scaled) that the solver crawls ends as a failed run with a message instead of never returning.
    ``None`` (the default) scales the budget with the problem
    (:func:`~uwsnake.sim.guards.evaluation_budget`: horizon, restarts, states); an integer fixes it.
    ``max_wall_time`` (s, ``inf``: none) ends the integration after that much wall-clock time
    (compilation not counted) as a failed run. ``divergence_speed`` (body lengths per second,
    ``inf``: no checks) sets the range of the blocks' divergence guards (speeds beyond it, joint
    angles beyond ±π, ...): a state that leaves it ends the run at once, naming the quantity.

    ``backend``: ``"auto"`` fuses every loop whose blocks all have compiled kernels
    (:mod:`uwsnake.sim.fuse`) and evaluates the others block by block; ``"compiled"`` insists on
    the fused loop; ``"python"`` evaluates the blocks one by one (the reference of the tests).
    The compiled RK45 takes the same steps as SciPy's (same tableau, error norm and step control).
    """

    method: str = "RK45"
    rtol: float = 1e-5
    atol: float = 1e-5
    max_step: float = math.inf
    backend: str = "auto"
    max_evaluations: int | None = None
    max_wall_time: float = 600.0
    divergence_speed: float = 100.0

    def __post_init__(self) -> None:
        if not isinstance(self.method, str) or self.method not in METHODS:
            raise ValueError(f"solver.method = {self.method!r}: must be one of {', '.join(METHODS)}")
        if not isinstance(self.backend, str) or self.backend not in BACKENDS:
            raise ValueError(f"solver.backend = {self.backend!r}: must be one of {', '.join(BACKENDS)}")
        for key in ("rtol", "atol"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < 1):
                raise ValueError(f"solver.{key} = {v!r}: must be a number in (0, 1)")
        if not (isinstance(self.max_step, (int, float)) and self.max_step > 0):
            raise ValueError(f"solver.max_step = {self.max_step!r}: must be > 0")
        if self.max_evaluations is not None and not (isinstance(self.max_evaluations, int)
                                                     and not isinstance(self.max_evaluations, bool)
                                                     and self.max_evaluations > 0):
            raise ValueError(f"solver.max_evaluations = {self.max_evaluations!r}: must be an integer > 0 "
                             "(or None: scaled with the problem)")
        for key in ("max_wall_time", "divergence_speed"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                raise ValueError(f"solver.{key} = {v!r}: must be a number > 0 (inf: no limit)")


@dataclass
class Result:
    """What a simulation produced.

    Attributes
    ----------
    t : ndarray (T,)
        Uniform output grid, s (truncated where a failed run stopped).
    states : ndarray (T, n_states)
        Loop state on the grid.
    state_names : tuple of str
    status : str
        ``"ok"``, ``"failed"`` or ``"interrupted"`` (Ctrl-C; the grid up to that point).
    message : str
        Why and when a failed run stopped (empty when ok).
    signals : dict of str -> ndarray
        Named time series (filled by :func:`uwsnake.sim.logging.log_signals`).
    units : dict of str -> str
    config : dict
        The resolved scenario the run came from (SI units), if any.
    n_rhs : int
        Number of right-hand-side evaluations.
    discrete : ndarray (T, n_discrete)
        The discrete states held at each grid time (at a sample instant after t_start, the value
        held up to it; at t_start, the value after the first update).
    discrete_names : tuple of str
    """

    t: np.ndarray
    states: np.ndarray
    state_names: tuple[str, ...]
    status: str = "ok"
    message: str = ""
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    n_rhs: int = 0
    discrete: np.ndarray | None = None
    discrete_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.discrete is None:
            self.discrete = np.zeros((len(self.t), len(self.discrete_names)))

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        if name in self.signals:
            return self.signals[name]
        if name in self.state_names:
            return self.states[:, self.state_names.index(name)]
        if name in self.discrete_names:
            return self.discrete[:, self.discrete_names.index(name)]
        raise KeyError(f"no signal {name!r}; available: t, {', '.join(self.signals)}")


class _Stop(Exception):
    pass


def simulate(loop: ClosedLoop, t_final: float, *, t_start: float = 0.0, output_step: float = 0.01,
             solver: SolverOptions = SolverOptions(), x0: np.ndarray | None = None,
             z0: np.ndarray | None = None, progress: Callable[[float], None] | None = None) -> Result:
    """Integrate ``loop`` from ``t_start`` to ``t_final``, logging states every ``output_step``.

    The solver restarts at every breakpoint the blocks declare (switches of piecewise inputs) and
    at every sample instant, where the discrete states are updated (zero-order hold). A run that
    fails (solver error, non-finite state, exception in a block) returns the grid up to the last
    good step with ``status = "failed"`` and a message giving time and cause.

    Backends: a loop whose blocks all have compiled kernels is fused into one compiled
    right-hand side (:mod:`uwsnake.sim.fuse`); with ``method = "RK45"``, ``"BDF"``, ``"ROS34PW2"`` or ``"RADAU5"`` a
    compiled integrator runs the whole simulation (Dormand–Prince 5(4), the variable-order BDF of
    :mod:`uwsnake.sim.stiff`, the Rosenbrock-W method of :mod:`uwsnake.sim.rosenbrock`, or the Radau IIA of
    :mod:`uwsnake.sim.radau`), with another method SciPy's solver is fed by the
    fused right-hand side. ``backend = "python"`` (or a loop with Python-only blocks) evaluates the blocks one by one.

    Parameters
    ----------
    loop : ClosedLoop
    t_final : float
        End time, s.
    output_step : float
        Spacing of the uniform output grid, s.
    solver : SolverOptions
    x0, z0 : ndarray, optional
        Initial continuous and discrete loop state (default: the loop's initial states).
    progress : callable, optional
        Called with the fraction done (0..1) after each solver step.
    """
    if not (hasattr(loop, "state_names") and hasattr(loop, "initial_state")):
        raise TypeError(f"simulate: loop must be a ClosedLoop, got {type(loop).__name__}")
    for arg, v in (("t_final", t_final), ("t_start", t_start), ("output_step", output_step)):
        if not isinstance(v, numbers.Real) or isinstance(v, bool):
            raise TypeError(f"simulate: {arg} must be a real number, got {type(v).__name__}")
        if not math.isfinite(v):
            raise ValueError(f"simulate: {arg} = {v!r}: must be finite")
    if not isinstance(solver, SolverOptions):
        raise TypeError(f"simulate: solver must be a SolverOptions, got {type(solver).__name__}"
                        + (" (SolverOptions(**options))" if isinstance(solver, dict) else ""))
    if progress is not None and not callable(progress):
        raise TypeError(f"simulate: progress must be callable or None, got {type(progress).__name__}")
    if not (t_final > t_start):
        raise ValueError(f"duration = {t_final - t_start!r}: must be > 0")
    if not (0 < output_step <= t_final - t_start):
        raise ValueError(f"output_step = {output_step!r}: must be > 0 and <= the duration")
    n_points = (t_final - t_start) / output_step + 1.0
    need = n_points * (len(loop.state_names) + len(getattr(loop, "discrete_state_names", ())) + 1) * 8.0
    if need > MAX_GRID_BYTES:
        raise ValueError(f"simulate: t_final = {t_final:g}, output_step = {output_step:g}: {n_points:.3g} output "
                         f"points need about {need / 2 ** 30:.3g} GiB, more than {MAX_GRID_BYTES / 2 ** 30:g} GiB")
    x = _initial(x0, loop.initial_state if x0 is None else None, "x0")
    z = _initial(z0, loop.initial_discrete_state if z0 is None else None, "z0")
    if x.shape != (len(loop.state_names),):
        raise ValueError(f"x0 has shape {x.shape}: must be ({len(loop.state_names)},)")
    if z.shape != (len(loop.discrete_state_names),):
        raise ValueError(f"z0 has shape {z.shape}: must be ({len(loop.discrete_state_names)},)")
    fused = None
    if solver.backend != "python":
        from . import fuse
        reason = fuse.unfusable_reason(loop)
        if reason is None:
            fused = fuse.fuse(loop)
            if solver.method in fused.COMPILED_METHODS:
                res = fused.simulate(t_final, t_start=t_start, output_step=output_step, solver=solver, x0=x, z0=z,
                                     progress=progress)
                if progress is not None:
                    progress(1.0)
                return res
        elif solver.backend == "compiled":
            raise ValueError(f"solver.backend = 'compiled': not available for this run: {reason}")
    if solver.method not in SOLVERS:
        why = "solver.backend = 'python'" if solver.backend == "python" else reason
        raise ValueError(f"solver.method = {solver.method!r}: needs the fused compiled loop, not available here ({why})")
    if fused is not None:
        rhs, upd = fused.rhs_function(), fused.update_function(t_start)
    else:
        rhs = (lambda t, y, zz: loop.derivatives(t, y, None, zz))
        upd = (lambda t, y, zz: loop.update(t, y, None, zz, t0=t_start))
    return _simulate_scipy(loop, rhs, upd, t_final, t_start=t_start, output_step=output_step, solver=solver,
                           x=x, z=z, progress=progress)


#: Largest state grid :func:`simulate` allocates (states and discrete states, 8 bytes each).
MAX_GRID_BYTES = 4 << 30


def _initial(given, default, arg: str) -> np.ndarray:
    if given is None:
        return np.array(default(), dtype=float)
    if isinstance(given, (str, bytes, dict)):
        raise TypeError(f"simulate: {arg} must be an array of numbers, got {type(given).__name__}")
    try:
        return np.array(given, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"simulate: {arg} must be an array of numbers ({exc})") from None


def runs_compiled(loop: ClosedLoop, solver: SolverOptions) -> bool:
    """Whether :func:`simulate` runs ``loop`` wholly in a compiled integrator (no Python inside
    the run: a Ctrl-C is acted on at its next accepted step through the stop flag of
    :func:`uwsnake.sim.guards.run_watched`)."""
    if solver.backend == "python" or solver.method not in COMPILED_METHODS:
        return False
    from . import fuse
    return fuse.unfusable_reason(loop) is None


def output_grid(t_start: float, t_final: float, output_step: float) -> np.ndarray:
    """The uniform output grid ``t_start + k output_step`` up to ``t_final`` (within rounding)."""
    n_out = int(math.floor((t_final - t_start) / output_step + 1e-9)) + 1
    return t_start + output_step * np.arange(n_out)


def _simulate_scipy(loop, rhs, upd, t_final, *, t_start, output_step, solver, x, z, progress) -> Result:
    """SciPy's ``OdeSolver`` over the segments between breakpoints and sample instants."""
    names = loop.state_names
    samples = set(loop.sample_times(t_start, t_final)) if loop.sampled else set()
    t_grid = output_grid(t_start, t_final, output_step)
    n_out = len(t_grid)
    X = np.empty((n_out, x.size))
    Z = np.empty((n_out, z.size))
    X[0] = x
    Z[0] = z
    filled = 1
    count = [0]
    last_t = [t_start]
    guards = loop_guards(loop, solver.divergence_speed)
    bps = sorted({t_start, t_final, *loop.breakpoints(t_start, t_final), *samples})
    max_rhs = evaluation_budget(solver, duration=t_final - t_start, n_segments=len(bps) - 1, n_states=x.size)
    deadline = [math.inf]                      # set after the first evaluation (which compiles the kernels)

    def fun(t, y, zz):
        count[0] += 1
        last_t[0] = t
        if count[0] > max_rhs:
            raise _Stop(_too_many(solver, t, max_rhs, t_start))
        if count[0] % 256 == 0 and time.perf_counter() > deadline[0]:
            raise _Stop(_wall_time_message(solver, t))
        dy = rhs(t, y, zz)
        if deadline[0] == math.inf:
            deadline[0] = time.perf_counter() + solver.max_wall_time
        if not np.all(np.isfinite(dy)):
            raise _Stop(f"the derivative of {_bad(names, dy)} became non-finite at t = {t:.6g} s "
                        "(the state left the model's domain or overflowed)")
        return dy

    cls = SOLVERS[solver.method]
    status, message = "ok", ""
    t_now = t_start
    errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")   # failures are reported below
    errstate.__enter__()
    try:
        if not np.all(np.isfinite(x)):
            raise _Stop(f"initial state {_bad(names, x)} is not finite")
        for a, b in zip(bps[:-1], bps[1:]):
            if a in samples:                         # zero-order hold: discrete updates at sample instants
                z = np.asarray(upd(a, x, z), dtype=float)
                if a == t_start:
                    Z[0] = z
            # Inside a segment the blocks see times < b: a switch at b belongs to the next segment.
            b_minus = float(np.nextafter(b, -np.inf))
            if x.size == 0:                          # a purely discrete loop: nothing to integrate
                hi = filled
                while hi < n_out and t_grid[hi] <= b + 1e-12:
                    hi += 1
                Z[filled:hi] = z
                filled = hi
                continue

            def seg_fun(t, y, _b=b_minus, _z=z):
                return fun(t if t < _b else _b, y, _z)

            f0 = seg_fun(a, x)
            count[0] -= 1                            # a check, not one of the solver's evaluations
            if not np.all(np.isfinite(f0)):
                raise _Stop(f"solver {solver.method} failed at t = {a:.6g} s: the derivative of "
                            f"{_bad(names, f0)} is not finite, so no step can be chosen")
            ode = cls(seg_fun, a, x, b, rtol=solver.rtol, atol=solver.atol, max_step=solver.max_step)
            while ode.status == "running":
                msg = ode.step()
                if ode.status == "failed":
                    raise _Stop(f"solver {solver.method} failed at t = {ode.t:.6g} s: {msg}")
                if not np.all(np.isfinite(ode.y)):
                    raise _Stop(f"state {_bad(names, ode.y)} became non-finite at t = {ode.t:.6g} s")
                diverged = check_guards(guards, ode.y) is not None
                hi = filled
                while hi < n_out and t_grid[hi] <= ode.t + 1e-12:
                    hi += 1
                if hi > filled:
                    dense = ode.dense_output()
                    X[filled:hi] = dense(t_grid[filled:hi]).T
                    Z[filled:hi] = z
                    filled = hi
                t_now = ode.t
                if diverged:                   # the grid up to this step is kept, as on the compiled path
                    raise _Stop(guard_message(guards, ode.y, t_now))
                if time.perf_counter() > deadline[0]:
                    raise _Stop(_wall_time_message(solver, t_now))
                if progress is not None:
                    progress((t_now - t_start) / (t_final - t_start))
            x = ode.y
    except _Stop as exc:
        status, message = "failed", str(exc)
    except KeyboardInterrupt:                  # Ctrl-C: keep the grid computed so far
        status, message = "interrupted", f"interrupted (Ctrl-C) at t = {t_now:.6g} s"
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        status, message = "failed", (f"simulation stopped at t = {last_t[0]:.6g} s (last completed step at "
                                     f"{t_now:.6g} s): {type(exc).__name__}: {exc}")
    finally:
        errstate.__exit__(None, None, None)
    if status == "ok" and filled < n_out:      # grid point within rounding of t_final
        X[filled:] = x
        Z[filled:] = z
        filled = n_out
    return Result(t=t_grid[:filled].copy(), states=X[:filled].copy(), state_names=names,
                  status=status, message=message, n_rhs=count[0], discrete=Z[:filled].copy(),
                  discrete_names=loop.discrete_state_names)


def _too_many(solver: "SolverOptions", t: float, budget: int | None = None, t_start: float | None = None) -> str:
    budget = solver.max_evaluations if budget is None else budget
    what = (f"solver.max_evaluations = {budget}" if solver.max_evaluations is not None else
            f"{budget} evaluations (the budget scaled with the horizon and the restarts; solver.max_evaluations "
            "sets another)")
    pace = "" if t_start is None else f", {(t - t_start) / max(budget, 1):.2g} s of simulated time per evaluation"
    return (f"solver {solver.method} stopped at t = {t:.6g} s after {what}{pace}: its steps became so small that "
            "the run cannot finish (a stiff loop: try method = \"BDF\"; or gains, rates or sample periods far out "
            "of range: check the parameters)")


def _wall_time_message(solver: "SolverOptions", t: float) -> str:
    return (f"solver {solver.method} stopped at t = {t:.6g} s: solver.max_wall_time = {solver.max_wall_time:g} s "
            "of wall-clock time used up (raise it for a long run)")


def _bad(names, y) -> str:
    idx = np.flatnonzero(~np.isfinite(y))
    return ", ".join(f"{names[i]} = {y[i]}" for i in idx[:3]) if len(names) == len(y) else "vector"
