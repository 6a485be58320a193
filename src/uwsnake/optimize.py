"""``uwsnake optimize``: the scenario keys that maximise (or minimise) a run metric (issue 13).

Every generation of the optimiser is one batch (:func:`uwsnake.engine.run_dataset`: batched
compiled calls on the scheduler in force). Two well-kept optimisers:

``cma``
    CMA-ES (the ``cma`` package), started at the centre of the box with σ₀ = 0.3 of its width;
``de``
    SciPy's differential evolution, vectorised (``updating="deferred"``: one batch a generation),
    without the final local polish (every evaluation is a simulation).

Both search the unit box; each key ``KEY=LO:HI`` is mapped linearly onto ``[LO, HI]``. The budget
is the number of simulations: a generation that would exceed it is not started. A run that fails
counts with the worst value (it never wins). ``optimize.json`` holds ``best`` (dotted key ->
value), ``objective`` (the best metric value), ``evaluations``, ``history`` (one entry per
generation: best so far and best of the generation) and every evaluation; ``convergence.png``
shows the best value against the evaluations.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .scenarios.reader import ScenarioError, apply_override
from .scenarios.run import RunScenario

__all__ = ["Bound", "parse_bound", "optimize", "run_optimize", "METHODS"]

METHODS = ("cma", "de")
_PENALTY = 1e30          # the value a failed run gets (minimisation form): worse than any metric


@dataclass(frozen=True)
class Bound:
    """One optimised key and its box ``[lo, hi]`` (in the key's own unit)."""

    key: str
    lo: float
    hi: float

    def value(self, u: float) -> float:
        return self.lo + float(np.clip(u, 0.0, 1.0)) * (self.hi - self.lo)


def parse_bound(text: str) -> Bound:
    """``KEY=LO:HI`` with finite numbers LO < HI."""
    if "=" not in text:
        raise ScenarioError(f"--param {text!r}: must look like KEY=LO:HI, e.g. gait.phase_shift_deg=10:170")
    key, spec = (s.strip() for s in text.split("=", 1))
    parts = spec.split(":")
    try:
        lo, hi = (float(p) for p in parts) if len(parts) == 2 else (None, None)
    except ValueError:
        lo = hi = None
    if not key or lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
        raise ScenarioError(f"--param {text!r}: must be KEY=LO:HI with finite numbers LO < HI")
    return Bound(key, lo, hi)


def _cell(data: Mapping[str, Any], name: str, sets: Sequence[tuple[str, float]]) -> RunScenario:
    d = copy.deepcopy(dict(data))
    for key, value in sets:
        apply_override(d, key.split("."), value)
    return RunScenario.from_dict(d, name=name)


class _Evaluator:
    """Evaluates a generation (rows of unit-box points) as one batch; keeps every evaluation."""

    def __init__(self, data, name, bounds, metric, maximize, bar):
        self.data, self.name, self.bounds, self.metric, self.maximize, self.bar = data, name, bounds, metric, \
            maximize, bar
        self.evaluations: list[dict[str, Any]] = []
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None

    def __call__(self, U: np.ndarray) -> np.ndarray:
        from .engine import RESULT_VARS, run_dataset
        U = np.atleast_2d(np.asarray(U, dtype=float))
        sets = [[(b.key, b.value(u)) for b, u in zip(self.bounds, row)] for row in U]
        scenarios = [_cell(self.data, self.name, s) for s in sets]
        ds = run_dataset(scenarios, signals=[], labels=[dict(s) for s in sets], desc="", show=False)
        if self.metric not in ds:
            metrics = [v for v in ds.data_vars if ds[v].dims == ("run",) and v not in RESULT_VARS]
            raise ScenarioError(f"--metric {self.metric!r}: not a metric of this scenario; available: "
                                f"{', '.join(map(str, metrics))}")
        F = np.empty(len(U))
        gen_best = None
        for r, s in enumerate(sets):
            status = str(ds["status"].values[r])
            m = float(ds[self.metric].values[r])
            ok = status == "ok" and math.isfinite(m)
            F[r] = (-m if self.maximize else m) if ok else _PENALTY
            rec = {"params": dict(s), "metric": m if ok else None, "status": status,
                   "message": str(ds["message"].values[r])}
            self.evaluations.append(rec)
            if ok and (gen_best is None or F[r] < gen_best[0]):
                gen_best = (F[r], rec)
            if ok and (self.best is None or F[r] < self.best["f"]):
                self.best = {"f": F[r], **rec}
        self.history.append({"generation": len(self.history) + 1, "evaluations": len(self.evaluations),
                             "best_so_far": None if self.best is None else self.best["metric"],
                             "generation_best": None if gen_best is None else gen_best[1]["metric"],
                             "generation_best_params": None if gen_best is None else gen_best[1]["params"]})
        self.bar.update(len(U))
        if self.best is not None:
            self.bar.note(f"best {self.metric} = {self.best['metric']:.5g}")
        return F


def optimize(data: Mapping[str, Any], name: str, bounds: Sequence[Bound], *, metric: str = "mean_speed",
             maximize: bool = True, method: str = "cma", budget: int = 60, popsize: int | None = None,
             seed: int = 1) -> dict[str, Any]:
    """Optimise ``metric`` over ``bounds`` with at most ``budget`` simulations; the result as
    written to optimize.json (see the module doc)."""
    from .progress import progress
    if method not in METHODS:
        raise ScenarioError(f"--method {method!r}: must be one of {', '.join(METHODS)}")
    if not bounds:
        raise ScenarioError("--param: give at least one KEY=LO:HI to optimise")
    keys = [b.key for b in bounds]
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"--param: a key is given twice ({', '.join(keys)})")
    if popsize is not None and popsize < 2:
        raise ScenarioError(f"--popsize = {popsize}: must be >= 2")
    _cell(data, name, [(b.key, b.value(0.5)) for b in bounds])        # validates the keys before any run
    D = len(bounds)
    interrupted = False
    with progress(total=budget, desc=f"{name}: optimize ({method})", unit="run") as bar:
        ev = _Evaluator(data, name, bounds, metric, maximize, bar)
        try:
            if method == "cma":
                _run_cma(ev, D, budget, popsize, seed)
            else:
                _run_de(ev, D, budget, popsize, seed)
        except KeyboardInterrupt:          # Ctrl-C: the generations evaluated so far are the result
            interrupted = True
    if not ev.evaluations and not interrupted:
        raise ScenarioError(f"--budget = {budget}: too small for one generation of {method}")
    best = ev.best
    return {"scenario": name, "method": method, "metric": metric, "direction": "maximize" if maximize else "minimize",
            "bounds": {b.key: [b.lo, b.hi] for b in bounds}, "budget": budget,
            "best": None if best is None else best["params"], "objective": None if best is None else best["metric"],
            "evaluations": len(ev.evaluations), "generations": len(ev.history), "history": ev.history,
            "all_evaluations": ev.evaluations, "interrupted": interrupted}


