"""Wall time of a 200 s closed-loop run of each model: block-by-block evaluation vs the fused compiled loop.

Scenario: Case 2 of Table 2.4 (θ_max = 20°, ω = 120°/s, δ = 40°), lateral undulation, the
offset schedule of Section 2.4.4 (φ0 = α/6 on [40, 70) s, −α/6 on [130, 160) s), no current,
feedback-linearising joint control with k_p = 20, k_d = 5, rtol = atol = 1e-5, output every
0.01 s. The reference path evaluates the blocks one by one (``backend = "python"``; each block
calls its compiled kernel) under SciPy RK45 and LSODA; the fused path is the diagram compiled
into one right-hand side with the compiled Dormand–Prince integrator (``backend = "compiled"``;
its first call, which compiles or loads from numba's cache, is timed separately; a cold compile
is measured in a subprocess with empty caches).

Run:  python benchmarks/bench_models.py [--repeat 3] [--no-cold]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from uwsnake.control.joint import FeedbackLinearizingJointController, JointGains
from uwsnake.gaits import (OffsetSchedule, SinusoidalGait, amplitude_profile, joint_amplitude_complex,
                           joint_amplitude_control_oriented)
from uwsnake.models import ComplexModel, ControlOrientedModel
from uwsnake.params import PRESETS
from uwsnake.sim import ClosedLoop, SolverOptions, simulate
from uwsnake.sim.fuse import unfusable_reason

T_FINAL = 200.0
TOL = 1e-5


def case2_loop(kind: str) -> ClosedLoop:
    p = PRESETS["mamba"]
    theta_max, omega, delta = math.radians(20.0), math.radians(120.0), math.radians(40.0)
    if kind == "complex":
        model = ComplexModel(p)
        alpha = joint_amplitude_complex(theta_max, delta)
    else:
        model = ControlOrientedModel(p)
        alpha = joint_amplitude_control_oriented(theta_max, delta, p.link_length)
    offset = OffsetSchedule(0.0, ((40.0, 70.0, alpha / 6), (130.0, 160.0, -alpha / 6)))
    gait = SinusoidalGait(alpha, amplitude_profile("lateral_undulation", p.n_links), omega, delta,
                          offset=offset)
    return ClosedLoop([gait, FeedbackLinearizingJointController(model, JointGains(20.0, 5.0)), model])


def mean_speed(loop: ClosedLoop, result, t0: float = 10.0, t1: float = 40.0) -> float:
    """Time mean of |ṗ| over [t0, t1] (trapezoidal rule on the output grid), m/s."""
    plant = loop.blocks[-1]
    speed = plant.kinematic_signals(result.states)["speed"]
    sel = (result.t >= t0 - 1e-9) & (result.t <= t1 + 1e-9)
    v, t = speed[sel], result.t[sel]
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)) / (t[-1] - t[0]))


def best_of(fn, repeat: int):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def cold_compile_seconds() -> float | None:
    """First-call time of the fused loop in a fresh interpreter with empty numba and uwsnake caches."""
    code = ("import time, sys; sys.path.insert(0, %r); import bench_models as b; "
            "from uwsnake.sim import simulate, SolverOptions; L = b.case2_loop('complex'); "
            "t0 = time.perf_counter(); simulate(L, 1.0, solver=SolverOptions('RK45', %g, %g, backend='compiled')); "
            "print(time.perf_counter() - t0)") % (os.path.dirname(os.path.abspath(__file__)), TOL, TOL)
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, UWSNAKE_CACHE_DIR=cache)
        try:
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                 timeout=600, check=True)
        except (subprocess.SubprocessError, OSError):
            return None
    return float(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per reference measurement (fused: 3x)")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-compile measurement")
    args = ap.parse_args(argv)

    rows = []
    first_call = {}
    for kind in ("complex", "control_oriented"):
        loop = case2_loop(kind)
        for method in ("RK45", "LSODA"):
            solver = SolverOptions(method=method, rtol=TOL, atol=TOL, backend="python")
            wall, res = best_of(lambda: simulate(loop, T_FINAL, solver=solver), args.repeat)
            rows.append((kind, f"reference {method}", wall, res))
        if unfusable_reason(loop) is None:
            solver = SolverOptions(method="RK45", rtol=TOL, atol=TOL, backend="compiled")
            t0 = time.perf_counter()
            simulate(loop, T_FINAL, solver=solver)
            first_call[kind] = time.perf_counter() - t0
            wall, res = best_of(lambda: simulate(loop, T_FINAL, solver=solver), 3 * args.repeat)
            rows.append((kind, "fused RK45 (numba)", wall, res))
        else:
            print(f"fused loop unavailable for {kind}: {unfusable_reason(loop)}")

    print(f"200 s closed loop, Case 2 lateral undulation, rtol = atol = {TOL:g}; best of "
          f"{args.repeat} (reference) / {3 * args.repeat} (fused) runs; {os.cpu_count()} CPUs\n")
    head = (f"{'model':<17} {'path':<19} {'wall [s]':>9} {'sim s / wall s':>15} {'n_rhs':>7} "
            f"{'v̄[10,40] cm/s':>15} {'status':>7}")
    print(head)
    print("-" * len(head))
    for kind, path, wall, res in rows:
        v = mean_speed(case2_loop(kind), res) * 100
        print(f"{kind:<17} {path:<19} {wall:>9.4f} {T_FINAL / wall:>15.0f} {res.n_rhs:>7d} {v:>15.5f} {res.status:>7}")
    print()
    for kind, t in first_call.items():
        print(f"first fused call ({kind}, this process; compile or cache load + run): {t:.3f} s")
    if first_call and not args.no_cold:
        cold = cold_compile_seconds()
        print("cold compile (empty numba cache, fresh interpreter, first 1 s run): "
              + (f"{cold:.2f} s" if cold is not None else "failed to measure"))


if __name__ == "__main__":
    main()
