"""The computed-torque feedback (7.42) of section 7.6 as a Gymnasium wrapper.

`ComputedTorque(gym.make("UnicycleDynamic-v0"), a_max=(4.0, 8.0))` takes the reduced
accelerations a as actions and applies

    tau = (G^T(q) S(q))^{-1} (M(q) a + m(q, v))                               (7.42)

to the dynamic env, evaluated at the state at the start of each control period and held
over it (zero-order hold). The inner loop uses the plant's exact model and full state, as
the chapter assumes ((i) the model is known, (ii) the state is measured); it is part of the
plant side, not of the agent. The result behaves as the second-order kinematic model (7.43),
so an agent written for `order=2` of the kinematic env runs on the dynamic env unchanged.

Exactness: with continuous tau(t) the closed loop is exactly (7.43). With the zero-order
hold it is exact when M, m and G^T S stay constant over a period (the unicycle of 7.7:
M = diag(m, J), m = 0, so the wrapped UnicycleDynamic-v0 steps exactly like
Unicycle-v0(order=2)); otherwise the error is O(dt) per period.
Torques beyond tau_max are clipped by the wrapped env (its documented behaviour) and then
vdot != a; `info["torque_saturated"]` is True on such steps. Observation and reward are
the wrapped env's (its reward charges |tau / tau_max|^2).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from nonholonomic_envs.envs.core import validate_action
from nonholonomic_envs.systems.base import real_array

__all__ = ["ComputedTorque"]


class ComputedTorque(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Actions a (reduced accelerations, Box(-a_max, a_max)) -> torques tau of (7.42)."""

    def __init__(self, env: gym.Env, a_max: Any) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, a_max=a_max)
        gym.Wrapper.__init__(self, env)
        plant = env.unwrapped.plant
        if not hasattr(plant, "computed_torque"):
            raise ValueError(
                f"ComputedTorque needs a dynamic env (a plant with forces/torques as inputs); {env.spec.id if env.spec else env} has plant {plant!r}"
            )
        if not plant.reduced.fully_actuated:
            raise ValueError("ComputedTorque needs G^T S square and invertible (the assumption behind (7.42))")
        m = plant.system.m
        try:
            a = real_array(a_max)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"a_max must be {m} finite numbers > 0, got {a_max!r}") from exc
        if a.ndim == 0:
            a = np.full(m, float(a))
        if a.shape != (m,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise ValueError(f"a_max must be {m} finite numbers > 0, got {np.asarray(a_max).tolist()}")
        self.a_max = a
        self.action_space = spaces.Box(-a.astype(np.float32), a.astype(np.float32), (m,), np.float32)

    def torque(self, a: np.ndarray) -> np.ndarray:
        """tau of (7.42) at the current state for accelerations a (validated and clipped)."""
        a = np.clip(validate_action(a, self.a_max.shape[0]), -self.a_max, self.a_max)
        u = self.env.unwrapped
        return u.plant.computed_torque(u.state, a)

    def step(self, action: Any):
        tau = self.torque(action)
        tau_max = self.env.unwrapped.u_max
        obs, reward, terminated, truncated, info = self.env.step(tau)
        info = dict(info)
        info["torque_saturated"] = bool(np.any(np.abs(tau) > tau_max))
        return obs, reward, terminated, truncated, info