def _run_cma(ev: _Evaluator, D: int, budget: int, popsize: int | None, seed: int) -> None:
    import cma
    # maxstd = inf: the box bounds the search already, and cma's std capping fails in one dimension
    opts = {"bounds": [0.0, 1.0], "seed": seed, "verbose": -9, "maxfevals": budget, "maxstd": math.inf}
    if popsize is not None:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(D * [0.5], 0.3, opts)
    while not es.stop():
        if len(ev.evaluations) + es.popsize > budget:
            break
        X = es.ask()
        es.tell(X, list(ev(np.asarray(X))))


def _run_de(ev: _Evaluator, D: int, budget: int, popsize: int | None, seed: int) -> None:
    from scipy.optimize import differential_evolution
    mult = popsize if popsize is not None else 8
    n_pop = max(5, mult * D)
    if n_pop > budget:
        return
    maxiter = max(0, budget // n_pop - 1)

    def f(Ut):                              # vectorised: columns are the members of a generation
        return ev(np.asarray(Ut).T)

    differential_evolution(f, [(0.0, 1.0)] * D, popsize=mult, maxiter=maxiter, polish=False, seed=seed,
                           vectorized=True, updating="deferred", tol=0.0, init="latinhypercube")


def run_optimize(data: Mapping[str, Any], name: str, bounds: Sequence[Bound], out_dir: Path, **kw) -> int:
    """:func:`optimize`, then write optimize.json, convergence.png and summary.json; exit status."""
    from .io import atomic_path, jsonable, write_summary
    res = optimize(data, name, bounds, **kw)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_path(out_dir / "optimize.json") as tmp:
        tmp.write_text(json.dumps(jsonable(res), indent=2) + "\n")
    _figure(out_dir / "convergence.png", res)
    status = "interrupted" if res["interrupted"] else "ok" if res["best"] is not None else "failed"
    message = {"ok": "", "failed": "no evaluation succeeded",
               "interrupted": f"interrupted (Ctrl-C) after {res['evaluations']} evaluations in "
                              f"{res['generations']} generations; optimize.json holds them"}[status]
    write_summary(out_dir, scenario=name, status=status, message=message,
                  metrics={k: res[k] for k in ("metric", "direction", "best", "objective", "evaluations",
                                               "generations")},
                  config={"method": res["method"], "bounds": res["bounds"], "budget": res["budget"]},
                  extra={"files": ["optimize.json", "convergence.png"]})
    if status == "interrupted":
        raise KeyboardInterrupt(f"{message}; outputs in {out_dir}/ (summary.json: status \"interrupted\")")
    return 0 if status == "ok" else 1


def _figure(path: Path, res: Mapping[str, Any]) -> None:
    """Every evaluation's metric and the best so far against the number of evaluations."""
    from matplotlib.figure import Figure

    from .plotting import save_figure
    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.add_subplot()
    vals = [e["metric"] if e["metric"] is not None else np.nan for e in res["all_evaluations"]]
    n = np.arange(1, len(vals) + 1)
    ax.plot(n, vals, ".", color="0.6", label="evaluation")
    h = res["history"]
    ax.step([g["evaluations"] for g in h], [np.nan if g["best_so_far"] is None else g["best_so_far"] for g in h],
            where="post", label="best so far")
    ax.set_xlabel("evaluations (simulations)")
    ax.set_ylabel(res["metric"])
    ax.set_title(f"{res['scenario']}: {res['method']} ({res['direction']})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path)
