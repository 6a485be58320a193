"""Fuse a diagram of kernel blocks into one compiled right-hand side (DESIGN.md §3, "A diagram compiles").

A :class:`~uwsnake.sim.blocks.ClosedLoop` knows its evaluation order and, when every block
declares its output shapes, every port size. :func:`fuse` turns that into Python source for one
module of compiled functions and imports it (the file is written once to the cache directory, so
numba's cache keeps the machine code across processes):

``signals(t, x, z, p, ext, s, g)``
    every block's outputs in evaluation order into the signal buffer ``s`` (external inputs of a
    sub-diagram first, then each block's outputs, contiguous); ``g`` is scratch where each
    block's inputs are gathered before its kernel is called.
``rhs(t, x, z, p, ext, s, g, dx)``
    ``signals`` then every stateful block's derivative kernel: the fused right-hand side.
``update(t, x, z, p, ext, s, g, due)``
    the discrete updates of the sampled blocks flagged in ``due``, in evaluation order, each
    seeing the signals as updated so far (a sampled controller reads the sample its sampled
    sensor took at the same instant); ``z`` is updated in place.
``log_grid(t, X, Z, p, ext, idx, S)``
    ``signals`` on every row of an output grid, the columns ``idx`` kept: logging from the kernels.
``integrate(...)``
    (closed loops only) the compiled Dormand–Prince 5(4) integrator: SciPy's ``RK45`` step
    control, error norm and dense output, restarted at every breakpoint and sample instant, with
    the discrete updates applied at the sample instants inside the compiled loop — the solver
    never hands control back to Python. A restart re-evaluates the derivative and, after the
    first segment, starts from the step proposed before the segment end (at most half the
    segment) instead of SciPy's initial-step selection (docs/kernels.md, "Restarts"); within a
    segment the steps are SciPy's. Both integrators poll a stop flag and check the divergence
    guards after every accepted step (:mod:`uwsnake.sim.guards`), reading only: the steps are
    those of an unguarded run.

``p`` is the concatenation of the blocks' parameter vectors. The generated source depends only on
the structure (block kinds, port sizes), not on parameter values, so runs that differ only in
parameters share one compiled module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import RK45

from .blocks import ClosedLoop
from .guards import (STOP_INTERRUPT, STOP_PACE, evaluation_budget, guard_array, guard_message, loop_guards,
                     pace_exceeded, pace_message, run_watched)
from .kernel import (KernelBlock, NUMBA_AVAILABLE, compile_source, function_reference, package_fingerprint,
                     shape_size)

__all__ = ["fuse", "unfusable_reason", "FusedLoop", "Layout", "diagram_source", "parameter_vector", "INTEGRATOR_ARGS",
           "INTEGRATOR_FUNCTIONS", "integrator_args", "integrator_call_source", "solver_settings", "BatchPlan",
           "run_watched_batch"]

#: The positional arguments of a fused module's compiled integrators (``integrate``,
#: ``integrate_bdf``, ...), in order. :func:`integrator_args` and :func:`integrator_call_source`
#: are the only places that spell the order out: FusedLoop.simulate, simulate_batch and the
#: environments' steppers (uwsnake.envs.core) all pack their calls through them.
INTEGRATOR_ARGS = ("x0", "z", "p", "ext", "seg_t", "seg_due", "due_table", "t_grid", "X", "Z", "rtol", "atol",
                   "max_step", "max_rhs", "info", "y_last", "ctl", "guard")


def solver_settings(solver) -> dict[str, float]:
    """``rtol`` (floored at 100 machine epsilons, as SciPy does), ``atol`` and ``max_step`` of
    ``solver`` (a :class:`~uwsnake.sim.simulate.SolverOptions`) as the integrators take them."""
    return {"rtol": max(float(solver.rtol), 100 * np.finfo(float).eps), "atol": float(solver.atol),
            "max_step": float(solver.max_step)}


#: the compiled integrator of each compiled solver method (sim/fuse.py, sim/stiff.py,
#: sim/rosenbrock.py, sim/radau.py), all with the arguments :data:`INTEGRATOR_ARGS`
INTEGRATOR_FUNCTIONS = {"RK45": "integrate", "BDF": "integrate_bdf", "ROS34PW2": "integrate_ros",
                        "RADAU5": "integrate_radau"}


def integrator_args(**kw) -> tuple:
    """The positional argument tuple of a compiled integrator call from keywords named as in
    :data:`INTEGRATOR_ARGS` (every one required, no other accepted)."""
    if kw.keys() != set(INTEGRATOR_ARGS):
        missing = [k for k in INTEGRATOR_ARGS if k not in kw]
        extra = sorted(set(kw) - set(INTEGRATOR_ARGS))
        raise TypeError(f"integrator_args: missing {missing}, unknown {extra}")
    return tuple(kw[k] for k in INTEGRATOR_ARGS)


def integrator_call_source(fn: str, **exprs: str) -> str:
    """Source text of a call of the compiled integrator ``fn`` with the argument expressions
    ``exprs`` (keywords as :func:`integrator_args`), for generated code."""
    return f"{fn}({', '.join(integrator_args(**exprs))})"


def unfusable_reason(loop: ClosedLoop) -> str | None:
    """Why ``loop`` cannot be fused into compiled code (``None`` when it can)."""
    if not NUMBA_AVAILABLE:
        return "numba is not installed"
    if not isinstance(loop, ClosedLoop):
        return f"not a ClosedLoop but {type(loop).__name__}"
    for b in loop.blocks:
        if not isinstance(b, KernelBlock):
            return f"block {b.name!r} ({type(b).__name__}) has no compiled kernel"
        reason = b.unfusable_reason()
        if reason is not None:
            return f"block {b.name!r}: {reason}"
    if loop.signal_shapes is None:
        return "a block does not declare its output shapes"
    return None


@dataclass(frozen=True)
class Layout:
    """Where everything of a diagram sits in the flat arrays of the fused functions."""

    signals: dict[str, tuple[int, int]]        # name -> (offset, size) in s
    n_signals: int
    n_gather: int
    params: dict[str, tuple[int, int]]         # block -> (offset, size) in p
    n_ext: int
    #: the shared terms (sim.kernel.Term), one per distinct (function, parameters, signal):
    #: (offset, size) of its values in s (after the signals), (offset, size) of its parameters in p
    #: (after the blocks'), and the signal it is evaluated at
    terms: tuple[tuple[int, int, int, int, str], ...] = ()
    #: (law, model) block pairs whose torques the right-hand side skips (sim.kernel.Command)
    commanded: tuple[tuple[str, str], ...] = ()


def _ref(fn, alias: str, imports: list[str]) -> str:
    mod, name = function_reference(fn)
    if mod.startswith("uwsnake_"):             # a generated kernel module in the cache directory
        imports.append(f"{alias} = cached_module({mod!r}).{name}")
    else:
        imports.append(f"from {mod} import {name} as {alias}")
    return alias


def _plan(loop: ClosedLoop):
    """The blocks' resolved kernels, the loop's shared terms ``[(Term, signal)]`` and each block's
    uses of them (indices into the terms, in its ``Kernel.terms`` order)."""
    ins, outs = loop.input_signals, loop.output_signals
    kernels = {b.name: b.compiled() for b in loop.blocks}
    # Shared terms (docs/kernels.md, "Shared terms"): every use of a Term by a block, resolved to the
    # loop signal it is evaluated at; uses with the same function, parameter values and signal are one
    # term, evaluated once in `signals` (right after the signal is produced), its values kept in s
    # after the signals and appended to each user's u after its inputs.
    term_index: dict[tuple, int] = {}
    terms: list[tuple[Any, str]] = []
    uses: dict[str, list[int]] = {}
    for b in loop.blocks:
        uses[b.name] = []
        for term in kernels[b.name].terms:
            at = (ins(b.name)[b.input_names.index(term.at)] if term.at in b.input_names
                  else outs(b.name)[b.output_names.index(term.at)])
            key = term.key(at)
            if key not in term_index:
                term_index[key] = len(terms)
                terms.append((term, at))
            uses[b.name].append(term_index[key])
    return kernels, terms, uses


def _commanded(loop: ClosedLoop, kernels) -> dict[str, str]:
    """``{law: model}``: the joint laws whose torques the fused right-hand side may skip (their
    :class:`~uwsnake.sim.kernel.Command`): the law's one output feeds nothing but the ``u`` input of
    a model whose kernel has ``commanded_derivatives``, whose parameters are the ones the law was
    built for and whose ``plant_state`` is the state the law reads. Then ``model(law(x))`` is the
    model's commanded form of the law's accelerations (docs/kernels.md, "Commanded accelerations")."""
    ins, outs = loop.input_signals, loop.output_signals
    readers: dict[str, list[tuple[Any, str]]] = {}
    for b in loop.blocks:
        for port, s in zip(b.input_names, ins(b.name)):
            readers.setdefault(s, []).append((b, port))
    pairs: dict[str, str] = {}
    for law in loop.blocks:
        cmd = kernels[law.name].command
        if cmd is None or len(law.output_names) != 1 or cmd.state_input not in law.input_names:
            continue
        users = readers.get(outs(law.name)[0], [])
        if len(users) != 1:
            continue
        model, port = users[0]
        km = kernels[model.name]
        if (port != "u" or km.commanded_derivatives is None or not model.state_names
                or "plant_state" not in model.output_names
                or ins(law.name)[law.input_names.index(cmd.state_input)]
                != outs(model.name)[model.output_names.index("plant_state")]
                or km.params.shape != cmd.model_params.shape or not np.array_equal(km.params, cmd.model_params)):
            continue
        pairs[law.name] = model.name
    return pairs


def _parameters(loop: ClosedLoop, kernels, terms) -> np.ndarray:
    """The fused parameter vector: the blocks' in ``loop.blocks`` order, then the shared terms'."""
    parts = [kernels[b.name].params for b in loop.blocks] + [term.params for term, _ in terms]
    return np.concatenate(parts) if parts else np.zeros(0)


def parameter_vector(loop: ClosedLoop) -> np.ndarray:
    """The parameter vector of ``loop``'s fused form -- equal to ``fuse(loop).params`` -- without
    generating its source: what :meth:`FusedLoop.simulate_batch` needs per robot when the loops of
    a batch share one structure (generating the source costs ~0.5 ms a loop)."""
    kernels, terms, _ = _plan(loop)
    return _parameters(loop, kernels, terms)


def diagram_source(loop: ClosedLoop, prefix: str = "", *, imports: list[str] | None = None,
                   inline_rhs: bool = True) -> tuple[list[str], Layout, np.ndarray]:
    """Source lines of the fused functions of ``loop`` (names start with ``prefix``), their layout,
    and the parameter vector. ``imports`` collects the import lines of the kernels.

    With ``inline_rhs`` the right-hand side's pass over the diagram (``rhs_signals`` and the
    derivatives in ``rhs``) inlines the block kernels (numba ``inline="always"`` copies of them):
    a call passing arrays costs ~40–90 ns, ~15 % of the complex Chapter 2 rhs, for ~2 s more
    compilation of the structure (docs/kernels.md, "Performance notes"). ``signals``, ``update``
    and ``log_grid`` keep plain calls."""
    imports = [] if imports is None else imports
    shapes = loop.signal_shapes
    sig: dict[str, tuple[int, int]] = {}
    off = 0
    for s in loop.input_names:
        n = shape_size(shapes[s])
        sig[s] = (off, n)
        off += n
    n_ext = off
    ins, outs = loop.input_signals, loop.output_signals      # the loop's signal names of each block's ports
    for b in loop.order:
        for s in outs(b.name):
            n = shape_size(shapes[s])
            sig[s] = (off, n)
            off += n
    kernels, terms, uses = _plan(loop)
    tsig: list[tuple[int, int]] = []
    for term, _ in terms:
        tsig.append((off, term.size))
        off += term.size
    n_sig = off
    gath: dict[str, tuple[int, int]] = {}
    goff = 0
    for b in loop.blocks:
        n = sum(sig[s][1] for s in ins(b.name)) + sum(tsig[i][1] for i in uses[b.name])
        gath[b.name] = (goff, n)
        goff += n
    params: dict[str, tuple[int, int]] = {}
    poff = 0
    for b in loop.blocks:
        n = kernels[b.name].params.size
        params[b.name] = (poff, n)
        poff += n
    tpar: list[tuple[int, int]] = []
    for term, _ in terms:
        tpar.append((poff, term.params.size))
        poff += term.params.size
    p = _parameters(loop, kernels, terms)
    P = prefix
    idx = {b.name: i for i, b in enumerate(loop.blocks)}
    # A block whose inputs lie side by side in s reads them there (s[a:b] as its u): no gather
    # copy, same values (a kernel never writes its inputs, and its inputs are other blocks' outputs).
    direct: dict[str, tuple[int, int]] = {}
    for b in loop.blocks:
        spans = [sig[s] for s in ins(b.name)] + [tsig[i] for i in uses[b.name]]
        if spans and all(spans[i][0] + spans[i][1] == spans[i + 1][0] for i in range(len(spans) - 1)):
            direct[b.name] = (spans[0][0], gath[b.name][1])

    def args(b, out: str) -> str:
        xs, zs = loop.state_slice(b.name), loop.discrete_slice(b.name)
        ga, gn = gath[b.name]
        pa, pn = params[b.name]
        u = f"s[{direct[b.name][0]}:{direct[b.name][0] + gn}]" if b.name in direct else f"g[{ga}:{ga + gn}]"
        return (f"t, x[{xs.start}:{xs.stop}], z[{zs.start}:{zs.stop}], {u}, "
                f"p[{pa}:{pa + pn}], {out}")

    def copy(dst: str, da: int, src_: str, sa: int, n: int) -> list[str]:
        # element by element: numba's slice assignment a[i:j] = b[k:l] costs a temporary copy
        # (it cannot rule out overlap), ~0.1-0.5 us per call, more than most kernels
        if n == 1:
            return [f"    {dst}[{da}] = {src_}[{sa}]"]
        return [f"    for i in range({n}):", f"        {dst}[{da} + i] = {src_}[{sa} + i]"]

    def gather(b, available: set[str] | None) -> list[str]:
        if b.name in direct:
            return []
        lines, ga = [], gath[b.name][0]
        for s in ins(b.name):
            so, sn = sig[s]
            if available is None or s in available:
                lines += copy("g", ga, "s", so, sn)
            ga += sn
        for i in uses[b.name]:
            so, sn = tsig[i]
            if available is None or f"@term {i}" in available:
                lines += copy("g", ga, "s", so, sn)
            ga += sn
        return lines

    def hot(alias: str, inline: bool) -> str:
        """``alias``, or its inlined copy for the right-hand side's pass."""
        if not inline:
            return alias
        imports.append(f"{alias}_i = njit(inline='always')({alias}.py_func)")
        return f"{alias}_i"

    def term_calls(available: set[str], inline: bool = False) -> list[str]:
        lines = []
        for i, (term, at) in enumerate(terms):
            if f"@term {i}" in available or at not in available:
                continue
            f = hot(_ref(term.function, f"{P}t{i}", imports), inline)
            (ao, an), (to, tn), (pa, pn) = sig[at], tsig[i], tpar[i]
            lines += [f"    # shared term {i}: {function_reference(term.function)[1]} at {at}",
                      f"    {f}(t, s[{ao}:{ao + an}], p[{pa}:{pa + pn}], s[{to}:{to + tn}])"]
            available.add(f"@term {i}")
        return lines

    commanded = _commanded(loop, kernels)

    def signals_source(name: str, command: bool, inline: bool) -> list[str]:
        lines = ["@njit", f"def {name}(t, x, z, p, ext, s, g):"]
        if n_ext:
            lines += copy("s", 0, "ext", 0, n_ext)
        available = set(loop.input_names)
        lines += term_calls(available, inline)
        for b in loop.order:
            k = kernels[b.name]
            if command and b.name in commanded:     # the law's accelerations in place of its torques
                f = _ref(k.command.outputs, f"{P}b{idx[b.name]}_cmd", imports)
                lines.append(f"    # {b.name}: {type(b).__name__}, commanded accelerations for {commanded[b.name]}")
            else:
                f = _ref(k.outputs, f"{P}b{idx[b.name]}_out", imports)
                lines.append(f"    # {b.name}: {type(b).__name__}")
            f = hot(f, inline)
            lines += gather(b, available)
            so = sig[outs(b.name)[0]][0] if b.output_names else 0
            sn = sum(sig[s][1] for s in outs(b.name))
            lines.append(f"    {f}({args(b, f's[{so}:{so + sn}]')})")
            available.update(outs(b.name))
            lines += term_calls(available, inline)
        lines.append("    return")
        return lines

    src: list[str] = signals_source(f"{P}signals", False, False)
    models = set(commanded.values())
    # the right-hand side's own pass: the commanded laws write ū where their torques go; kernels inlined
    own_pass = bool(commanded) or inline_rhs
    if own_pass:
        src += ["", ""] + signals_source(f"{P}rhs_signals", True, inline_rhs)
    src += ["", "", "@njit", f"def {P}rhs(t, x, z, p, ext, s, g, dx):",
            f"    {P}{'rhs_signals' if own_pass else 'signals'}(t, x, z, p, ext, s, g)"]
    for b in loop.blocks:
        if not b.state_names:
            continue
        k = kernels[b.name]
        if k.derivatives is None:
            raise ValueError(f"block {b.name!r} has states but its kernel has no derivatives function")
        if b.name in models:
            f = _ref(k.commanded_derivatives, f"{P}b{idx[b.name]}_cder", imports)
        else:
            f = _ref(k.derivatives, f"{P}b{idx[b.name]}_der", imports)
        f = hot(f, inline_rhs)
        xs = loop.state_slice(b.name)
        src += gather(b, None)
        src.append(f"    {f}({args(b, f'dx[{xs.start}:{xs.stop}]')})")
    src.append("    return")
    src += ["", "", "@njit", f"def {P}update(t, x, z, p, ext, s, g, due):"]
    for i, b in enumerate(loop.sampled_blocks):
        k = kernels[b.name]
        if b.discrete_state_names and k.update is None:
            raise ValueError(f"block {b.name!r} has discrete states but its kernel has no update function")
        if not b.discrete_state_names:
            continue
        f = _ref(k.update, f"{P}b{idx[b.name]}_upd", imports)
        zs = loop.discrete_slice(b.name)
        src += [f"    if due[{i}]:", f"        {P}signals(t, x, z, p, ext, s, g)"]
        src += ["    " + line for line in gather(b, None)]
        src += [f"        zn = z[{zs.start}:{zs.stop}].copy()",
                f"        {f}({args(b, 'zn')})"]
        src += ["    " + line for line in copy("z", zs.start, "zn", 0, zs.stop - zs.start)]
    src.append("    return")
    src += ["", "", "@njit", f"def {P}log_grid(t, X, Z, p, ext, idx, S):",
            f"    s = np.empty({max(n_sig, 1)})", f"    g = np.empty({max(goff, 1)})",
            "    for r in range(X.shape[0]):",
            f"        {P}signals(t[r], X[r], Z[r], p, ext, s, g)",
            "        for c in range(idx.shape[0]):",
            "            S[r, c] = s[idx[c]]",
            "    return"]
    layout = Layout(sig, n_sig, goff, params, n_ext,
                    tuple((*tsig[i], *tpar[i], at) for i, (_, at) in enumerate(terms)),
                    tuple(commanded.items()))
    return src, layout, p


