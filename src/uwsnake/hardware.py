"""Controllers as they run on a real robot (thesis Sections 3.6.2, 4.4, 6.4.1, Appendix B).

Three pieces replace the ideal, continuous parts of a loop:

* :class:`ServoJoints` — position-controlled servos: each joint tracks its commanded angle through
  a proportional servo (with optional damping) and a torque limit, instead of the torque-level
  feedback-linearising or PD controller.
* :class:`SampledSensors` — positions and angles sampled at a fixed rate (motion capture at
  10 Hz, or 20 Hz for the speed tests) with optional seeded noise; velocities estimated by finite
  differences over an interval (Section 3.6.2: the CM displacement over 2 s) or by a first-order
  low-pass filter and differentiation (Section 4.4.3: 20 Hz, 0.2 Hz cut-off); θ̇_N by
  differencing successive head angles; the velocity through the water from the known current
  (Section 3.6.2, (4.17)).
* :class:`SampledController` — any stack of controller blocks run at a fixed sample period with
  zero-order hold on its commands; its continuous states (filters, integrators, compensators) are
  advanced over each period with the measurement held. :meth:`SampledController.step` is the
  same computation as a pure function, and :class:`RealTimeController` wraps it for a robot's
  real-time loop (see docs/hardware.md).

Noise is reproducible without hidden state: the noise of sample k is drawn from
``numpy.random.default_rng([seed, k])``.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from .control.vhc import wrap_angle
from .models.base import AbstractRobotModel
from .sim.blocks import AbstractBlock, ClosedLoop

__all__ = ["ServoJoints", "SampledSensors", "SampledController", "RealTimeController", "VELOCITY_ESTIMATORS"]

VELOCITY_ESTIMATORS = ("finite_difference", "low_pass")


class ServoJoints(AbstractBlock):
    """Position servos: ``u_i = sat(k_s (φ_i,cmd − φ_i) − d_s φ̇_i, ±u_max)``.

    The joint command is ``phi_ref`` (from the gait, held by a sampled controller). Mamba's servos
    have internal proportional controllers (Appendix B) whose gains the thesis does not give; the
    defaults (30 N m/rad, 0.8 N m s/rad, 5 N m) are our choice: the softest servos with which the
    Table 3.1 lateral-undulation experiment (α = 30° at 110°/s, the most demanding gait of the
    experiments) still converges to the path; softer ones (15 N m/rad) lag by ~13° and the robot
    cannot hold its heading. With these servos the 10 Hz PD heading loop (6.8) of the obstacle
    experiments, whose θ̇_N is a difference of 10 Hz samples, makes φ0 chatter sample to sample
    (a sampled-data oscillation near the Nyquist frequency, visible in the φ0 panel) while the
    clearance is kept; softer servos filter it out. The damping term
    models the servo's own friction and back-EMF.

    Parameters
    ----------
    gain : float
        k_s, N m/rad (N/m on the control-oriented model).
    damping : float
        d_s, N m s/rad.
    torque_limit : float
        u_max, N m.
    """

    name = "joint_control"
    input_names = ("plant_state", "phi_ref")
    output_names = ("u",)
    feedthrough = True

    def __init__(self, model: AbstractRobotModel, *, gain: float = 30.0, damping: float = 0.8,
                 torque_limit: float = 5.0) -> None:
        for key, v, strict in (("hardware.servo_gain", gain, True), ("hardware.servo_damping", damping, False),
                               ("hardware.torque_limit", torque_limit, True)):
            if not (v > 0 if strict else v >= 0) or not math.isfinite(v):
                raise ValueError(f"{key} = {v!r}: must be a finite number {'>' if strict else '>='} 0")
        self.model = model
        self.gain, self.damping, self.torque_limit = float(gain), float(damping), float(torque_limit)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        phi, dphi = self.model.joint_coordinates(u["plant_state"])
        raw = self.gain * (np.asarray(u["phi_ref"]) - phi) - self.damping * dphi
        return {"u": np.clip(raw, -self.torque_limit, self.torque_limit)}


class SampledSensors(AbstractBlock):
    """Motion-capture-like measurements at a fixed rate, with estimated velocities.

    Outputs have the names :class:`~uwsnake.sensors.IdealSensors` gives (so controllers do not
    change); in the logs they appear as ``measured_*`` (what was measured) and ``estimated_*``
    (what was computed from measurements).

    Parameters
    ----------
    model : AbstractRobotModel
    period : float
        Sample period, s (0.1 for 10 Hz).
    velocity : str
        ``"finite_difference"`` (displacement over ``interval``) or ``"low_pass"`` (first-order
        low-pass of the position with ``cutoff_hz``, then a backward difference).
    interval : float
        Finite-difference interval, s (a multiple of the period; 2 s in Section 3.6.2).
    cutoff_hz : float
        Low-pass cut-off, Hz (0.2 Hz in Section 4.4.3).
    speed : str
        ``"v_t_rel"``: the forward component ``[cos θ, sin θ]·(ṗ̂ − v_c)``; ``"relative_speed"``:
        ``|ṗ̂ − v_c|`` as in (4.17) and Section 3.6.2.
    head_frame_speed : bool
        If true, ``v_rel`` is reported as ``(|ṗ̂ − v_c|, 0)`` — the approximation (4.16)/(4.17) the
        experiments used for the head-frame forward speed — instead of ``R_θNᵀ(ṗ̂ − v_c)``.
    current : (2,)
        The known current used to turn absolute into relative velocity, m/s.
    epsilon : float
        Shift of the controlled point (3.2), m.
    position_noise, angle_noise : float
        Standard deviations of the position (m) and angle (rad) noise.
    seed : int
    """

    name = "sensors"
    input_names = ("plant_state",)
    output_names = ("theta", "guidance_position", "speed_forward_rel", "theta_head", "theta_head_dot", "position",
                    "v_rel")
    output_columns = {"theta": ("measured_theta",), "theta_head": ("measured_theta_head",),
                      "position": ("measured_position_x", "measured_position_y"),
                      "guidance_position": ("measured_guidance_position_x", "measured_guidance_position_y"),
                      "theta_head_dot": ("estimated_theta_head_dot",),
                      "speed_forward_rel": ("estimated_speed_forward_rel",),
                      "v_rel": ("estimated_v_rel_t", "estimated_v_rel_n")}
    feedthrough = False
    log_states = ()                             # raw buffers; the outputs are logged instead

    # state layout
    _K, _TH, _THN, _THN_DOT, _PX, _PY, _VX, _VY, _LX, _LY = range(10)

    def __init__(self, model: AbstractRobotModel, *, period: float = 0.1, velocity: str = "finite_difference",
                 interval: float = 2.0, cutoff_hz: float = 0.2, speed: str = "relative_speed",
                 head_frame_speed: bool = False, current=(0.0, 0.0), epsilon: float = 0.0,
                 position_noise: float = 0.0, angle_noise: float = 0.0, seed: int = 0) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"hardware.sensor_period = {period!r}: must be a finite number > 0 (s)")
        if velocity not in VELOCITY_ESTIMATORS:
            raise ValueError(f"hardware.velocity_estimator = {velocity!r}: must be one of {', '.join(VELOCITY_ESTIMATORS)}")
        m = int(round(interval / period))
        if velocity == "finite_difference" and (m < 1 or abs(m * period - interval) > 1e-9 * max(1.0, interval)):
            raise ValueError(f"hardware.difference_interval = {interval!r}: must be a positive multiple of the sensor "
                             f"period {period:g} s")
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
            raise ValueError(f"hardware.cutoff_hz = {cutoff_hz!r}: must be a finite number > 0 (Hz)")
        if speed not in ("v_t_rel", "relative_speed"):
            raise ValueError(f"hardware.speed = {speed!r}: must be 'v_t_rel' or 'relative_speed'")
        for key, v in (("hardware.position_noise", position_noise), ("hardware.angle_noise", angle_noise)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number >= 0")
        self.model = model
        self.sample_period = float(period)
        self.velocity, self.m = velocity, max(m, 1)
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period)
        self.speed, self.head_frame_speed = speed, bool(head_frame_speed)
        self.current = np.asarray(current, dtype=float)
        self.epsilon = float(epsilon)
        self.position_noise, self.angle_noise, self.seed = float(position_noise), float(angle_noise), int(seed)
        self.state_names = ("k", "theta_m", "theta_head_m", "theta_head_dot_e", "p_x_m", "p_y_m", "v_x_e", "v_y_e",
                            "p_x_lp", "p_y_lp") + tuple(f"buf_{i}_{c}" for i in range(self.m) for c in "xy")

    def initial_state(self) -> np.ndarray:
        return np.zeros(len(self.state_names))

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        return np.zeros_like(x)

    def _measure(self, k: int, xp: np.ndarray) -> tuple[float, float, np.ndarray]:
        th, thn = self.model.orientation(xp), self.model.heading(xp)
        p = np.array(self.model.cm_position(xp), dtype=float)
        if self.position_noise > 0 or self.angle_noise > 0:
            rng = np.random.default_rng([self.seed, k])
            p = p + rng.normal(0.0, self.position_noise, 2)
            dth = rng.normal(0.0, self.angle_noise, 2)
            th, thn = th + dth[0], thn + dth[1]
        return th, thn, p

    def update(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        k = int(round(x[self._K]))
        th, thn, p = self._measure(k, u["plant_state"])
        T = self.sample_period
        y = x.copy()
        buf = y[10:].reshape(self.m, 2)
        if k == 0:
            buf[:] = p
            y[self._LX:self._LY + 1] = p
            y[self._THN_DOT] = 0.0
            y[self._VX:self._VY + 1] = 0.0
        else:
            y[self._THN_DOT] = wrap_angle(thn - x[self._THN]) / T
            if self.velocity == "finite_difference":
                oldest = buf[k % self.m] if k >= self.m else buf[0]
                span = self.m * T if k >= self.m else k * T
                y[self._VX:self._VY + 1] = (p - oldest) / span
            else:
                lp_old = x[self._LX:self._LY + 1]
                lp = lp_old + self.alpha * (p - lp_old)
                y[self._LX:self._LY + 1] = lp
                y[self._VX:self._VY + 1] = (lp - lp_old) / T
        if k >= 1 or self.velocity != "finite_difference":
            buf[k % self.m] = p
        y[self._K] = k + 1
        y[self._TH], y[self._THN] = th, thn
        y[self._PX:self._PY + 1] = p
        return y

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        th, thn = x[self._TH], x[self._THN]
        p = x[self._PX:self._PY + 1]
        vr = x[self._VX:self._VY + 1] - self.current
        c, s = math.cos(th), math.sin(th)
        mag = math.hypot(vr[0], vr[1])
        fwd = mag if self.speed == "relative_speed" else c * vr[0] + s * vr[1]
        cn, sn = math.cos(thn), math.sin(thn)
        v_rel = np.array([mag, 0.0]) if self.head_frame_speed else np.array([cn * vr[0] + sn * vr[1],
                                                                             -sn * vr[0] + cn * vr[1]])
        return {"theta": th, "guidance_position": (p[0] + self.epsilon * c, p[1] + self.epsilon * s),
                "speed_forward_rel": fwd, "theta_head": thn, "theta_head_dot": x[self._THN_DOT],
                "position": np.array(p), "v_rel": v_rel}


class SampledController(AbstractBlock):
    """A stack of controller blocks run at a fixed sample period with zero-order hold.

    At each sample instant t_k the measurement y_k (the stack's external inputs) is read, the
    commands ``h(x_k, y_k)`` are computed and held until t_{k+1}, and the stack's continuous states
    are advanced over the period with y_k held (classical RK4 with ``substeps`` steps). Sampled
    blocks inside the stack (e.g. Algorithm 1) are updated at the controller's instants.

    The held commands are states of this block, so the loop stays restartable; every signal of
    the stack is exported (held), so the logs show what the controller computed.

    Parameters
    ----------
    blocks : sequence of AbstractBlock
        The controller (guidance, filters, heading/speed/orientation control, gait, …).
    period : float
        Sample period, s.
    probe : mapping
        Example values of the external inputs (to size the held commands), e.g. the ideal
        sensor outputs at the initial state.
    """

    name = "controller"
    feedthrough = False

    def __init__(self, blocks: Sequence[AbstractBlock], *, period: float, probe: Mapping[str, Any],
                 substeps: int = 4, name: str = "controller") -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"hardware.control_period = {period!r}: must be a finite number > 0 (s)")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ValueError(f"hardware.substeps = {substeps!r}: must be an integer >= 1")
        produced = {s for b in blocks for s in b.output_names}
        external = []
        for b in blocks:
            for s in b.input_names:
                if s not in produced and s not in external:
                    external.append(s)
        missing = [s for s in external if s not in probe]
        if missing:
            raise ValueError(f"the sampled controller needs measurements {missing} that the sensors do not provide")
        self.name = name
        self.inner = ClosedLoop(blocks, name=name, external_inputs=external)
        self.input_names = tuple(external)
        self.sample_period = float(period)
        self.substeps = substeps
        x0 = self.inner.initial_state()
        sig = self.inner.signals(0.0, x0, {k: probe[k] for k in external})
        self._exports = tuple(k for k in sig if k not in external)
        self._sizes = tuple(int(np.size(sig[k])) for k in self._exports)
        self._vector = tuple(np.ndim(sig[k]) > 0 for k in self._exports)
        self.output_names = self._exports
        self.output_columns = {k: v for b in blocks for k, v in getattr(b, "output_columns", {}).items()
                               if k in self._exports}
        self._n = len(x0)
        bare = [s.split(".", 1)[1] for s in self.inner.state_names]
        inner_names = [b if bare.count(b) == 1 else s.replace(".", "_") for b, s in zip(bare, self.inner.state_names)]
        self.state_names = (tuple(inner_names)
                            + tuple(f"held.{k}" + (f"_{i + 1}" if n > 1 else "")
                                    for k, n in zip(self._exports, self._sizes) for i in range(n)))
        self.log_states = tuple(inner_names)       # the held commands are logged as outputs

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.inner.initial_state(), np.zeros(sum(self._sizes))])

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        return np.zeros_like(x)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        out, i = {}, self._n
        for k, n, vec in zip(self._exports, self._sizes, self._vector):
            out[k] = x[i:i + n].copy() if vec else float(x[i])
            i += n
        return out

    def step(self, t: float, x_inner: np.ndarray, measurement: Mapping[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        """One sample of the controller as a pure function.

        Parameters
        ----------
        t : float
            Sample time, s.
        x_inner : ndarray
            The controller's state (``self.inner.initial_state()`` at start).
        measurement : mapping
            Values of every name in ``input_names``.

        Returns
        -------
        x_next : ndarray
            The state at t + period.
        command : dict
            Every signal of the stack at t (e.g. ``phi_ref`` for the joint servos).
        """
        meas = {k: measurement[k] for k in self.input_names}
        if self.inner.sampled:
            x_inner = self.inner.update(t, x_inner, meas)
        command = self.inner.signals(t, x_inner, meas)
        h = self.sample_period / self.substeps
        xk = np.array(x_inner, dtype=float)
        f = self.inner.derivatives
        tau = t
        for _ in range(self.substeps):                       # RK4 with the measurement held
            k1 = f(tau, xk, meas)
            k2 = f(tau + h / 2, xk + h / 2 * k1, meas)
            k3 = f(tau + h / 2, xk + h / 2 * k2, meas)
            k4 = f(tau + h, xk + h * k3, meas)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            tau += h
        return xk, {k: command[k] for k in self._exports}

    def update(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        x_next, cmd = self.step(t, x[:self._n], u)
        held = np.concatenate([np.atleast_1d(np.asarray(cmd[k], dtype=float)) for k in self._exports]) \
            if self._exports else np.zeros(0)
        return np.concatenate([x_next, held])


class RealTimeController:
    """A :class:`SampledController` for a robot's real-time loop: call :meth:`step` once per period.

    This is the one object in uwsnake that keeps state between calls (it is what a loop on a robot
    needs); the state is ``self.state`` and :meth:`reset` restores the initial one.

    Example
    -------
    >>> ctrl = RealTimeController(sampled_controller)          # doctest: +SKIP
    >>> while running:                                          # doctest: +SKIP
    ...     cmd = ctrl.step(clock(), read_sensors())            # dict of commands
    ...     send_joint_references(cmd["phi_ref"])
    """

    def __init__(self, controller: SampledController) -> None:
        self.controller = controller
        self.reset()

    @property
    def period(self) -> float:
        return self.controller.sample_period

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self.controller.input_names

    def reset(self) -> None:
        self.state = self.controller.inner.initial_state()

    def step(self, t: float, measurement: Mapping[str, Any]) -> dict[str, Any]:
        self.state, cmd = self.controller.step(t, self.state, measurement)
        return cmd
