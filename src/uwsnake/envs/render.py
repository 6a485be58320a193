"""Frames of an environment: the body, the CM trail, the path, the obstacles and the current arrow,
drawn as the animation of :func:`uwsnake.plotting.animate` draws a run (same artists and styles)."""

from __future__ import annotations

import numpy as np

__all__ = ["render_frame"]


def render_frame(env):
    """An RGB array (H, W, 3) of the current state (``render_mode="rgb_array"``), or the same
    drawn in a matplotlib window (``"human"``)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle as CirclePatch
    from ..scene import Scene, draw_scene
    st = env.stepper
    x_plant = st.evaluate_signals()[env._plant].copy()
    links = np.asarray(env.model.link_positions(x_plant))
    trail = getattr(env, "_trail", None)
    if trail is None or not env._steps:
        env._trail = trail = []
    trail.append(links.mean(axis=0))
    tr = np.asarray(trail)
    fig = Figure(figsize=(4.8, 4.8), dpi=80, layout="constrained")
    ax = fig.add_subplot()
    half = max(1.5, 0.6 * float(np.ptp(tr, axis=0).max()) + 1.0)
    mid = 0.5 * (tr.min(axis=0) + tr.max(axis=0))
    xlim, ylim = (mid[0] - half, mid[0] + half), (mid[1] - half, mid[1] + half)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    path = getattr(env, "path", None)
    if path is not None:
        draw_scene(ax, Scene(path=path), xlim, ylim, n=120, labels=False)   # the h(p) = 0 level set
    for (cx, cy), r in getattr(env, "obstacles", ()):
        ax.add_patch(CirclePatch((cx, cy), r, color="C1", alpha=0.4))
    ax.plot(tr[:, 0], tr[:, 1], lw=0.8, color="0.5")
    ax.plot(links[:, 0], links[:, 1], "-o", ms=3, lw=2.0, color="C0")
    ax.plot([links[-1, 0]], [links[-1, 1]], "o", ms=6, color="C3")
    vc = np.asarray(env.current, dtype=float)
    speed = float(np.hypot(*vc))
    if speed > 0:
        d = vc / speed * 0.3 * half
        ax.annotate("", xy=(xlim[0] + 0.15 * half + d[0], ylim[1] - 0.15 * half + d[1]),
                    xytext=(xlim[0] + 0.15 * half, ylim[1] - 0.15 * half),
                    arrowprops={"arrowstyle": "->", "color": "C2", "lw": 2})
        ax.text(xlim[0] + 0.05 * half, ylim[1] - 0.35 * half, f"current {100 * speed:.1f} cm/s", color="C2",
                fontsize=8)
    ax.set_title(f"{env.env_id}  t = {st.t:.1f} s", fontsize=9)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    if env.render_mode == "human":
        show_in_window(env, rgb)
        return None
    return rgb


def interactive_backend() -> bool:
    """Whether matplotlib's backend can open a window (a GUI or web backend, not Agg, PDF, SVG, …)."""
    import matplotlib
    backend = matplotlib.get_backend().lower()
    try:
        from matplotlib.backends import BackendFilter, backend_registry
        batch = backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)
    except ImportError:                                  # matplotlib < 3.9
        from matplotlib import rcsetup
        batch = rcsetup.non_interactive_bk
    return backend not in {b.lower() for b in batch}


def show_in_window(env, rgb) -> None:
    """``render_mode="human"``: the frame in one matplotlib window, reused from step to step and shown
    for ``1 / render_fps`` s. Under a non-interactive backend (Agg on a machine without a display)
    nothing can be shown: one warning, then the steps go on without drawing or waiting."""
    import gymnasium as gym
    import matplotlib.pyplot as plt
    if not interactive_backend():
        if not getattr(env, "_human_warned", False):
            import matplotlib
            gym.logger.warn(f"render_mode='human': matplotlib's backend {matplotlib.get_backend()!r} cannot open a "
                            "window, so nothing is shown (set MPLBACKEND to an interactive backend such as "
                            "'TkAgg' or 'QtAgg', or use render_mode='rgb_array' for the frames)")
            env._human_warned = True
        return
    fig = getattr(env, "_figure", None)
    if fig is None or not plt.fignum_exists(fig.number):          # first frame, or the window was closed
        env._figure = fig = plt.figure(figsize=(4.8, 4.8))
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        env._image = ax.imshow(rgb)
    else:
        env._image.set_data(rgb)
    plt.pause(1.0 / env.metadata["render_fps"])
