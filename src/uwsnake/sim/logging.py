"""Turn a simulated state history into named signals (a sink: blocks never log themselves)."""

from __future__ import annotations

import numpy as np

from ..models.base import SIGNAL_UNITS, AbstractRobotModel
from .blocks import ClosedLoop
from .simulate import Result

__all__ = ["log_signals", "plant_of"]


def plant_of(loop: ClosedLoop) -> AbstractRobotModel:
    """The robot model in ``loop``."""
    for b in loop.blocks:
        if isinstance(b, AbstractRobotModel):
            return b
    raise ValueError("the loop has no robot model")


def block_signal_history(loop: ClosedLoop, result: Result) -> dict[str, np.ndarray]:
    """Every block output on the result's grid: name -> (T,) or (T, k).

    From the fused kernels (one compiled pass over the grid) when the loop fuses, else by
    evaluating the blocks one by one at each grid point. A failed run's rows past the point where
    a block raises are NaN: post-processing never loses what was computed.
    """
    from .fuse import fuse, unfusable_reason
    if unfusable_reason(loop) is None:
        return fuse(loop).log(result.t, result.states, result.discrete)
    collected: dict[str, list] = {}
    for k, tk in enumerate(result.t):
        try:
            sig = loop.signals(float(tk), result.states[k], None, result.discrete[k])
        except (ArithmeticError, ValueError):
            break
        for name, value in sig.items():
            if name != "plant_state":
                collected.setdefault(name, []).append(np.asarray(value, dtype=float))
    out = {}
    for name, rows in collected.items():
        arr = np.full((len(result.t),) + rows[0].shape, np.nan)
        arr[:len(rows)] = np.stack(rows)
        out[name] = arr
    return out


def log_signals(loop: ClosedLoop, result: Result, *, block_outputs: bool = True) -> Result:
    """Fill ``result.signals`` with the plant's derived signals and every block output.

    Plant signals (positions, velocities, orientation, heading, v_t/v_n, joint coordinates,
    link CM positions ``link_x_i``, ``link_y_i``) are computed vectorised from the states; the
    states of the other blocks (continuous and discrete) are logged by name; block outputs
    (references, torques, …) come from :func:`block_signal_history` (skipped with
    ``block_outputs=False``); vector outputs become columns ``name_1 … name_k``, or the names a
    block lists in its optional ``output_columns`` mapping.
    """
    plant = plant_of(loop)
    Xp = result.states[:, loop.state_slice(plant.name)]
    sig = dict(plant.kinematic_signals(Xp))
    units = {k: SIGNAL_UNITS.get(k, "rad" if k.startswith("theta_") else "") for k in sig}
    phi, dphi = plant.joint_coordinates(Xp)
    ju = plant.joint_unit
    for i in range(phi.shape[1]):
        sig[f"phi_{i + 1}"] = phi[:, i]
        units[f"phi_{i + 1}"] = ju
    for i in range(phi.shape[1]):
        sig[f"phi_dot_{i + 1}"] = dphi[:, i]
        units[f"phi_dot_{i + 1}"] = ju + "/s"
    for b in loop.blocks:                      # states of the other blocks (integrators, filters, modes)
        if b is plant:
            continue
        for names, X, sl in ((b.state_names, result.states, loop.state_slice(b.name)),
                             (b.discrete_state_names, result.discrete, loop.discrete_slice(b.name))):
            if not names:
                continue
            Xb = X[:, sl]
            wanted = getattr(b, "log_states", None)
            for i, sname in enumerate(names):
                if wanted is not None and sname not in wanted:
                    continue
                key = sname if sname not in sig and sum(sname in o.state_names or sname in o.discrete_state_names
                                                        for o in loop.blocks) == 1 else f"{b.name}_{sname}"
                sig[key] = Xb[:, i]
                units[key] = ""
    links = plant.link_positions(Xp).reshape(len(result.t), plant.n, 2)
    for i in range(plant.n):
        sig[f"link_x_{i + 1}"] = links[:, i, 0]
        sig[f"link_y_{i + 1}"] = links[:, i, 1]
        units[f"link_x_{i + 1}"] = units[f"link_y_{i + 1}"] = "m"
    history = block_signal_history(loop, result) if block_outputs else {}
    columns = {name: cols for b in loop.blocks for name, cols in getattr(b, "output_columns", {}).items()}
    block_units = {"phi_ref": ju, "dphi_ref": ju + "/s", "ddphi_ref": ju + "/s^2",
                   "u": "N m" if ju == "rad" else "N"}
    for name, arr in history.items():
        if arr.ndim == 1 and name not in columns:
            sig[name] = arr
            units[name] = block_units.get(name, "")
        else:
            arr = arr.reshape(len(result.t), -1)
            names = columns.get(name) or [f"{name}_{i + 1}" for i in range(arr.shape[1])]
            for i, col in enumerate(names):
                sig[col] = arr[:, i]
                units[col] = block_units.get(name, "")
    result.signals = sig
    result.units = units
    return result