_HEADER = '''"""Generated by uwsnake.sim.fuse (do not edit; regenerated when the code changes). The loop's name
is left out on purpose: loops of one structure (any scenario name) share one compiled module.

Blocks (evaluation order): {blocks}
Package fingerprint: {fingerprint}
"""
import math
import numpy as np
from uwsnake.sim.kernel import njit, cached_module
from uwsnake.sim.fuse import RK_C, RK_A, RK_B, RK_E, RK_P
'''

RK_C = np.ascontiguousarray(RK45.C, dtype=np.float64)
RK_A = np.ascontiguousarray(RK45.A, dtype=np.float64)
RK_B = np.ascontiguousarray(RK45.B, dtype=np.float64)
RK_E = np.ascontiguousarray(RK45.E, dtype=np.float64)
RK_P = np.ascontiguousarray(RK45.P, dtype=np.float64)

# The compiled integrator (one per fused module: it calls that module's rhs and update).
_INTEGRATOR = '''

@njit
def _rms(v, scale):
    acc = 0.0
    for i in range(v.shape[0]):
        q = v[i] / scale[i]
        acc += q * q
    return math.sqrt(acc) / math.sqrt(v.shape[0])


@njit
def _pymin(a, b):
    return b if b < a else a


@njit
def _pymax(a, b):
    return b if b > a else a


@njit
def _finite(v):
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


@njit
def _f(t, bm, y, z, p, ext, s, g, out):
    rhs(t if t < bm else bm, y, z, p, ext, s, g, out)


@njit
def _initial_step(t, bm, y, f, z, p, ext, s, g, ytmp, f1, scale, rtol, atol, interval, max_step, error_order):
    """SciPy's select_initial_step (Hairer et al., Sect. II.4) for an error estimator of order
    error_order (4 for Dormand-Prince, 1 for BDF), f = f(t, y); one more evaluation (into f1)."""
    n = y.shape[0]
    for i in range(n):
        scale[i] = atol + abs(y[i]) * rtol
    d0 = _rms(y, scale)
    d1 = _rms(f, scale)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    h0 = _pymin(h0, interval)
    for i in range(n):
        ytmp[i] = y[i] + h0 * f[i]
    _f(t + h0, bm, ytmp, z, p, ext, s, g, f1)
    for i in range(n):
        ytmp[i] = f1[i] - f[i]
    d2 = _rms(ytmp, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / _pymax(d1, d2)) ** (1.0 / (error_order + 1))
    return _pymin(_pymin(_pymin(100.0 * h0, h1), interval), max_step)


@njit
def _segment_start(seg, a, b, y, z, p, ext, s, g, seg_due, due_table, t_grid, Z, filled, info):
    """The discrete updates due at the start a of segment seg (Z[0] refreshed on the first); for a
    loop without continuous states also the grid rows up to b. Returns the number of filled rows."""
    if seg_due[seg] >= 0:
        update(a, y, z, p, ext, s, g, due_table[seg_due[seg]])
        if seg == 0:
            for i in range(z.shape[0]):
                Z[0, i] = z[i]
    if y.shape[0] == 0:
        while filled < t_grid.shape[0] and t_grid[filled] <= b + 1e-12:
            for i in range(z.shape[0]):
                Z[filled, i] = z[i]
            filled += 1
        info[0] = filled
        info[1] = b
    return filled


@njit
def _segment_open(seg, seg_t, y, z, p, ext, s, g, seg_due, due_table, t_grid, Z, filled, info, ctl, f):
    """The opening every compiled integrator makes of segment seg: its discrete updates
    (_segment_start), the stop flag, and the derivative f at its start a, evaluated on the left of
    its end b (bm). Returns (a, b, bm, filled, status, evaluations): status 5 stop requested,
    3 non-finite derivative, -1 nothing to integrate (no continuous state), 0 go on."""
    a = seg_t[seg]
    b = seg_t[seg + 1]
    bm = np.nextafter(b, -np.inf)
    filled = _segment_start(seg, a, b, y, z, p, ext, s, g, seg_due, due_table, t_grid, Z, filled, info)
    if ctl[0] != 0.0:
        return a, b, bm, filled, 5, 0
    if y.shape[0] == 0:
        return a, b, bm, filled, -1, 0
    _f(a, bm, y, z, p, ext, s, g, f)
    if not _finite(f):
        return a, b, bm, filled, 3, 1
    return a, b, bm, filled, 0, 1


@njit
def _stop(info, filled, t, n_rhs, code):
    """Record where and why an integrator stopped; returns the status code."""
    info[0] = filled
    info[1] = t
    info[2] = n_rhs
    info[3] = code
    return code


@njit
def _start(t, info, ctl):
    """The common preamble of both integrators: info = [1 row filled, t, 0 evaluations, status 0];
    ctl[1] = 1 tells the caller the compiled run has begun (its wall clock starts)."""
    info[0] = 1.0
    info[1] = t
    info[2] = 0.0
    info[3] = 0.0
    ctl[1] = 1.0


@njit
def _guard(y, ctl, guard, y_last):
    """After each accepted step (it only reads: the steps are those of an unguarded run).

    Returns 0 (go on); 5 when the caller asked to stop (ctl[0] != 0 says why: 1 Ctrl-C, 2 the
    wall-clock budget), polled at every step since another thread writes ctl while this one runs
    without the GIL; 6 when a guarded quantity left its range: row k of guard is
    [a, b, lo, hi] with the quantity y[a] (b < 0) or y[a] - y[b], y_last receives the state."""
    if ctl[0] != 0.0:
        return 5
    for k in range(guard.shape[0]):
        a = int(guard[k, 0])
        b = int(guard[k, 1])
        v = y[a] if b < 0 else y[a] - y[b]
        if v < guard[k, 2] or v > guard[k, 3]:
            for i in range(y.shape[0]):
                y_last[i] = y[i]
            return 6
    return 0


@njit
def _finish(filled, t, n_rhs, y, z, X, Z, info):
    """A completed run: the grid rows within rounding of the end hold the final state; status 0."""
    n_out = X.shape[0]
    for gi in range(filled, n_out):
        for i in range(y.shape[0]):
            X[gi, i] = y[i]
        for i in range(z.shape[0]):
            Z[gi, i] = z[i]
    return _stop(info, n_out, t, n_rhs, 0)


@njit(nogil=True)
def integrate(x0, z, p, ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol, max_step, max_rhs, info, y_last,
              ctl, guard):
    """Dormand-Prince 5(4) over the segments [seg_t[i], seg_t[i+1]] with SciPy-RK45 step control.

    Discrete updates (row seg_due[i] of due_table) at segment starts that are sample instants.
    Each segment after the first starts with the step proposed when the previous one's last step
    was clipped to its end (h_carry), at most half the segment; the first with SciPy's
    select_initial_step, unless info has a fifth entry: then info[4] > 0 is a step carried in
    from the caller's previous call (the first step, at most the first segment), and on success
    info[4] receives the step proposed at the end (a caller advancing period by period,
    uwsnake.envs; info[4] = 0: select afresh).
    Fills X, Z on t_grid; info = [filled, t reached, n_rhs, status]. Returns the status:
    0 ok, 1 step too small, 2 non-finite state, 3 non-finite derivative, 4 too many evaluations,
    5 stop requested through ctl, 6 a guarded quantity left its range (see _guard).
    """
    n = x0.shape[0]
    n_out = t_grid.shape[0]
    s = np.empty(NS)
    g = np.empty(NG)
    K = np.empty((7, n))
    y = x0.copy()
    y_new = np.empty(n)
    f = np.empty(n)
    ytmp = np.empty(n)
    scale = np.empty(n)
    Q = np.empty((n, 4))
    n_rhs = 0
    filled = 1
    t = seg_t[0]
    carry = info.shape[0] > 4
    h_carry = info[4] if carry else 0.0
    h_out = h_carry
    _start(t, info, ctl)
    for seg in range(seg_t.shape[0] - 1):
        a, b, bm, filled, opened, spent_open = _segment_open(seg, seg_t, y, z, p, ext, s, g, seg_due, due_table,
                                                             t_grid, Z, filled, info, ctl, f)
        t = a
        n_rhs += spent_open
        if opened > 0:                 # stop requested (5) or a non-finite derivative at a (3)
            return _stop(info, filled, t, n_rhs, opened)
        if opened < 0:                 # no continuous state
            continue
        if h_carry > 0.0:                  # a restart: the step proposed before the segment end, at most
            h_abs = _pymin(h_carry, (1.0 if carry and seg == 0 else 0.5) * abs(b - a))   # half the segment
            # (docs/kernels.md); a step carried in by the caller at most the whole segment (docs/envs.md)
        else:
            h_abs = _initial_step(t, bm, y, f, z, p, ext, s, g, ytmp, y_new, scale, rtol, atol, abs(b - a), max_step, 4)
            n_rhs += 1
        if not math.isfinite(h_abs):
            return _stop(info, filled, t, n_rhs, 3)
        while t != b:
            min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
            if h_abs > max_step:
                h_abs = max_step
            elif h_abs < min_step:
                h_abs = min_step
            step_accepted = False
            step_rejected = False
            t_new = t
            h = 0.0
            clipped = False
            while not step_accepted:
                if not (h_abs >= min_step):
                    return _stop(info, filled, t, n_rhs, 1)
                if n_rhs > max_rhs:
                    return _stop(info, filled, t, n_rhs, 4)
                h = h_abs
                t_new = t + h
                clipped = False
                if t_new - b > 0.0:
                    t_new = b
                    h_carry = h_abs
                    clipped = True
                h = t_new - t
                h_abs = abs(h)
                for i in range(n):
                    K[0, i] = f[i]
                for st in range(1, 6):
                    for i in range(n):
                        acc = 0.0
                        for j in range(st):
                            acc += K[j, i] * RK_A[st, j]
                        ytmp[i] = y[i] + acc * h
                    _f(t + RK_C[st] * h, bm, ytmp, z, p, ext, s, g, K[st])
                for i in range(n):
                    acc = 0.0
                    for j in range(6):
                        acc += K[j, i] * RK_B[j]
                    y_new[i] = y[i] + h * acc
                _f(t + h, bm, y_new, z, p, ext, s, g, K[6])
                n_rhs += 6
                acc2 = 0.0
                for i in range(n):
                    e = 0.0
                    for j in range(7):
                        e += K[j, i] * RK_E[j]
                    sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
                    q = e * h / sc
                    acc2 += q * q
                error_norm = math.sqrt(acc2) / math.sqrt(n)
                if not math.isfinite(error_norm):
                    return _stop(info, filled, t, n_rhs, 3)
                if error_norm < 1.0:
                    if error_norm == 0.0:
                        factor = 10.0
                    else:
                        factor = min(10.0, 0.9 * error_norm ** (-1.0 / 5.0))
                    if step_rejected:
                        factor = min(1.0, factor)
                    h_abs *= factor
                    step_accepted = True
                else:
                    factor = 0.9 * error_norm ** (-1.0 / 5.0)
                    if not (factor > 0.2):
                        factor = 0.2
                    h_abs *= factor
                    step_rejected = True
            if not _finite(y_new):
                for i in range(n):
                    y_last[i] = y_new[i]
                return _stop(info, filled, t_new, n_rhs, 2)
            h_out = h_carry if clipped else h_abs    # the proposal for a step after this one
            hi = filled
            while hi < n_out and t_grid[hi] <= t_new + 1e-12:
                hi += 1
            if hi > filled:
                for i in range(n):
                    for c in range(4):
                        acc = 0.0
                        for j in range(7):
                            acc += K[j, i] * RK_P[j, c]
                        Q[i, c] = acc
                for gi in range(filled, hi):
                    xx = (t_grid[gi] - t) / h
                    x2 = xx * xx
                    x3 = x2 * xx
                    x4 = x3 * xx
                    for i in range(n):
                        X[gi, i] = y[i] + h * (Q[i, 0] * xx + Q[i, 1] * x2 + Q[i, 2] * x3 + Q[i, 3] * x4)
                    for i in range(z.shape[0]):
                        Z[gi, i] = z[i]
                filled = hi
            for i in range(n):
                y[i] = y_new[i]
                f[i] = K[6, i]
            t = t_new
            info[0] = filled
            info[1] = t
            info[2] = n_rhs
            code = _guard(y, ctl, guard, y_last)
            if code != 0:
                return _stop(info, filled, t, n_rhs, code)
    if carry:
        info[4] = h_out
    return _finish(filled, t, n_rhs, y, z, X, Z, info)
'''

