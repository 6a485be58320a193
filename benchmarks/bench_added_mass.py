"""Cost of the complex model's right-hand side with added mass and with a current field read per link,
against the thesis's model (constant current, no added mass), measured side by side in one run
(ratios; absolute figures depend on the machine and its load). Run: python benchmarks/bench_added_mass.py
"""
import time

import numpy as np
from numba import njit
from uwsnake.models import ComplexModel, FluidModel
from uwsnake.models.complex import complex_derivatives, complex_terms, complex_terms_size
from uwsnake.params import PRESETS
from uwsnake.currents import VortexCurrent

@njit
def drive(x, p, u, dx, n):
    """The plant's whole derivative: its shared term (M, F, ... of (2.18)), then the kernel."""
    k = u.shape[0]
    uu = np.empty(k + complex_terms_size(p))
    uu[:k] = u
    acc = 0.0
    for j in range(n):
        complex_terms(0.001 * j, x, p, uu[k:])
        complex_derivatives(0.001 * j, x, x[:0], uu, p, dx)
        acc += dx[0]
    return acc

rng = np.random.default_rng(0)
cases = {"thesis (no added mass, constant current)": ComplexModel(PRESETS["mamba"], current=(0.02, 0.01)),
         "added mass": ComplexModel(PRESETS["mamba"], current=(0.02, 0.01), fluid=FluidModel(added_mass=True)),
         "vortex current (per-link positions)": ComplexModel(PRESETS["mamba"], current=VortexCurrent((0.0, 0.0), circulation=0.1)),
         "added mass + vortex": ComplexModel(PRESETS["mamba"], current=VortexCurrent((0.0, 0.0), circulation=0.1), fluid=FluidModel(added_mass=True))}
x = np.concatenate([rng.normal(0, .3, 10), [0.3, 0.1], rng.normal(0, 1, 10), [0.05, 0.01]])
u = rng.normal(0, .3, 9); dx = np.empty_like(x)
for m in cases.values(): drive(x, m.kernel().params, u, dx, 10)
res = {}
for rep in range(3):
    for name, m in cases.items():
        p = m.kernel().params
        t0 = time.perf_counter(); drive(x, p, u, dx, 200000); res.setdefault(name, []).append((time.perf_counter() - t0) / 200000)
base = min(res["thesis (no added mass, constant current)"])
for name, v in res.items():
    print(f"{name:45s} {1e6*min(v):.2f} us/rhs  ratio {min(v)/base:.2f}")
