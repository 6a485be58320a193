"""The built-in joint controllers and current observers, registered in :mod:`uwsnake.registry`.

Each kind is one :func:`~uwsnake.registry.register_component` call (docs/registry.md):

* :data:`~uwsnake.registry.JOINT_CONTROLLERS` (``joint_control.kind``): ``build(sc, model)``
  returns the block. ``feedback_linearizing`` is (2.46) on the complex model and (3.8) on the
  control-oriented model; ``pd`` is the body-shape controller (4.3) of Chapter 4, which needs the
  VHC gait (4.1) signals (a stack offers it through its ``joint_kinds``). ``options``: ``stiff``
  (the closed loop is stiff: the solver default is BDF), ``feedforward`` (the feed-forward gains
  ``k_u_lambda``, ``k_u_phi`` of (4.3) are used), ``vhc_gait`` (it needs the VHC gait (4.1)).
* :data:`~uwsnake.registry.OBSERVERS` (``observer.kind``): ``build(sc)`` returns the block that
  publishes ``current_estimate``. ``current_observer`` is (4.10)–(4.11); ``known_current`` feeds
  the true current instead (the experiments of Section 4.4.5; ``observer.enabled = false`` is the
  same choice).
* :data:`~uwsnake.registry.OFFSET_FILTERS` (``control.offset_filter.kind`` of the orientation
  controller (3.11)): ``parameters`` is the kind's dataclass (read by :func:`read_offset_filter`),
  ``build(spec)`` the block from ``phi0_cmd`` to ``phi0, dphi0, ddphi0``. ``reference`` is the
  third-order filter (3.13) (Section 3.5), ``low_pass`` the saturated first-order low-pass of
  Section 3.6.2.

The sensor kinds register next to their kernels (:mod:`uwsnake.sensors`, :mod:`uwsnake.hardware`),
the path kinds in :mod:`uwsnake.guidance.implicit`, the current fields in :mod:`uwsnake.currents`;
importing this module imports those.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import hardware as _hardware  # noqa: F401  (registers the sampled-sensor kinds)
from .. import sensors as _sensors  # noqa: F401  (registers the speed-measurement kinds)
from ..registry import (JOINT_CONTROLLERS, OBSERVERS, OFFSET_FILTERS, AbstractParameters, choose_component, param,
                        read_parameters, register_component)

__all__ = ["joint_controller", "observer_block", "ReferenceOffsetFilterSpec", "LowPassOffsetFilterSpec",
           "read_offset_filter", "offset_filter_block"]


def joint_controller(sc, model) -> Any:
    """The joint-control block ``sc.joint_kind`` names (:data:`~uwsnake.registry.JOINT_CONTROLLERS`)."""
    return JOINT_CONTROLLERS[sc.joint_kind].build(sc, model)


def observer_block(sc) -> Any:
    """The current-estimate block ``sc.observer.kind`` names (:data:`~uwsnake.registry.OBSERVERS`)."""
    return OBSERVERS[sc.observer.kind].build(sc)


# ----------------------------------------------------------------- joint controllers

def _feedback_linearizing(sc, model) -> Any:
    """(2.46) / (3.8): the feedback-linearising joint controller of ``model``."""
    from ..control.joint import joint_controller_for
    return joint_controller_for(model, sc.gains)


def _body_shape_pd(sc, model) -> Any:
    """(4.3): the PD body-shape controller with the feed-forward gains k_u_lambda, k_u_phi."""
    from ..control.vhc import BodyShapeController
    return BodyShapeController(model, kp=sc.gains.kp, kd=sc.gains.kd, k_u_lambda=sc.feedforward_gains[0],
                               k_u_phi=sc.feedforward_gains[1])


register_component(JOINT_CONTROLLERS, kind="feedback_linearizing", build=_feedback_linearizing,
                   options={"stiff": False, "feedforward": False},
                   description="feedback-linearising joint control (2.46) / (3.8)")
register_component(JOINT_CONTROLLERS, kind="pd", build=_body_shape_pd, options={"stiff": True, "feedforward": True, "vhc_gait": True},
                   note="the PD body-shape controller (4.3) enforces virtual holonomic constraints; use it with "
                        "[guidance] kind = \"path_following\" or [control] kind = \"vhc\"",
                   description="PD body-shape control (4.3) of the virtual holonomic constraints (4.1)")


# ----------------------------------------------------------------- current observers

def _current_observer(sc) -> Any:
    """(4.10)–(4.11) with z(0) from the spec."""
    from ..observers import CurrentObserver
    obs = sc.observer
    return CurrentObserver(gain=obs.gain, z0=obs.initial_state(sc.position))


def _known_current(sc) -> Any:
    """The true (constant part of the) current in place of an estimate (Section 4.4.5)."""
    from ..observers import KnownCurrent
    return KnownCurrent(np.asarray(sc.current))


register_component(OBSERVERS, kind="current_observer", build=_current_observer,
                   description="the current observer (4.10)-(4.11)")
register_component(OBSERVERS, kind="known_current", build=_known_current,
                   description="the known current instead of an estimate (Section 4.4.5)")


# ----------------------------------------------------------------- offset filters of (3.11)

#: The offset filter's block publishes these (read by the gait (3.7)).
OFFSET_OUTPUTS = ("phi0", "dphi0", "ddphi0")


@dataclass(frozen=True, kw_only=True)
class ReferenceOffsetFilterSpec(AbstractParameters):
    """``offset_filter = { kind = "reference" }``: the third-order reference filter (3.13) on φ0
    (Section 3.5), which also gives φ̇0 and φ̈0 for the gait (3.7)."""

    kind = "reference"

    omega: float = param(math.pi / 2, unit="rad/s", gt=0, doc="natural frequency of the filter (3.13)")
    zeta: float = param(1.0, gt=0, doc="damping ratio of the filter (3.13)")


def _offset_limit(tab, key: str, default: float, revolute: bool) -> float:
    """``limit``: an angle (rad, or ``limit_deg``) on a model with revolute joints (the complex
    model), a length (m) on the control-oriented one, whose offset φ0 is a prismatic joint
    coordinate."""
    if revolute:
        return tab.angle(key, default, gt=0)
    if tab.has(f"{key}_deg"):
        from .reader import ScenarioError
        raise ScenarioError(f"{tab.key(key + '_deg')}: the control-oriented model's offset is a length; "
                            f"give {tab.key(key)} in metres")
    return tab.number(key, default, gt=0)


@dataclass(frozen=True, kw_only=True)
class LowPassOffsetFilterSpec(AbstractParameters):
    """``offset_filter = { kind = "low_pass" }``: φ0 saturated at ±``limit`` and low-pass filtered
    at ``cutoff_hz`` (Section 3.6.2, the complex model); φ̇0 = φ̈0 = 0 enter the gait."""

    kind = "low_pass"

    limit: float = param(math.inf, gt=0, doc="saturation of φ0: rad (or limit_deg) on the complex model, where "
                                             "the default is 20°; m on the control-oriented model (default: none)")
    cutoff_hz: float = param(1.25, unit="Hz", gt=0, doc="cut-off frequency of the low-pass")



def read_offset_filter(tab, *, revolute: bool) -> Any:
    """The ``offset_filter`` table: its ``kind`` (:data:`~uwsnake.registry.OFFSET_FILTERS`; default
    ``low_pass`` on a revolute-joint model, ``reference`` otherwise) and that kind's parameters."""
    entry = choose_component(OFFSET_FILTERS, tab, "kind", "low_pass" if revolute else "reference")
    given = {}
    if entry.parameters is LowPassOffsetFilterSpec:      # the unit of the limit is the model's joint unit
        given["limit"] = _offset_limit(tab, "limit", math.radians(20.0) if revolute else math.inf, revolute)
    return read_parameters(entry.parameters, tab, **given)


