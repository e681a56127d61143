"""Mechanical systems of chapter 7 (kinematic models of section 7.5)."""

from nonholonomic_envs.systems.base import Params, SymbolicModel, System, wrap_angle
from nonholonomic_envs.systems.unicycle import Unicycle, UnicycleParams

__all__ = ["Params", "SymbolicModel", "System", "wrap_angle", "Unicycle", "UnicycleParams"]
