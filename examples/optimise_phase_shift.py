"""The phase shift that maximises the complex model's forward speed, found by CMA-ES, beside the
averaging theory's optimum of k_delta (2.64).

Every generation of `uwsnake.optimize` is one batch of compiled simulations. The joint amplitude
alpha is held fixed (`gait.amplitude_deg`; a gait given by theta_max would change alpha with delta
through Proposition 2.1), so by Corollary 2.4 the control-oriented model's speed is proportional
to k_delta and its best delta is the maximiser of (2.64). The complex model (2.18) is not the
averaged model: see the printed comparison and docs/batch.md for why the two may differ.

    python examples/optimise_phase_shift.py [OUT_DIR]
"""

import json
import math
import os
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from uwsnake.analysis.averaging import k_delta, optimal_phase_shift
from uwsnake.optimize import Bound, run_optimize
from uwsnake.plotting import save_figure

FAST = os.environ.get("UWSNAKE_EXAMPLES_FAST", "") not in ("", "0")
OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "examples-out") / Path(__file__).stem
OUT.mkdir(parents=True, exist_ok=True)

# Lateral undulation of the ten-link Mamba (Table 2.3), alpha = 15 deg, omega = 120 deg/s, straight
# swimming in still water; the speed through the water is averaged after the joints have settled.
data = {"model": "complex", "duration": 8.0 if FAST else 40.0,
        "gait": {"scaling": "lateral_undulation", "amplitude_deg": 15.0, "frequency_deg_s": 120.0,
                 "phase_shift_deg": 40.0},
        "metrics": {"average_from": 3.0 if FAST else 10.0}}
bounds = [Bound("gait.phase_shift_deg", 5.0, 120.0)]
status = run_optimize(data, "complex-phase-shift", bounds, OUT, metric="mean_speed_rel", method="cma",
                      budget=8 if FAST else 40, popsize=4 if FAST else 6, seed=1)
res = json.loads((OUT / "optimize.json").read_text())

profile = np.ones(9)                                   # lateral undulation, N - 1 = 9 joints
d_star, k_star = optimal_phase_shift(profile)          # (2.64)
d_best = res["best"]["gait.phase_shift_deg"]
k_best = k_delta(profile, math.radians(d_best))
print(f"status {'ok' if status == 0 else 'failed'}: {res['evaluations']} simulations in {res['generations']} "
      "generations")
print(f"complex model (CMA-ES): delta = {d_best:.1f} deg, mean relative speed {100 * res['objective']:.3f} cm/s")
print(f"averaging theory (2.64): delta* = {math.degrees(d_star):.1f} deg (k_delta = {k_star:.4g})")
print(f"difference {d_best - math.degrees(d_star):+.1f} deg; k_delta at the complex model's optimum is "
      f"{100 * k_best / k_star:.1f} % of its maximum")

# The evaluations against delta, beside k_delta scaled to the best speed found.
ev = [e for e in res["all_evaluations"] if e["metric"] is not None]
d_ev = np.array([e["params"]["gait.phase_shift_deg"] for e in ev])
v_ev = np.array([e["metric"] for e in ev])
grid = np.linspace(bounds[0].lo, bounds[0].hi, 300)
fig = Figure(figsize=(6.4, 4.4), layout="constrained")
ax = fig.add_subplot()
ax.plot(d_ev, 100 * v_ev, "o", ms=4, label="complex model (2.18): CMA-ES evaluations")
ax.plot(grid, 100 * res["objective"] * k_delta(profile, np.radians(grid)) / k_best, "-", lw=1.0,
        label="averaging: v ∝ k_δ (2.63)–(2.64), scaled")
ax.axvline(d_best, color="C0", ls="--", lw=1.0, label=f"best found δ = {d_best:.1f}°")
ax.axvline(math.degrees(d_star), color="C1", ls=":", lw=1.2, label=f"(2.64) optimum δ* = {math.degrees(d_star):.1f}°")
ax.set_xlabel("phase shift δ [deg]")
ax.set_ylabel("mean speed through the water [cm/s]")
ax.set_title("Best phase shift at fixed joint amplitude α = 15°")
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
save_figure(fig, OUT / "phase_shift.png")
print(f"wrote {OUT}/optimize.json, {OUT}/convergence.png and {OUT}/phase_shift.png")
