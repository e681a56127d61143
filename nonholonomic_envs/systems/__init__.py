"""Mechanical systems of chapter 7 (kinematic models of section 7.5), and the plate-ball system."""

from nonholonomic_envs.systems.base import Params, SymbolicModel, System, wrap_angle
from nonholonomic_envs.systems.car_like import CarLike, CarLikeParams
from nonholonomic_envs.systems.chained import ChainedForm, ChainedFormParams
from nonholonomic_envs.systems.n_trailer import NTrailer, NTrailerParams
from nonholonomic_envs.systems.plate_ball import PlateBall, PlateBallParams
from nonholonomic_envs.systems.ppr import PPR, PPRParams
from nonholonomic_envs.systems.rolling_disk import RollingDisk, RollingDiskParams
from nonholonomic_envs.systems.unicycle import Unicycle, UnicycleParams

__all__ = [
    "Params",
    "SymbolicModel",
    "System",
    "wrap_angle",
    "Unicycle",
    "UnicycleParams",
    "RollingDisk",
    "RollingDiskParams",
    "CarLike",
    "CarLikeParams",
    "NTrailer",
    "NTrailerParams",
    "ChainedForm",
    "ChainedFormParams",
    "PPR",
    "PPRParams",
    "PlateBall",
    "PlateBallParams",
]
