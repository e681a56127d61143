"""Gymnasium envs: the generic env (`core`), tasks, the observation codec, rendering and the registry table."""

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.observation import decode_angles, encode_angles, encoded_dim
from nonholonomic_envs.envs.registry import ENVS, register_all

__all__ = ["NonholonomicEnv", "ENVS", "register_all", "encode_angles", "decode_angles", "encoded_dim"]
