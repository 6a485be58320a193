"""``simulate()``: integrate a closed loop and log it on a uniform time grid."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.integrate import BDF, DOP853, LSODA, RK23, RK45, Radau

from .blocks import ClosedLoop

__all__ = ["SolverOptions", "Result", "simulate", "SOLVERS", "BACKENDS"]

BACKENDS = ("auto", "compiled", "python")
SOLVERS = {"RK45": RK45, "RK23": RK23, "DOP853": DOP853, "LSODA": LSODA, "BDF": BDF, "Radau": Radau}


@dataclass(frozen=True)
class SolverOptions:
    """How to integrate.

    The thesis used Matlab's ode15s/ode45 with ``rtol = atol = 1e-5``; those tolerances are
    the default. The feedback-linearised loops of Chapter 2 are not stiff, so the default
    method is Dormand–Prince ``RK45`` (as ode45); ``LSODA`` switches between Adams and BDF by
    itself and suits stiff loops (PD joint laws on the complex model).

    ``max_evaluations`` bounds the right-hand-side evaluations: a problem so stiff (or so badly
    scaled) that the solver crawls ends as a failed run with a message instead of never returning.

    ``backend``: ``"auto"`` runs loops that :mod:`uwsnake.sim.fast` supports (gait + feedback-
    linearising joint control + either model, with RK45) on the compiled backend, everything
    else on SciPy; ``"compiled"`` insists on the compiled backend; ``"python"`` never uses it.
    Both backends take the same steps (same tableau, error norm and step control).
    """

    method: str = "RK45"
    rtol: float = 1e-5
    atol: float = 1e-5
    max_step: float = math.inf
    backend: str = "auto"
    max_evaluations: int = 10_000_000

    def __post_init__(self) -> None:
        if self.method not in SOLVERS:
            raise ValueError(f"solver.method = {self.method!r}: must be one of {', '.join(SOLVERS)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"solver.backend = {self.backend!r}: must be one of {', '.join(BACKENDS)}")
        for key in ("rtol", "atol"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and 0 < v < 1):
                raise ValueError(f"solver.{key} = {v!r}: must be a number in (0, 1)")
        if not (isinstance(self.max_step, (int, float)) and self.max_step > 0):
            raise ValueError(f"solver.max_step = {self.max_step!r}: must be > 0")
        if not (isinstance(self.max_evaluations, int) and self.max_evaluations > 0):
            raise ValueError(f"solver.max_evaluations = {self.max_evaluations!r}: must be an integer > 0")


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
        ``"ok"`` or ``"failed"``.
    message : str
        Why and when a failed run stopped (empty when ok).
    signals : dict of str -> ndarray
        Named time series (filled by :func:`uwsnake.sim.logging.log_signals`).
    units : dict of str -> str
    config : dict
        The resolved scenario the run came from (SI units), if any.
    n_rhs : int
        Number of right-hand-side evaluations.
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
        raise KeyError(f"no signal {name!r}; available: t, {', '.join(self.signals)}")


class _Stop(Exception):
    pass


def simulate(loop: ClosedLoop, t_final: float, *, t_start: float = 0.0, output_step: float = 0.01,
             solver: SolverOptions = SolverOptions(), x0: np.ndarray | None = None,
             progress: Callable[[float], None] | None = None) -> Result:
    """Integrate ``loop`` from ``t_start`` to ``t_final``, logging states every ``output_step``.

    The solver restarts at every breakpoint the blocks declare (switches of piecewise inputs).
    A run that fails (solver error, non-finite state, exception in a block) returns the grid
    up to the last good step with ``status = "failed"`` and a message giving time and cause.

    Parameters
    ----------
    loop : ClosedLoop
    t_final : float
        End time, s.
    output_step : float
        Spacing of the uniform output grid, s.
    solver : SolverOptions
    x0 : ndarray, optional
        Initial loop state (default: ``loop.initial_state()``).
    progress : callable, optional
        Called with the fraction done (0..1) after each solver step.
    """
    if not (t_final > t_start):
        raise ValueError(f"duration = {t_final - t_start!r}: must be > 0")
    if not (0 < output_step <= t_final - t_start):
        raise ValueError(f"output_step = {output_step!r}: must be > 0 and <= the duration")
    if solver.backend != "python":
        from . import fast
        reason = fast.unsupported_reason(loop)
        if solver.method != "RK45":
            reason = f"solver.method = {solver.method!r} (the compiled backend implements RK45)"
        if reason is None:
            res = fast.simulate_fast(loop, t_final, t_start=t_start, output_step=output_step, solver=solver, x0=x0)
            if progress is not None:
                progress(1.0)
            return res
        if solver.backend == "compiled":
            raise ValueError(f"solver.backend = 'compiled': not available for this run: {reason}")
    x = np.array(loop.initial_state() if x0 is None else x0, dtype=float)
    names = loop.state_names
    samples = set(loop.sample_times(t_start, t_final)) if getattr(loop, "sampled", False) else set()
    n_out = int(math.floor((t_final - t_start) / output_step + 1e-9)) + 1
    t_grid = t_start + output_step * np.arange(n_out)
    X = np.empty((n_out, x.size))
    X[0] = x
    filled = 1
    count = [0]
    last_t = [t_start]

    def fun(t, y):
        count[0] += 1
        last_t[0] = t
        if count[0] > solver.max_evaluations:
            raise _Stop(_too_many(solver, t))
        dy = loop.derivatives(t, y)
        if not np.all(np.isfinite(dy)):
            raise _Stop(f"the derivative of {_bad(names, dy)} became non-finite at t = {t:.6g} s "
                        "(the state left the model's domain or overflowed)")
        return dy

    cls = SOLVERS[solver.method]
    bps = sorted({t_start, t_final, *loop.breakpoints(t_start, t_final), *samples})
    status, message = "ok", ""
    t_now = t_start
    errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")   # failures are reported below
    errstate.__enter__()
    try:
        if not np.all(np.isfinite(x)):
            raise _Stop(f"initial state {_bad(names, x)} is not finite")
        for a, b in zip(bps[:-1], bps[1:]):
            if a in samples:                         # zero-order hold: discrete updates at sample instants
                x = loop.update(a, x, t0=t_start)
                if a == t_start:
                    X[0] = x
            # Inside a segment the blocks see times < b: a switch at b belongs to the next segment.
            b_minus = float(np.nextafter(b, -np.inf))

            def seg_fun(t, y, _b=b_minus):
                return fun(t if t < _b else _b, y)

            f0 = seg_fun(a, x)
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
                hi = filled
                while hi < n_out and t_grid[hi] <= ode.t + 1e-12:
                    hi += 1
                if hi > filled:
                    dense = ode.dense_output()
                    X[filled:hi] = dense(t_grid[filled:hi]).T
                    filled = hi
                t_now = ode.t
                if progress is not None:
                    progress((t_now - t_start) / (t_final - t_start))
            x = ode.y
    except _Stop as exc:
        status, message = "failed", str(exc)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        status, message = "failed", (f"simulation stopped at t = {last_t[0]:.6g} s (last completed step at "
                                     f"{t_now:.6g} s): {type(exc).__name__}: {exc}")
    finally:
        errstate.__exit__(None, None, None)
    if status == "ok" and filled < n_out:      # grid point within rounding of t_final
        X[filled:] = x
        filled = n_out
    return Result(t=t_grid[:filled].copy(), states=X[:filled].copy(), state_names=names,
                  status=status, message=message, n_rhs=count[0])


def _too_many(solver: "SolverOptions", t: float) -> str:
    return (f"solver {solver.method} stopped at t = {t:.6g} s after solver.max_evaluations = "
            f"{solver.max_evaluations} evaluations: the problem is too stiff or badly scaled for this method "
            "(try method = \"LSODA\" or check the parameters)")


def _bad(names, y) -> str:
    idx = np.flatnonzero(~np.isfinite(y))
    return ", ".join(f"{names[i]} = {y[i]}" for i in idx[:3]) if len(names) == len(y) else "vector"
