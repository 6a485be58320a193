"""Closed-loop composition and simulation."""

from .blocks import AbstractBlock, ClosedLoop, WiringError
from .simulate import Result, SolverOptions, simulate

__all__ = ["AbstractBlock", "ClosedLoop", "WiringError", "Result", "SolverOptions", "simulate"]