class FusedLoop:
    """A closed loop compiled into one module (see the module docstring).

    Attributes
    ----------
    loop : ClosedLoop
    module
        The generated module (``signals``, ``rhs``, ``update``, ``log_grid``, ``integrate``).
    params : ndarray
        The concatenated parameter vector ``p``.
    layout : Layout
    source : str
        The generated source.
    """

    def __init__(self, loop: ClosedLoop) -> None:
        reason = unfusable_reason(loop)
        if reason is not None:
            raise ValueError(f"cannot fuse loop {loop.name!r}: {reason}")
        if loop.input_names:
            raise ValueError(f"cannot fuse loop {loop.name!r}: it has external inputs {loop.input_names}")
        self.loop = loop
        imports: list[str] = []
        body, self.layout, self.params = diagram_source(loop, imports=imports)
        head = _HEADER.format(blocks=", ".join(f"{b.name} ({type(b).__name__})" for b in loop.order),
                              fingerprint=package_fingerprint())
        consts = [f"NS = {max(self.layout.n_signals, 1)}", f"NG = {max(self.layout.n_gather, 1)}"]
        from .radau import radau_source
        from .rosenbrock import ros_source
        from .stiff import bdf_source
        self.source = "\n".join([head, *dict.fromkeys(imports), "", *consts, "", "",
                                 *body, _INTEGRATOR, bdf_source(), ros_source(), radau_source()])
        self.module = compile_source(self.source, prefix="loop")
        self._ext = np.zeros(1)
        self._s = np.empty(max(self.layout.n_signals, 1))
        self._g = np.empty(max(self.layout.n_gather, 1))
        skip = {"plant_state"}
        self.logged = tuple(name for name in self.layout.signals if name not in skip)
        self._log_idx = np.array([self.layout.signals[n][0] + i for n in self.logged
                                  for i in range(self.layout.signals[n][1])], dtype=np.int64)

    # ------------------------------------------------------------------ evaluation
    def derivatives(self, t: float, x, z=None) -> np.ndarray:
        """The fused right-hand side at (t, x, z)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        z = self._zarr(z)
        dx = np.empty(x.size)
        self.module.rhs(float(t), x, z, self.params, self._ext, self._s, self._g, dx)
        return dx

    def signals(self, t: float, x, z=None) -> dict[str, Any]:
        """Every signal at (t, x, z) from the fused ``signals`` (scalars as float, vectors as arrays)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        self.module.signals(float(t), x, self._zarr(z), self.params, self._ext, self._s, self._g)
        shapes = self.loop.signal_shapes
        out = {}
        for name, (o, n) in self.layout.signals.items():
            out[name] = self._s[o:o + n].reshape(shapes[name]).copy() if shapes[name] else float(self._s[o])
        return out

    def _zarr(self, z) -> np.ndarray:
        if z is None:
            z = self.loop.initial_discrete_state()
        return np.array(z, dtype=np.float64)

    def rhs_function(self):
        """``f(t, y, z) -> dy`` for SciPy's solvers (the fused compiled right-hand side)."""
        rhs, p, ext, s, g = self.module.rhs, self.params, self._ext, self._s, self._g

        def f(t, y, z):
            dx = np.empty(y.size)
            rhs(float(t), np.ascontiguousarray(y, dtype=np.float64), z, p, ext, s, g, dx)
            return dx
        return f

    def update_function(self, t0: float):
        """``u(t, x, z) -> z_new``: the compiled discrete updates of the blocks due at t."""
        upd, p, ext, s, g, loop = self.module.update, self.params, self._ext, self._s, self._g, self.loop

        def u(t, x, z):
            z = np.array(z, dtype=np.float64)
            upd(float(t), np.ascontiguousarray(x, dtype=np.float64), z, p, ext, s, g,
                np.array(loop.due(t, t0), dtype=np.bool_))
            return z
        return u

    def log(self, t, X, Z, params=None) -> dict[str, np.ndarray]:
        """The logged block signals on a grid: name -> array (T,) or (T, k), from ``log_grid``
        (``params``: another parameter vector of the same structure, default this loop's).

        Rows after a row whose evaluation raises are NaN (a failed run keeps what it computed)."""
        P = self.params if params is None else np.ascontiguousarray(params, dtype=np.float64)
        t = np.ascontiguousarray(t, dtype=np.float64)
        X = np.ascontiguousarray(X, dtype=np.float64)
        Z = np.ascontiguousarray(Z, dtype=np.float64).reshape(len(t), -1)
        S = np.full((len(t), len(self._log_idx)), np.nan)
        try:
            self.module.log_grid(t, X, Z, P, self._ext, self._log_idx, S)
        except Exception:                      # a kernel raised: log row by row up to the failure
            for r in range(len(t)):
                try:
                    self.module.log_grid(t[r:r + 1], X[r:r + 1], Z[r:r + 1], P, self._ext,
                                         self._log_idx, S[r:r + 1])
                except Exception:
                    S[r:] = np.nan
                    break
        out, c = {}, 0
        shapes = self.loop.signal_shapes
        for name in self.logged:
            n = self.layout.signals[name][1]
            out[name] = S[:, c] if not shapes[name] else S[:, c:c + n]
            c += n
        return out

    # ------------------------------------------------------------------ simulation
    #: the solver methods with a compiled integrator
    COMPILED_METHODS = ("RK45", "BDF", "ROS34PW2", "RADAU5")

    def segments(self, t_start: float, t_final: float):
        """``(seg_t, seg_due, due_table)``: the integration segments between breakpoints and sample
        instants, and which sampled blocks are due at each segment start (-1: none)."""
        loop = self.loop
        samples = loop.sample_times(t_start, t_final) if loop.sampled else []
        bps = sorted({float(t_start), float(t_final), *map(float, loop.breakpoints(t_start, t_final)), *samples})
        sample_set = {s: i for i, s in enumerate(samples)}
        n_sampled = max(len(loop.sampled_blocks), 1)
        due_table = np.zeros((max(len(samples), 1), n_sampled), dtype=np.bool_)
        for s, i in sample_set.items():
            due_table[i, :len(loop.sampled_blocks)] = loop.due(s, t_start)
        seg_due = np.array([sample_set.get(a, -1) for a in bps[:-1]], dtype=np.int64)
        return np.asarray(bps, dtype=np.float64), seg_due, due_table

    def _method(self, solver) -> str:
        if solver.method not in self.COMPILED_METHODS:
            raise ValueError(f"solver.method = {solver.method!r}: the compiled integrators are "
                             f"{', '.join(self.COMPILED_METHODS)}")
        return solver.method

    def simulate(self, t_final: float, *, t_start: float = 0.0, output_step: float = 0.01, solver=None,
                 x0=None, z0=None, progress=None):
        """Integrate with the compiled RK45 (Dormand–Prince) or BDF (:mod:`uwsnake.sim.stiff`), as
        ``solver.method`` says (same contract as :func:`uwsnake.sim.simulate`). ``progress(frac)``,
        if given, is called from the waiting thread about every 50 ms with the fraction of the
        horizon done (the integrator writes the time reached after every accepted step)."""
        loop = self.loop
        x = loop.initial_state() if x0 is None else x0
        z = loop.initial_discrete_state() if z0 is None else z0
        plan = self.batch_plan(t_final, t_start=t_start, output_step=output_step, solver=solver)
        info = np.zeros(4)
        ctl = np.zeros(2)                      # [stop request, run began] (sim/guards.py)
        span = plan.t_final - plan.t_start

        def watch():                           # from the waiting thread, every 50 ms at most
            if progress is not None and span > 0:
                progress((info[1] - plan.t_start) / span)
            if ctl[0] == 0.0 and pace_exceeded(info, plan.t_start, plan.t_final, plan.max_rhs):
                ctl[0] = STOP_PACE             # cannot finish within its budget: stop now
        # one robot of a batch of one, in a worker thread so that a Ctrl-C here reaches it
        result, _ = run_watched(lambda: self.run_robot(plan, self.params, x, z, ctl, info), ctl,
                                float(plan.solver.max_wall_time), on_wait=watch)
        return result

    def _guards(self, speed: float):
        """The loop's divergence guards for ``solver.divergence_speed = speed`` and their array (built
        once per speed: they depend on the loop's blocks only)."""
        cache = self.loop.__dict__.setdefault("_guard_cache", {})     # on the loop: a FusedLoop copied for
        # another loop of the structure (batch.run_cells) has other parameters, so other ranges
        if speed not in cache:
            guards = loop_guards(self.loop, speed)
            cache[speed] = (guards, guard_array(guards))
        return cache[speed]

    def _result(self, code, info, y_last, error, t_grid, X, Z, method, solver, *, stop=0.0, guards=(),
                max_rhs=None, params=None):
        """The :class:`~uwsnake.sim.simulate.Result` of one integration from its status and info."""
        from .simulate import Result, _bad, _too_many, _wall_time_message
        names = self.loop.state_names
        filled, t_reached, n_rhs = int(info[0]), float(info[1]), int(info[2])
        message = ""
        status = "ok" if code == 0 else "failed"
        if code == 5 and stop == STOP_INTERRUPT:
            status, message = "interrupted", f"interrupted (Ctrl-C) at t = {t_reached:.6g} s"
        elif code == 5 and stop == STOP_PACE:
            message = error
        elif code == 5:
            message = _wall_time_message(solver, t_reached)
        elif code == 6:
            message = guard_message(guards, y_last, t_reached)
        elif code == -1:
            message = f"simulation stopped at t = {t_reached:.6g} s (last completed step): {error}"
        elif code == 1:
            message = (f"solver {method} failed at t = {t_reached:.6g} s: "
                       "Required step size is less than spacing between numbers.")
        elif code == 2:
            message = f"state {_bad(names, y_last)} became non-finite at t = {t_reached:.6g} s"
        elif code == 3:
            message = (f"solver {method} failed at t = {t_reached:.6g} s: the derivative became non-finite "
                       "(the state left the model's domain or overflowed)"
                       + self._nonfinite_diagnosis(t_reached, y_last, Z[max(filled - 1, 0)],
                                                   self.params if params is None else params))
        elif code == 4:
            message = _too_many(solver, t_reached, max_rhs, float(t_grid[0]))
        whole = filled == X.shape[0]           # X, Z belong to this run: no copy of the whole grid
        return Result(t=t_grid[:filled].copy(), states=X if whole else X[:filled].copy(), state_names=names,
                      status=status, message=message, n_rhs=n_rhs,
                      discrete=Z if whole else Z[:filled].copy(), discrete_names=self.loop.discrete_state_names)

    def _nonfinite_diagnosis(self, t: float, x, z, p) -> str:
        """What a failed run's last accepted state says about a non-finite derivative: the first
        signals (in evaluation order) that are not finite there, else the non-finite derivatives,
        else the largest derivative relative to its state (an overflow building up, e.g. from a
        parameter many orders of magnitude off). Never raises ("" when nothing can be said)."""
        try:
            x = np.ascontiguousarray(x, dtype=np.float64)
            z = np.ascontiguousarray(z, dtype=np.float64)
            p = np.ascontiguousarray(p, dtype=np.float64)
            sig, g, dx = np.empty_like(self._s), np.empty_like(self._g), np.empty(x.size)
            with np.errstate(all="ignore"):    # the signals as logged (torques, not commanded accelerations)
                self.module.signals(float(t), x, z, p, self._ext, sig, g)
            bad = [name for name, (o, n) in sorted(self.layout.signals.items(), key=lambda kv: kv[1][0])
                   if not np.all(np.isfinite(sig[o:o + n]))]
            with np.errstate(all="ignore"):
                self.module.rhs(float(t), x, z, p, self._ext, sig, g, dx)
            names = self.loop.state_names
            if bad:
                return f"; at the last accepted state the signal {', '.join(bad[:3])} is not finite"
            nonfin = [names[i] for i in np.flatnonzero(~np.isfinite(dx))]
            if nonfin:
                return f"; at the last accepted state the derivative of {', '.join(nonfin[:3])} is not finite"
            if dx.size:
                scale = np.maximum(np.abs(x), 1.0)
                i = int(np.argmax(np.abs(dx) / scale))
                if abs(dx[i]) > 1e6 * scale[i]:
                    return (f"; at the last accepted state d({names[i]})/dt = {dx[i]:.3g}, far beyond any motion "
                            "of the robot: check the parameters that set it (a value many orders of magnitude off)")
        except Exception:                      # noqa: BLE001 - a diagnosis must never hide the failure
            pass
        return ""

    def batch_plan(self, t_final: float, *, t_start: float = 0.0, output_step: float = 0.01, solver=None) -> "BatchPlan":
        """What every robot of this structure shares for one horizon, output grid and solver:
        the output grid, the segments, the guards and the evaluation budget (built once per batch,
        not once per robot; the same as :meth:`simulate` builds for one run)."""
        from .simulate import SolverOptions, output_grid
        solver = SolverOptions() if solver is None else solver
        method = self._method(solver)
        seg_t, seg_due, due_table = self.segments(t_start, t_final)
        guards, garr = self._guards(solver.divergence_speed)
        n_states = len(self.loop.state_names)
        return BatchPlan(solver=solver, method=method, integrate=getattr(self.module, INTEGRATOR_FUNCTIONS[method]),
                         t_start=float(t_start), t_final=float(t_final), t_grid=output_grid(t_start, t_final, output_step),
                         seg_t=seg_t, seg_due=seg_due, due_table=due_table, guards=guards, garr=garr,
                         max_rhs=evaluation_budget(solver, duration=t_final - t_start, n_segments=len(seg_t) - 1,
                                                   n_states=n_states),
                         settings=solver_settings(solver))

    def run_robot(self, plan: "BatchPlan", p, x0, z0, ctl, info):
        """One robot of a batch in the calling thread: the compiled integration of ``plan`` with
        parameter vector ``p`` from ``(x0, z0)``, polling ``ctl`` (``[stop request, run began]``,
        written by a watching thread) and writing its progress into ``info`` (``[filled, t,
        evaluations, status]``). Returns its :class:`~uwsnake.sim.simulate.Result` (the same as
        :meth:`simulate` gives for the same inputs; a failure is the Result's status)."""
        from .simulate import Result, _bad
        names = self.loop.state_names
        t_grid = plan.t_grid
        x = np.array(x0, dtype=np.float64)
        z = np.array(z0, dtype=np.float64)
        X = np.empty((len(t_grid), x.size))
        Z = np.empty((len(t_grid), z.size))
        X[0] = x
        Z[0] = z
        if not np.all(np.isfinite(x)):
            return Result(t=t_grid[:1].copy(), states=X[:1].copy(), state_names=names, status="failed",
                          message=f"initial state {_bad(names, x)} is not finite", n_rhs=0,
                          discrete=Z[:1].copy(), discrete_names=self.loop.discrete_state_names)
        y_last = np.zeros(x.size)
        error = ""
        try:
            code = plan.integrate(*integrator_args(x0=x, z=z, p=p, ext=self._ext, seg_t=plan.seg_t,
                                                   seg_due=plan.seg_due, due_table=plan.due_table, t_grid=t_grid,
                                                   X=X, Z=Z, max_rhs=plan.max_rhs, info=info, y_last=y_last,
                                                   ctl=ctl, guard=plan.garr, **plan.settings))
        except Exception as exc:               # a kernel raised (an input outside its domain)
            code, error = -1, f"{type(exc).__name__}: {exc}"
        if code == 5 and ctl[0] == STOP_PACE:
            error = pace_message(plan.solver, float(info[1]), int(info[2]), plan.max_rhs, plan.t_start, plan.t_final)
        return self._result(code, info, y_last, error, t_grid, X, Z, plan.method, plan.solver, stop=ctl[0],
                            guards=plan.guards, max_rhs=plan.max_rhs, params=p)

    def simulate_batch(self, params, x0, z0, t_final: float, *, t_start: float = 0.0, output_step: float = 0.01,
                       solver=None, workers: int | None = None, on_result=None) -> list:
        """Simulate B robots of this structure, each in compiled code, on all cores.

        ``params`` (B, len(self.params)), ``x0`` (B, n_states), ``z0`` (B, n_discrete): each robot's
        parameter vector (the ``params`` of the fused form of a loop of the same structure) and
        initial states. The compiled integrators release the GIL (``nogil``), so ``workers``
        threads (default: one per CPU, at most B) each run whole robots in compiled code; every
        robot has its own adaptive steps. A robot whose run fails is marked failed with its message
        and time; the others are unaffected. Returns one :class:`~uwsnake.sim.simulate.Result` per
        robot. ``on_result(r, result)``, if given, is called in the worker thread as soon as robot
        ``r`` has finished (e.g. to log it while the other threads integrate).

        What the robots share (output grid, segments, guards, evaluation budget) is prepared once
        (:meth:`batch_plan`); each robot is then one direct call of the compiled integrator
        (:meth:`run_robot`), taken by the next free thread (robots with more steps do not hold up a
        thread's share). This thread watches them meanwhile (:func:`run_watched_batch`): a Ctrl-C
        stops every robot (status ``"interrupted"``; a second one is raised at once),
        ``solver.max_wall_time`` and the pace check stop each robot on its own compiled run time,
        as :meth:`simulate` does for one.
        """
        import os
        P = np.ascontiguousarray(params, dtype=np.float64)
        X0 = np.ascontiguousarray(x0, dtype=np.float64)
        Z0 = np.ascontiguousarray(z0, dtype=np.float64).reshape(len(X0), -1)
        B = len(X0)
        if P.shape != (B, self.params.size):
            raise ValueError(f"params has shape {P.shape}: must be ({B}, {self.params.size})")
        plan = self.batch_plan(t_final, t_start=t_start, output_step=output_step, solver=solver)
        ctl = np.zeros((B, 2))                 # per robot: [stop request, run began]
        info = np.zeros((B, 4))                # per robot: [filled, t reached, evaluations, status]

        def work(r: int):
            res = self.run_robot(plan, P[r], X0[r], Z0[r], ctl[r], info[r])
            if on_result is not None:
                on_result(r, res)
            return res
        n = max(1, min(B, workers or os.cpu_count() or 1))
        return run_watched_batch(B, work, ctl, info, workers=n, t_start=plan.t_start, t_final=plan.t_final,
                                 max_rhs=plan.max_rhs, max_wall_time=float(plan.solver.max_wall_time))


