"""Guidance laws and paths."""

from .ilos import IntegralLOSGuidance, crab_angle
from .paths import StraightLine

__all__ = ["IntegralLOSGuidance", "StraightLine", "crab_angle"]