def offset_filter_block(spec) -> Any:
    """The block of an offset-filter spec (``phi0_cmd`` in; ``phi0``, ``dphi0``, ``ddphi0`` out)."""
    return OFFSET_FILTERS[spec.kind].build(spec)


def _reference_offset_filter(spec: ReferenceOffsetFilterSpec) -> Any:
    from ..control.filters import ThirdOrderReferenceFilter
    return ThirdOrderReferenceFilter("offset_filter", input="phi0_cmd", outputs=OFFSET_OUTPUTS, omega=spec.omega,
                                     zeta=spec.zeta)


def _low_pass_offset_filter(spec: LowPassOffsetFilterSpec) -> Any:
    from ..control.filters import SaturatedLowPass
    return SaturatedLowPass("offset_filter", input="phi0_cmd", outputs=OFFSET_OUTPUTS, limit=spec.limit,
                            cutoff_hz=spec.cutoff_hz)


register_component(OFFSET_FILTERS, kind="reference", parameters=ReferenceOffsetFilterSpec,
                   build=_reference_offset_filter,
                   description="third-order reference filter (3.13) on the offset φ0 (Section 3.5)")
register_component(OFFSET_FILTERS, kind="low_pass", parameters=LowPassOffsetFilterSpec, build=_low_pass_offset_filter,
                   description="saturated first-order low-pass on the offset φ0 (Section 3.6.2)")
