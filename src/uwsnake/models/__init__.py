"""Robot models: the complex model (2.18) and the control-oriented model (2.33)."""

from .base import AbstractRobotModel
from .complex import ComplexModel
from .control_oriented import ControlOrientedModel
from .hydrodynamics import FluidModel

__all__ = ["AbstractRobotModel", "ComplexModel", "ControlOrientedModel", "FluidModel", "MODELS"]

#: Scenario name -> model class.
MODELS = {"complex": ComplexModel, "control_oriented": ControlOrientedModel}
