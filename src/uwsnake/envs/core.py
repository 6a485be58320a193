"""The compiled stepping shared by every environment (docs/envs.md).

:class:`LoopStepper` fuses a closed loop once (:func:`uwsnake.sim.fuse.fuse`) and advances it one
control period at a time with the compiled integrator of the fused module (``integrate`` for
RK45, ``integrate_bdf`` for BDF): one compiled call per period, no Python in between. An action is
written into the loop's parameter vector (the values of a :class:`~uwsnake.envs.blocks.HeldCommand`)
or, for a state that holds a command (the compensator (4.2)), into the state, before the call.

:class:`BatchStepper` does the same for B robots of one structure in one compiled call per
worker thread: a generated ``nogil`` function loops over its robots and calls the fused
module's integrator for each, so the threads run in parallel without the GIL (as
:meth:`~uwsnake.sim.fuse.FusedLoop.simulate_batch`).
"""

from __future__ import annotations

import os
import threading
import time
import weakref
from collections import deque
from typing import Any

import numpy as np

from ..scenarios.reader import ScenarioError
from ..sim.blocks import ClosedLoop
from ..sim.fuse import FusedLoop, fuse, integrator_args, integrator_call_source, solver_settings, unfusable_reason
from ..sim.kernel import compile_source
from ..sim.simulate import SolverOptions

__all__ = ["LoopStepper", "BatchStepper", "EnvConfigError", "STATUS"]

#: The integrators' status codes.
STATUS = {0: "ok", 1: "step size too small", 2: "non-finite state", 3: "non-finite derivative",
          4: "too many evaluations", -1: "a kernel raised"}


#: The compiled integrators of a fused module an environment can step with (solver.method -> function).
COMPILED_METHODS = {"RK45": "integrate", "BDF": "integrate_bdf", "ROS34PW2": "integrate_ros"}


class EnvConfigError(ScenarioError):
    """A bad environment option: one line naming the option, the value and what is allowed."""


class LoopStepper:
    """One robot's fused loop, advanced one control period per :meth:`advance`.

    Attributes
    ----------
    fused : FusedLoop
    params : ndarray
        The fused parameter vector (write actions into it).
    x, z : ndarray
        Continuous and discrete state at :attr:`t`.
    """

    def __init__(self, loop: ClosedLoop, solver: SolverOptions, dt: float) -> None:
        reason = unfusable_reason(loop)
        if reason is not None:
            raise EnvConfigError(f"the environment's loop cannot be compiled: {reason}")
        if solver.method not in COMPILED_METHODS:
            raise EnvConfigError(f"option solver.method = {solver.method!r}: an environment steps with a compiled "
                                 f"integrator, one of {', '.join(map(repr, COMPILED_METHODS))}")
        self.loop = loop
        self.fused: FusedLoop = fuse(loop)
        self.module = self.fused.module
        self.integrate = getattr(self.module, COMPILED_METHODS[solver.method])
        self.solver = solver
        self.dt = float(dt)
        self.params = self.fused.params.copy()
        self._settings = solver_settings(solver)
        n, nz = len(loop.state_names), len(loop.discrete_state_names)
        from ..sim.guards import evaluation_budget, guard_array, loop_guards
        self._max_rhs = evaluation_budget(solver, duration=self.dt, n_segments=1, n_states=n)   # per period
        self._ctl = np.zeros(2)                 # the integrators' stop flag (never set: a period is short)
        self._guard = guard_array(loop_guards(loop, solver.divergence_speed))   # divergence ends the episode
        self._X = np.empty((2, n))
        self._Z = np.empty((2, nz))
        self._seg = np.zeros(2)
        self._seg_due = np.full(1, -1, dtype=np.int64)
        self._due = np.zeros((1, 1), dtype=np.bool_)
        # info[4:]: what the integrator carries from one period to the next (RK45: the proposed step;
        # ROS34PW2: the step and the kept Jacobian; all 0 after a reset: start afresh); BDF restarts
        from ..sim.rosenbrock import ros_carry_size
        self._info = np.zeros({"RK45": 5, "ROS34PW2": ros_carry_size(n)}.get(solver.method, 4))
        self._tv = np.zeros(1)                  # t, in an array so that a BatchStepper can advance it compiled
        self._ylast = np.zeros(n)
        self._ext = np.zeros(1)
        self._s = np.empty(max(self.fused.layout.n_signals, 1))
        self._g = np.empty(max(self.fused.layout.n_gather, 1))
        self._x0 = np.array(loop.initial_state(), dtype=np.float64)       # built once: a reset copies them
        self._z0 = np.array(loop.initial_discrete_state(), dtype=np.float64)
        self._packed: tuple | None = None
        self.reset()

    def reset(self, params: np.ndarray | None = None) -> None:
        """Back to the loop's initial state at t = 0 (``params``: another parameter vector of the
        structure). The arrays are overwritten in place (a :class:`BatchStepper` holds views of them)."""
        if params is not None:
            self.params[:] = params
        self.t = 0.0
        self._info[4:] = 0.0                    # a new episode: nothing carried in
        if not hasattr(self, "x"):
            self.x = np.empty(len(self.loop.state_names))
            self.z = np.empty(len(self.loop.discrete_state_names))
        self.x[:] = self._x0
        self.z[:] = self._z0

    def advance(self) -> int:
        """Integrate over [t, t + dt] with the parameters and state as they are; returns the status."""
        t0 = self.t
        t1 = t0 + self.dt
        seg = self._seg
        seg[0] = t0
        seg[1] = t1
        X = self._X
        X[0] = self.x
        self._Z[0] = self.z
        args = self._packed
        if (args is None or args[0] is not self.x or args[1] is not self.z or args[2] is not self.params
                or args[14] is not self._info):
            args = self._packed = integrator_args(      # packed once (again if a BatchStepper took the rows)
                x0=self.x, z=self.z, p=self.params, ext=self._ext, seg_t=seg, seg_due=self._seg_due,
                due_table=self._due, t_grid=seg, X=X, Z=self._Z, max_rhs=self._max_rhs, info=self._info,
                y_last=self._ylast, ctl=self._ctl, guard=self._guard, **self._settings)
        try:
            code = self.integrate(*args)
        except Exception:                       # a kernel found its input outside its domain
            code = -1
        if code == 0:
            self.x[:] = X[1]
        self.t = t1
        return int(code)

    @property
    def t(self) -> float:
        """The time of :attr:`x` (s)."""
        return float(self._tv[0])

    @t.setter
    def t(self, value: float) -> None:
        self._tv[0] = value

    def signal_index(self, name: str) -> slice:
        o, n = self.fused.layout.signals[name]
        return slice(o, o + n)

    def evaluate_signals(self) -> np.ndarray:
        """The signal buffer at (t, x, z) (read it with :meth:`signal_index`)."""
        self.module.signals(self.t, self.x, self.z, self.params, self._ext, self._s, self._g)
        return self._s

    def state_index(self, name: str) -> int:
        return self.loop.state_names.index(name)


