"""The fused compiled loop against the block-by-block evaluation, on every built-in stack.

Both evaluate the same kernels; the fused loop gathers the signals in one generated compiled
function. At perturbed states and times (and after discrete updates, for sampled stacks) the
right-hand side, every signal and the discrete update must agree to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest

from uwsnake.scenarios import builtin_scenarios, load_scenario_data
from uwsnake.scenarios.run import RunScenario, build_loop
from uwsnake.sim.fuse import fuse, unfusable_reason

SINGLE_RUNS = [n for n in builtin_scenarios() if "study" not in load_scenario_data(n)[1]]


def _perturbed(loop, rng):
    x = loop.initial_state()
    return x + rng.normal(scale=0.05, size=x.size)


def _close(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale, err_msg=what)


@pytest.mark.parametrize("name", SINGLE_RUNS)
def test_fused_loop_equals_block_by_block(name):
    _, data = load_scenario_data(name)
    loop = build_loop(RunScenario.from_dict(data, name=name))
    assert unfusable_reason(loop) is None, unfusable_reason(loop)
    fused = fuse(loop)
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    z = loop.initial_discrete_state()
    for t in (0.0, 0.1, 0.35, 1.7):
        x = _perturbed(loop, rng)
        if loop.sampled and t in (0.0, 0.1):
            z_blocks = loop.update(t, x, None, z)
            z_fused = fused.update_function(0.0)(t, x, z)
            _close(z_fused, z_blocks, f"{name}: discrete update at t = {t}")
            z = z_blocks
        _close(fused.derivatives(t, x, z), loop.derivatives(t, x, None, z), f"{name}: rhs at t = {t}")
        ref = loop.signals(t, x, None, z)
        got = fused.signals(t, x, z)
        assert set(got) == set(ref)
        for k in ref:
            _close(got[k], ref[k], f"{name}: signal {k} at t = {t}")
