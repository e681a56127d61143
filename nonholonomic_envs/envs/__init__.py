"""Gymnasium envs: the generic env (`core`), tasks, rendering and the registry table."""

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.registry import ENVS, register_all

__all__ = ["NonholonomicEnv", "ENVS", "register_all"]