_BATCH_SOURCE = '''
import numpy as np
from uwsnake.sim.kernel import njit, cached_module
integrate = cached_module({module!r}).{integrator}
signals = cached_module({module!r}).signals


@njit(nogil=True)
def batch_signals(X, Z, P, ext, T, idx, S):
    """The signals ``idx`` of every robot at its (T[r], X[r], Z[r]) into S (B, len(idx))."""
    s = np.empty({ns})
    g = np.empty({ng})
    for r in range(X.shape[0]):
        signals(T[r], X[r], Z[r], P[r], ext, s, g)
        for c in range(idx.shape[0]):
            S[r, c] = s[idx[c]]


@njit(nogil=True)
def cost_bounds(info, skip, fixed, fractions, bounds):
    """Contiguous pieces of about the given cumulative cost fractions: robot r costs info[r, 2] + fixed
    (its right-hand sides of the previous period), 0 if skip[r]; bounds[k] = the first robot whose
    cumulative cost exceeds fractions[k - 1] of the total (bounds[0] = 0, bounds[-1] = B)."""
    B = info.shape[0]
    total = 0.0
    for r in range(B):
        if not skip[r]:
            total += info[r, 2] + fixed
    bounds[0] = 0
    k = 0
    acc = 0.0
    for r in range(B):
        if not skip[r]:
            acc += info[r, 2] + fixed
        while k < fractions.shape[0] and acc >= fractions[k] * total:
            k += 1
            bounds[k] = r + 1
    while k < fractions.shape[0]:
        k += 1
        bounds[k] = B
    bounds[fractions.shape[0] + 1] = B


@njit(nogil=True)
def batch_advance(lo, hi, X, Z, P, ext, T, dt, seg_due, due, Xo, Zo, rtol, atol, max_step, max_rhs, info, ylast,
                  codes, ctl, guard, skip, idx, S):
    """Advance robots lo..hi-1 over [T[r], T[r] + dt]: rows of X updated in place, T[r] += dt, codes[r] the
    status; a robot with skip[r] (its episode ended: it is reset next) is left as it is, status 0. Then the
    signals ``idx`` of each advanced robot at its new (T[r], X[r], Z[r]) into S[r] (as batch_signals; none if
    idx is empty)."""
    seg = np.empty(2)
    s = np.empty({ns})
    g = np.empty({ng})
    for r in range(lo, hi):
        if skip[r]:
            codes[r] = 0
            continue
        seg[0] = T[r]
        seg[1] = T[r] + dt
        for i in range(X.shape[1]):
            Xo[r, 0, i] = X[r, i]
        code = {call}
        codes[r] = code
        if code == 0:
            for i in range(X.shape[1]):
                X[r, i] = Xo[r, 1, i]
        T[r] = seg[1]
        if idx.shape[0] > 0:
            signals(T[r], X[r], Z[r], P[r], ext, s, g)
            for c in range(idx.shape[0]):
                S[r, c] = s[idx[c]]
'''


