"""The gait that swims farthest per joule: CMA-ES over the joint amplitude, the phase shift and the
frequency of the complex model's lateral undulation, maximising `speed_per_power`.

`speed_per_power` (m/J) is a run metric: the mean speed through the water divided by the mean power
the joint actuators deliver, sum_i |u_i dphi_i/dt| (the joint-torque term of the power balance of
(2.18); `uwsnake.metrics.power_metrics`). Every generation is one batch of compiled simulations.

    python examples/optimise_efficiency.py [OUT_DIR]
"""

import json
import os
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from uwsnake.optimize import Bound, run_optimize
from uwsnake.plotting import save_figure

FAST = os.environ.get("UWSNAKE_EXAMPLES_FAST", "") not in ("", "0")
OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "examples-out") / Path(__file__).stem
OUT.mkdir(parents=True, exist_ok=True)

data = {"model": "complex", "duration": 8.0 if FAST else 40.0,
        "gait": {"scaling": "lateral_undulation", "amplitude_deg": 15.0, "frequency_deg_s": 120.0,
                 "phase_shift_deg": 40.0},
        "metrics": {"average_from": 3.0 if FAST else 10.0}}
bounds = [Bound("gait.amplitude_deg", 5.0, 45.0), Bound("gait.phase_shift_deg", 10.0, 150.0),
          Bound("gait.frequency_deg_s", 40.0, 160.0)]
status = run_optimize(data, "complex-efficiency", bounds, OUT, metric="speed_per_power", method="cma",
                      budget=8 if FAST else 96, popsize=4 if FAST else 8, seed=1)
res = json.loads((OUT / "optimize.json").read_text())
best = res["best"]
print(f"status {'ok' if status == 0 else 'failed'}: {res['evaluations']} simulations in {res['generations']} "
      "generations")
print(f"best speed per power {res['objective']:.4g} m/J at amplitude {best['gait.amplitude_deg']:.1f} deg, "
      f"phase shift {best['gait.phase_shift_deg']:.1f} deg, frequency {best['gait.frequency_deg_s']:.1f} deg/s")

# The same gait's speed and power, and those of the thesis's Case 2 gait for comparison, in one batch.
from uwsnake.batch import simulate_batch  # noqa: E402

thesis = {"gait.amplitude_deg": 13.68, "gait.phase_shift_deg": 40.0, "gait.frequency_deg_s": 120.0}
ds = simulate_batch(data, [best, thesis], signals=[])
for label, r in (("best", 0), ("Case 2 of Table 2.4 (alpha = 2 theta_max sin(delta/2))", 1)):
    print(f"{label}: speed {100 * float(ds['mean_speed_rel'][r]):.3f} cm/s, joint power "
          f"{float(ds['mean_joint_power'][r]):.4g} W, {float(ds['speed_per_power'][r]):.4g} m/J")

ev = [e for e in res["all_evaluations"] if e["metric"] is not None]
fig = Figure(figsize=(6.4, 4.4), layout="constrained")
ax = fig.add_subplot()
sc = ax.scatter([e["params"]["gait.phase_shift_deg"] for e in ev], [e["params"]["gait.amplitude_deg"] for e in ev],
                c=[e["metric"] for e in ev], s=[0.15 * e["params"]["gait.frequency_deg_s"] for e in ev],
                cmap="viridis")
ax.plot(best["gait.phase_shift_deg"], best["gait.amplitude_deg"], "r*", ms=12, label="best")
fig.colorbar(sc, ax=ax, label="speed per power [m/J]")
ax.set_xlabel("phase shift δ [deg]")
ax.set_ylabel("joint amplitude α [deg]")
ax.set_title("CMA-ES evaluations (marker size ∝ frequency)")
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
save_figure(fig, OUT / "efficiency.png")
print(f"wrote {OUT}/optimize.json, {OUT}/convergence.png and {OUT}/efficiency.png")