@dataclass
class BatchPlan:
    """What the robots of one batch share (:meth:`FusedLoop.batch_plan`)."""

    solver: Any
    method: str
    integrate: Any
    t_start: float
    t_final: float
    t_grid: np.ndarray
    seg_t: np.ndarray
    seg_due: np.ndarray
    due_table: np.ndarray
    guards: list
    garr: np.ndarray
    max_rhs: int
    settings: dict


def run_watched_batch(count: int, work, ctl, info, *, workers: int, t_start, t_final, max_rhs,
                      max_wall_time, on_interrupt=None) -> list:
    """``[work(r) for r in range(count)]`` on ``workers`` threads, while this thread watches.

    ``work(r)`` runs robot r in compiled code polling ``ctl[r]`` (``[stop request, run began]``)
    and writing ``info[r]`` (``[filled, t, evaluations, status]``), as :func:`~uwsnake.sim.guards.run_watched`
    does for one run. ``t_start``, ``t_final``, ``max_rhs`` and ``max_wall_time`` are scalars or
    per-robot arrays. Every 50 ms at most this thread: on a Ctrl-C (or ``guards.STOP_ALL``) sets
    every robot's stop request to ``STOP_INTERRUPT`` (a second Ctrl-C is raised at once); stops
    a robot whose compiled run time exceeds its ``max_wall_time`` (``STOP_WALL_TIME``) or that is
    on a pace to exceed its evaluation budget (``STOP_PACE``, :func:`~uwsnake.sim.guards.pace_exceeded`);
    ``on_interrupt()`` after each Ctrl-C. ``max_rhs`` may be an array filled in by ``work`` before
    robot r's compiled run begins (it is read, not copied). The robots are taken in order by the
    next free thread; an exception of ``work`` is raised here once every thread has stopped. One
    robot costs one thread start, as a single run (:meth:`FusedLoop.simulate`) does."""
    import threading
    import time
    from .guards import PACE_MARGIN, PACE_MIN_FRACTION, STOP_ALL, STOP_WALL_TIME
    results: list = [None] * count
    errors: list = []
    lock = threading.Lock()
    order = iter(range(count))
    finished = np.zeros(count, dtype=bool)
    left = [max(1, min(workers, count))]
    all_done = threading.Event()

    def worker():
        try:
            while True:
                with lock:
                    r = next(order, None)
                if r is None or errors:
                    return
                try:
                    results[r] = work(r)
                except BaseException as exc:   # noqa: BLE001 - raised by the watching thread
                    errors.append(exc)
                    return
                finally:
                    finished[r] = True
        finally:
            with lock:
                left[0] -= 1
                if left[0] == 0:
                    all_done.set()

    if count == 0:
        return results
    for _ in range(left[0]):
        threading.Thread(target=worker, name="uwsnake-batch", daemon=True).start()
    t_start = np.broadcast_to(np.asarray(t_start, dtype=float), (count,))
    span = np.broadcast_to(np.asarray(t_final, dtype=float), (count,)) - t_start
    budget = np.broadcast_to(np.asarray(max_rhs, dtype=float), (count,))     # a view: may be filled later
    max_wall = np.broadcast_to(np.asarray(max_wall_time, dtype=float), (count,))
    walled = bool(np.any(np.isfinite(max_wall)))
    began = np.full(count, np.nan)
    interrupts = 0
    while not all_done.is_set():
        try:
            all_done.wait(0.05)
            if STOP_ALL.is_set():
                ctl[ctl[:, 0] == 0.0, 0] = STOP_INTERRUPT
            running = np.flatnonzero((ctl[:, 1] != 0.0) & ~finished & (ctl[:, 0] == 0.0))
            if running.size == 0:
                continue
            # the pace check of guards.pace_exceeded, on every robot in flight at once
            used = info[running, 2] / np.maximum(budget[running], 1.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                done = (info[running, 1] - t_start[running]) / span[running]
            ctl[running[(used >= PACE_MIN_FRACTION) & (span[running] > 0) & (used > PACE_MARGIN * done)], 0] = STOP_PACE
            if walled:
                now = time.perf_counter()
                fresh = running[np.isnan(began[running])]
                began[fresh] = now
                over = running[(now - began[running] > max_wall[running]) & (ctl[running, 0] == 0.0)]
                ctl[over, 0] = STOP_WALL_TIME
        except KeyboardInterrupt:              # Ctrl-C: every robot returns what it computed
            interrupts += 1
            ctl[ctl[:, 0] == 0.0, 0] = STOP_INTERRUPT
            if on_interrupt is not None:
                on_interrupt()
            if interrupts > 1:                 # a second one: raised at once (the robots still stop)
                raise
    if errors:
        raise errors[0]
    return results


def fuse(loop: ClosedLoop) -> FusedLoop:
    """The fused, compiled form of ``loop`` (built once per loop object)."""
    f = loop.__dict__.get("_fused")
    if f is None:
        f = FusedLoop(loop)
        loop.__dict__["_fused"] = f
    return f