class BatchStepper:
    """The loops of B environments of one structure, advanced together: one compiled ``nogil``
    call per worker thread (each call loops over its robots in compiled code).

    The steppers' ``params``, ``x`` and ``z`` become rows of the batch arrays (views), so each
    environment writes its action and reads its state as it does alone.

    With ``workers`` > 1 threads, :meth:`advance` cuts the robots into contiguous pieces of
    predicted cost (each robot's right-hand-side count of its previous period, ``info[r, 2]``,
    plus a fixed overhead; a robot flagged in :attr:`skip` costs nothing): large pieces at both
    ends, finer towards the middle. The calling thread takes pieces from the front, the pool's
    threads (one hand-off each) from the back, until none is left, so the threads meet near the
    middle on an idle machine and a thread slowed by another process leaves its work to the
    others. Each robot's integration depends only on its own row, so the split changes no
    result, only the time (docs/envs.md, "Speed").
    """

    #: the predicted cost of a robot-period beyond its right-hand sides (in right-hand sides)
    FIXED_COST = 4.0

    def __init__(self, steppers, workers: int | None = None) -> None:
        first = steppers[0]
        src = first.fused.source
        for st in steppers[1:]:
            if st.fused.source != src or st.dt != first.dt or st.solver != first.solver:
                raise ValueError("BatchStepper: every environment must have the same loop structure, "
                                 "control period and solver")
        integrator = COMPILED_METHODS[first.solver.method]
        lay = first.fused.layout
        call = integrator_call_source("integrate", x0="X[r]", z="Z[r]", p="P[r]", ext="ext", seg_t="seg",
                                      seg_due="seg_due", due_table="due", t_grid="seg", X="Xo[r]", Z="Zo[r]",
                                      rtol="rtol", atol="atol", max_step="max_step", max_rhs="max_rhs",
                                      info="info[r]", y_last="ylast[r]", ctl="ctl", guard="guard")
        self.module = compile_source(_BATCH_SOURCE.format(module=first.module.__name__, integrator=integrator,
                                                          ns=max(lay.n_signals, 1), ng=max(lay.n_gather, 1),
                                                          call=call),
                                     prefix="envbatch")
        self.steppers = list(steppers)
        B = self.B = len(steppers)
        n, nz = first.x.size, first.z.size
        self.params = np.stack([st.params for st in steppers])
        self.x = np.stack([st.x for st in steppers])
        self.z = np.stack([st.z for st in steppers]).reshape(B, nz)
        self.t = np.array([st.t for st in steppers])
        self._info = np.stack([st._info for st in steppers])     # info[r, 4]: robot r's carried step
        for r, st in enumerate(steppers):
            st.params, st.x, st.z = self.params[r], self.x[r], self.z[r]
            st._tv, st._info = self.t[r:r + 1], self._info[r]
        self.skip = np.zeros(B, dtype=np.bool_)
        self.dt = first.dt
        self._Xo = np.empty((B, 2, n))
        self._Zo = np.empty((B, 2, nz))
        self._ylast = np.zeros((B, n))
        self.codes = np.zeros(B, dtype=np.int64)
        self._seg_due = np.full(1, -1, dtype=np.int64)
        self._due = np.zeros((1, 1), dtype=np.bool_)
        self._ext = np.zeros(1)
        st0 = first._settings
        self._args = (st0["rtol"], st0["atol"], st0["max_step"], first._max_rhs)
        self._ctl = np.zeros(2)                                # one stop flag for the batch
        self._guard = first._guard                             # the first robot's ranges (wide: body lengths/s)
        self.workers = max(1, min(B, workers or os.cpu_count() or 1))
        self._pool = [_PieceWorker(self) for _ in range(self.workers - 1)] if self.workers > 1 else None
        self._finalizer = weakref.finalize(self, _stop_workers, self._pool or [])   # once, on close() or collection
        self._sig_idx = np.zeros(0, dtype=np.int64)          # advance_signals: none by default
        self._sig_out = np.zeros((B, 1))
        # cumulative-cost cuts: from each end, halves of what is left, PIECES_PER_END pieces per end
        half = 0.5 * (1.0 - 0.5 ** np.arange(1, self.PIECES_PER_END))
        self._fractions = np.concatenate([half, [0.5], 1.0 - half[::-1]])
        self._bounds = np.zeros(len(self._fractions) + 2, dtype=np.int64)

    #: pieces taken from each end of the batch per period (the finest is 2^-PIECES_PER_END of the cost)
    PIECES_PER_END = 5

    def _run(self, lo: int, hi: int) -> None:
        self.module.batch_advance(lo, hi, self.x, self.z, self.params, self._ext, self.t, self.dt, self._seg_due,
                                  self._due, self._Xo, self._Zo, *self._args, self._info, self._ylast, self.codes,
                                  self._ctl, self._guard, self.skip, self._sig_idx, self._sig_out)

    def pieces(self) -> list[tuple[int, int]]:
        """This period's pieces ``(lo, hi)`` in order (see the class docstring)."""
        self.module.cost_bounds(self._info, self.skip, self.FIXED_COST, self._fractions, self._bounds)
        b = self._bounds.tolist()
        return [(lo, hi) for lo, hi in zip(b[:-1], b[1:]) if hi > lo]

    def _take(self, pieces, front: bool) -> None:
        take = pieces.popleft if front else pieces.pop       # atomic under the GIL: a piece is run once
        while True:
            try:
                lo, hi = take()
            except IndexError:
                return
            self._run(lo, hi)

    def advance(self) -> np.ndarray:
        """Advance every robot one period from its own time (:attr:`t`, shared with the steppers) except those
        flagged in :attr:`skip`; returns the status codes (B,)."""
        if self._pool is None:
            self._run(0, self.B)
            return self.codes
        pieces = deque(self.pieces())
        for w in self._pool:                      # one hand-off per thread: it takes pieces from the back
            w.start_taking(pieces)
        try:
            self._take(pieces, True)
        finally:                                  # the threads are done with the arrays before anything else
            for w in self._pool:
                w.wait()
        return self.codes

    def advance_signals(self, idx: np.ndarray, out: np.ndarray) -> None:
        """Let :meth:`advance` also evaluate the signal-buffer entries ``idx`` of every robot it advanced, at its
        new time and state, into the rows of ``out`` (B, len(idx), C-contiguous), in the worker threads (as
        :meth:`signals` after :meth:`advance` would; robots skipped keep their rows)."""
        self._sig_idx = np.ascontiguousarray(idx, dtype=np.int64)
        self._sig_out = out

    def signals(self, idx: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The signal-buffer entries ``idx`` of every robot at its current time and state (one compiled call)."""
        self.module.batch_signals(self.x, self.z, self.params, self._ext, self.t, idx, out)
        return out

    def close(self) -> None:
        self._finalizer()
        self._pool = None


class _PieceWorker:
    """A thread of a :class:`BatchStepper` that, on each hand-off, takes pieces from the back of the
    period's queue until none is left. The hand-off and the completion are two locks used as
    signals (cheaper than a future); the caller, done with its own pieces, waits for a thread by
    yielding for a short while (the thread is then on its last piece) before it blocks."""

    #: yields (each a sched_yield, the GIL released) before the caller blocks on a thread's completion
    SPIN = 200

    def __init__(self, stepper: "BatchStepper") -> None:
        self._stepper = weakref.ref(stepper)
        self._go = threading.Lock()
        self._go.acquire()
        self._done = threading.Lock()
        self._done.acquire()
        self.finished = True
        self.error: BaseException | None = None
        self.stop = False
        self._pieces: deque | None = None
        self._thread = threading.Thread(target=self._loop, name="uwsnake-batch", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while True:
            self._go.acquire()
            if self.stop:
                return
            stepper = self._stepper()
            try:
                if stepper is not None:
                    stepper._take(self._pieces, False)
            except BaseException as exc:          # handed to the caller by wait()
                self.error = exc
            finally:
                stepper = None                    # no reference kept while waiting: the batch can be collected
            self._pieces = None
            self.finished = True
            self._done.release()

    def start_taking(self, pieces: deque) -> None:
        self._pieces = pieces
        self.finished = False
        self._go.release()

    def wait(self) -> None:
        for _ in range(self.SPIN):
            if self.finished:
                break
            time.sleep(0)
        self._done.acquire()
        if self.error is not None:
            exc, self.error = self.error, None
            raise exc


def _stop_workers(workers) -> None:
    for w in workers:
        w.stop = True
        w._go.release()
