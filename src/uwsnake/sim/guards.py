"""What stops a run before its end, besides a solver failure (issue 15; docs/reliability.md).

* **Divergence guards.** Blocks may declare :class:`Guard` s on their states (method
  ``divergence_guards(speed_limit)``, ``speed_limit`` in m/s): a quantity ``x[a]`` or
  ``x[a] − x[b]`` with its physical range. After every accepted step both integrator families
  (the compiled ones through the ``guard`` array, SciPy's in :func:`check_guards`) check them;
  a quantity out of its range ends the run as failed with a message naming the quantity, its
  value, the time and the likely cause. The checks only read the state: a run that stays in
  range takes exactly the steps it took without them.
* **Stop requests.** The compiled integrators run without the GIL and poll ``ctl[0]`` at every
  accepted step (one load; the steps do not change): :func:`run_watched` runs them in a worker
  thread while the calling thread waits, so that a Ctrl-C (``KeyboardInterrupt`` in the main
  thread) or the wall-clock budget ``solver.max_wall_time`` sets the flag and the integrator
  returns what it computed, with status ``"interrupted"`` or ``"failed"``.
* **Evaluation budget.** :func:`evaluation_budget`: unless ``solver.max_evaluations`` fixes it,
  the number of right-hand-side evaluations allowed grows with the horizon, the number of
  integration segments (restarts at sample instants) and the number of states (Jacobian
  columns), so that a run that crawls stops after seconds of wall time whatever its size.
  A compiled run whose pace so far would need more than :data:`PACE_MARGIN` times its budget
  is stopped as soon as it has used :data:`PACE_MIN_FRACTION` of it (:func:`pace_exceeded`,
  checked by the waiting thread): it could not finish, and waiting for the whole budget took
  a minute of wall time on the hardware-like loops.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = ["Guard", "loop_guards", "guard_array", "check_guards", "guard_message", "evaluation_budget",
           "run_watched", "STOP_INTERRUPT", "STOP_WALL_TIME", "STOP_PACE", "EVALUATIONS_PER_SECOND", "EVALUATIONS_BASE",
           "pace_exceeded", "pace_message", "STOP_ALL"]

#: ctl[0] values: why the caller asked a compiled integrator to stop
STOP_INTERRUPT = 1.0
STOP_WALL_TIME = 2.0
STOP_PACE = 3.0
#: Set by an interrupted batch (:func:`uwsnake.batch.run_cells`): every compiled run still going in
#: any thread stops at its next accepted step as if Ctrl-C had reached it (status "interrupted").
STOP_ALL = threading.Event()

#: the scaled evaluation budget: base + per simulated second + per segment (see evaluation_budget)
EVALUATIONS_BASE = 200_000
EVALUATIONS_PER_SECOND = 20_000
EVALUATIONS_PER_SEGMENT = 100


@dataclass(frozen=True)
class Guard:
    """A quantity of a block's state that must stay in ``[lo, hi]``.

    ``state`` (and ``minus``, if given) are names of the block's states: the quantity is
    ``x[state]`` or ``x[state] − x[minus]``. ``quantity`` names it for the message (e.g.
    ``"joint angle phi_3 = theta_4 - theta_3"``), ``unit`` is its unit and ``cause`` the likely
    cause of leaving the range.
    """

    state: str
    lo: float
    hi: float
    quantity: str
    unit: str
    cause: str
    minus: str | None = None


@dataclass(frozen=True)
class _LoopGuard:
    a: int
    b: int
    guard: Guard


def loop_guards(loop, speed_limit_bl: float) -> list[_LoopGuard]:
    """The guards every block of ``loop`` declares, on the loop's state vector.

    ``speed_limit_bl`` (body lengths per second) is handed to each block's
    ``divergence_guards``; ``inf`` turns every guard off."""
    if not math.isfinite(speed_limit_bl):
        return []
    names = {n: i for i, n in enumerate(loop.state_names)}
    out = []
    for b in getattr(loop, "blocks", ()):
        fn = getattr(b, "divergence_guards", None)
        if fn is None:
            continue
        for g in fn(speed_limit_bl):
            a = names[f"{b.name}.{g.state}"]
            m = names[f"{b.name}.{g.minus}"] if g.minus is not None else -1
            out.append(_LoopGuard(a, m, g))
    return out


def guard_array(guards: Sequence[_LoopGuard]) -> np.ndarray:
    """The ``(k, 4)`` array ``[a, b, lo, hi]`` the compiled integrators check (b = −1: none)."""
    arr = np.zeros((len(guards), 4))
    for k, g in enumerate(guards):
        arr[k] = (g.a, g.b, g.guard.lo, g.guard.hi)
    return arr


def _value(g: _LoopGuard, y) -> float:
    return float(y[g.a] - (y[g.b] if g.b >= 0 else 0.0))


def check_guards(guards: Sequence[_LoopGuard], y) -> _LoopGuard | None:
    """The first guard whose quantity in state ``y`` is out of range (``None``: all in range)."""
    for g in guards:
        v = _value(g, y)
        if v < g.guard.lo or v > g.guard.hi:
            return g
    return None


def guard_message(guards: Sequence[_LoopGuard], y, t: float) -> str:
    """The message of a run a guard stopped: the quantity, its value, its range, time, cause."""
    g = check_guards(guards, y)
    if g is None:                               # cannot happen: the integrator saw one
        return f"a guarded quantity left its range at t = {t:.6g} s"
    gd = g.guard
    rng = (f"|.| <= {gd.hi:.4g}" if gd.lo == -gd.hi else f"[{gd.lo:.4g}, {gd.hi:.4g}]")
    return (f"diverged at t = {t:.6g} s: {gd.quantity} = {_value(g, y):.4g} {gd.unit} left its range "
            f"{rng} {gd.unit}; {gd.cause}")


def evaluation_budget(solver, *, duration: float, n_segments: int, n_states: int) -> int:
    """Right-hand-side evaluations a run may use: ``solver.max_evaluations`` when given, else

    ``EVALUATIONS_BASE + EVALUATIONS_PER_SECOND · duration + n_segments · (EVALUATIONS_PER_SEGMENT
    + 2 · n_states)``

    — healthy built-in runs use 40–2 000 evaluations per simulated second and a few (plus one
    Jacobian, ``n_states`` evaluations, for BDF) per restart; the budget is about a hundred times
    that, reached within seconds of wall time by a run whose steps have collapsed."""
    if solver.max_evaluations is not None:
        return int(solver.max_evaluations)
    return int(EVALUATIONS_BASE + EVALUATIONS_PER_SECOND * max(duration, 0.0)
               + max(n_segments, 1) * (EVALUATIONS_PER_SEGMENT + 2 * n_states))


#: the pace check: once this fraction of the evaluation budget is used, a run on a pace to need
#: more than PACE_MARGIN budgets is stopped (healthy runs use 10-300 times less than one budget)
PACE_MIN_FRACTION = 0.05
PACE_MARGIN = 4.0


def pace_exceeded(info, t_start: float, t_final: float, max_rhs: int) -> bool:
    """Whether a compiled run (``info = [filled, t reached, n_rhs, status]``) that has used at
    least :data:`PACE_MIN_FRACTION` of its budget ``max_rhs`` would need, at its pace so far,
    more than :data:`PACE_MARGIN` budgets to reach ``t_final``."""
    used = float(info[2]) / max(max_rhs, 1)
    if used < PACE_MIN_FRACTION or not t_final > t_start:
        return False
    done = (float(info[1]) - t_start) / (t_final - t_start)
    return used > PACE_MARGIN * done


def pace_message(solver, t: float, n_rhs: int, max_rhs: int, t_start: float, t_final: float) -> str:
    """The message of a run :func:`pace_exceeded` stopped: the time, the pace, the projection."""
    done = max(t - t_start, 0.0)
    need = n_rhs * (t_final - t_start) / done if done > 0 else math.inf
    what = ("solver.max_evaluations" if solver.max_evaluations is not None else
            "the budget scaled with the horizon and the restarts; solver.max_evaluations sets another")
    return (f"solver {solver.method} stopped at t = {t:.6g} s after {n_rhs} evaluations, "
            f"{done / max(n_rhs, 1):.2g} s of simulated time per evaluation: at this pace the run would need "
            f"about {need:.2g} evaluations, more than {PACE_MARGIN:g} times its budget of {max_rhs} ({what}); "
            "its steps became so small that the run cannot finish (a stiff loop: try method = \"BDF\"; or gains, "
            "rates or sample periods far out of range: check the parameters)")


def run_watched(fn: Callable[[], int], ctl: np.ndarray, max_wall_time: float, *,
                on_wait: Callable[[], None] | None = None) -> tuple[int, float | None]:
    """Run ``fn()`` (a nogil compiled integrator polling ``ctl[0]``) in a worker thread.

    The calling thread waits. A ``KeyboardInterrupt`` while it waits (Ctrl-C, in the main
    thread) sets ``ctl[0] = STOP_INTERRUPT``; a second one while the worker is still running
    (e.g. compiling, before its first poll) is re-raised. Once the worker has set ``ctl[1]``
    (the compiled run began: compilation is not counted) and ``max_wall_time`` seconds have
    passed, ``ctl[0] = STOP_WALL_TIME``. Returns ``(fn's return value, elapsed wall time of the
    compiled run)``; an exception of ``fn`` is re-raised here. ``on_wait()`` (e.g. a progress bar
    reading the time the integrator has reached) is called after every wait of at most 50 ms.
    """
    box: dict = {}
    done = threading.Event()

    def work():
        try:
            box["r"] = fn()
        except BaseException as exc:           # noqa: BLE001 - handed to the caller
            box["e"] = exc
        finally:
            done.set()

    threading.Thread(target=work, name="uwsnake-integrator", daemon=True).start()
    began = None
    interrupts = 0
    while not done.is_set():
        wait = 0.05 if began is None else min(0.05, max(1e-3, max_wall_time - (time.perf_counter() - began)))
        try:
            done.wait(wait)
        except KeyboardInterrupt:
            interrupts += 1
            if interrupts > 1 and not done.is_set():
                raise
            ctl[0] = STOP_INTERRUPT
            continue
        if STOP_ALL.is_set() and ctl[0] == 0.0:
            ctl[0] = STOP_INTERRUPT
        if on_wait is not None:
            on_wait()
        if began is None and ctl[1] != 0.0:
            began = time.perf_counter()
        if began is not None and ctl[0] == 0.0 and time.perf_counter() - began > max_wall_time:
            ctl[0] = STOP_WALL_TIME
    if "e" in box:
        raise box["e"]
    return box["r"], (None if began is None else time.perf_counter() - began)
