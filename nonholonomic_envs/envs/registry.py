"""The table of registered envs: one row per ID, registered on `import nonholonomic_envs`.

Adding an env is one row here. `nonholonomic-envs list` prints this table. Every kinematic
env supports `order=2` (the second-order model (7.43), see `envs.core`); give each row an
`{"order": 2}` variant so the generic tests cover it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

__all__ = ["EnvEntry", "ENVS", "register_all", "entry"]


@dataclass(frozen=True)
class EnvEntry:
    id: str
    entry_point: str
    max_episode_steps: int
    description: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    #: None: the generic native vector env `nonholonomic_envs.envs.vector:<id>` (see there).
    vector_entry_point: str | None = None
    #: Documented kwarg variants; the test suite runs check_env and the system checks on
    #: each, so a new env (or variant) is covered without editing the tests.
    variants: tuple[dict[str, Any], ...] = ({},)


ENVS: list[EnvEntry] = [
    EnvEntry(
        id="Unicycle-v0",
        entry_point="nonholonomic_envs.envs.unicycle:UnicycleEnv",
        max_episode_steps=400,
        description="kinematic unicycle (7.26), pose stabilization",
        variants=({}, {"clock": True}, {"order": 2}),
    ),
    EnvEntry(
        id="UnicycleDynamic-v0",
        entry_point="nonholonomic_envs.envs.unicycle_dynamic:UnicycleDynamicEnv",
        max_episode_steps=400,
        description="dynamic unicycle (7.7), force/torque inputs, pose stabilization at rest",
        variants=({}, {"clock": True}, {"m": 3.0, "J": 0.4, "tau_max": (10.0, 2.0)}),
    ),
    EnvEntry(
        id="RollingDisk-v0",
        entry_point="nonholonomic_envs.envs.rolling_disk:RollingDiskEnv",
        max_episode_steps=400,
        description="vertical rolling disk (7.4)-(7.5), configuration stabilization",
        variants=({}, {"clock": True}, {"order": 2}, {"goal_conditioned": True}),
    ),
    EnvEntry(
        id="CarLike-v0",
        entry_point="nonholonomic_envs.envs.car_like:CarLikeEnv",
        max_episode_steps=600,
        description="car-like robot, rear-wheel drive (7.27) or drive='front', steering stop; parking",
        variants=({}, {"drive": "front"}, {"clock": True}, {"order": 2}),
    ),
    EnvEntry(
        id="NTrailer-v0",
        entry_point="nonholonomic_envs.envs.n_trailer:NTrailerEnv",
        max_episode_steps=800,
        description="car with N zero-hooked trailers (7.28), jackknife termination; parking",
        variants=({}, {"n_trailers": 0}, {"n_trailers": 1}, {"n_trailers": 3}, {"clock": True}, {"order": 2}, {"goal_conditioned": True}),
    ),
    EnvEntry(
        id="ChainedForm-v0",
        entry_point="nonholonomic_envs.envs.chained:ChainedFormEnv",
        max_episode_steps=400,
        description="one-chain form (7.45) of dimension n, exact polynomial flow; stabilization",
        variants=({}, {"n": 3}, {"n": 6}, {"clock": True}, {"order": 2}, {"goal_conditioned": True}),
    ),
    EnvEntry(
        id="PPR-v0",
        entry_point="nonholonomic_envs.envs.ppr:PPREnv",
        max_episode_steps=200,
        description="PPR robot under weighted pseudoinverse (7.37) or inverse='holonomic' (7.38); reconfiguration (7.48)",
        variants=({}, {"inverse": "holonomic"}, {"clock": True}, {"order": 2}, {"goal_conditioned": True}),
    ),
    EnvEntry(
        id="SpaceRobot-v0",
        entry_point="nonholonomic_envs.envs.space_robot:SpaceRobotEnv",
        max_episode_steps=600,
        description="free-floating planar n-body space robot (7.33), reconfiguration",
        variants=({}, {"n_bodies": 2}, {"n_bodies": 4}, {"clock": True}, {"order": 2}),
    ),
    EnvEntry(
        id="SpaceRobotDynamic-v0",
        entry_point="nonholonomic_envs.envs.space_robot_dynamic:SpaceRobotDynamicEnv",
        max_episode_steps=600,
        description="n-body space robot at the torque level (7.7), reduced state (theta_1, phi, v); reconfiguration at rest",
        variants=({}, {"n_bodies": 2}, {"clock": True}),
    ),
    EnvEntry(
        id="SpaceRobotPhysics-v0",
        entry_point="nonholonomic_envs.envs.space_robot_dynamic:SpaceRobotPhysicsEnv",
        max_episode_steps=600,
        description="SpaceRobotDynamic-v0 simulated by pymunk rigid bodies (same spaces)",
        variants=({}, {"clock": True}),
    ),
    EnvEntry(
        id="PlateBall-v0",
        entry_point="nonholonomic_envs.envs.plate_ball:PlateBallEnv",
        max_episode_steps=600,
        description="plate-ball system: a ball rolling without slip or spin on a plane, growth (2, 3, 5); position and orientation",
        variants=({}, {"clock": True}, {"order": 2}, {"goal_conditioned": True}),
    ),
    EnvEntry(
        id="UnicycleGoal-v0",
        entry_point="nonholonomic_envs.envs.unicycle:UnicycleEnv",
        max_episode_steps=400,
        description="kinematic unicycle (7.26), goal-conditioned (HER), random goals, sparse reward",
        kwargs={"goal_conditioned": True, "reward_type": "sparse"},
        variants=({}, {"reward_type": "dense"}, {"clock": True}),
    ),
    EnvEntry(
        id="CarLikeGoal-v0",
        entry_point="nonholonomic_envs.envs.car_like:CarLikeEnv",
        max_episode_steps=600,
        description="car-like robot (7.27), goal-conditioned (HER), random goals, sparse reward",
        kwargs={"goal_conditioned": True, "reward_type": "sparse"},
        variants=({}, {"reward_type": "dense"}, {"drive": "front"}),
    ),
    EnvEntry(
        id="SpaceRobotGoal-v0",
        entry_point="nonholonomic_envs.envs.space_robot:SpaceRobotEnv",
        max_episode_steps=600,
        description="free-floating space robot (7.33), goal-conditioned (HER), random goals, sparse reward",
        kwargs={"goal_conditioned": True, "reward_type": "sparse"},
        variants=({}, {"reward_type": "dense"}, {"n_bodies": 2}),
    ),
]


def entry(env_id: str) -> EnvEntry:
    for e in ENVS:
        if e.id == env_id:
            return e
    raise ValueError(f"unknown env id {env_id!r}; registered: {[e.id for e in ENVS]}")


def register_all() -> None:
    """Register every row of `ENVS` with Gymnasium (idempotent)."""
    for e in ENVS:
        if e.id in gym.registry:
            continue
        # one generic native vector env for every row (envs/vector.py), unless a row names another
        vector_entry_point = e.vector_entry_point or f"nonholonomic_envs.envs.vector:{e.id}"
        gym.register(
            id=e.id, entry_point=e.entry_point, max_episode_steps=e.max_episode_steps, kwargs=dict(e.kwargs),
            vector_entry_point=vector_entry_point,
        )


def describe(env_id: str) -> dict[str, Any]:
    """n, m, order (the default), orders (supported), state_dim and description of a registered env."""
    e = entry(env_id)
    env = gym.make(env_id)
    try:
        u = env.unwrapped
        return {
            "id": env_id,
            "n": int(u.system.n),
            "m": int(u.system.m),
            "order": int(getattr(u, "order", 1)),
            "orders": [int(o) for o in getattr(u, "orders", (1,))],
            "state_dim": int(u.plant.state_dim) if hasattr(u, "plant") else int(u.system.n),
            "max_episode_steps": e.max_episode_steps,
            "description": e.description,
        }
    finally:
        env.close()
