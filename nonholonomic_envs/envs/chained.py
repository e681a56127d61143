"""ChainedForm-v0: point stabilization of the one-chain form (section 7.8.1, eq. (7.45))."""

from __future__ import annotations

from typing import Any

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.rendering import chained as chained_drawer
from nonholonomic_envs.envs.tasks import PointStabilization
from nonholonomic_envs.systems.base import System
from nonholonomic_envs.systems.chained import ChainedForm

__all__ = ["ChainedFormEnv", "ChainedStabilization"]


class ChainedStabilization(PointStabilization):
    """Point stabilization with starts uniform in [-1, 1]^n (the size depends on n)."""

    @classmethod
    def defaults_for(cls, system: System) -> dict[str, Any]:
        return {"start_low": [-1.0] * system.n, "start_high": [1.0] * system.n}


class ChainedFormEnv(NonholonomicEnv):
    r"""
    ## Description

    The two-input one-chain form of De Luca & Oriolo, section 7.8.1, eq. (7.45), of dimension
    n >= 3 (kwarg `n`, default 4):

        zdot_1 = u1,  zdot_2 = u2,  zdot_k = z_{k-1} u1,  k = 3..n,

    the canonical form into which the unicycle (n = 3, section 7.8.2) and the car-like robot
    (n = 4, example of section 7.8.1) convert. u1 is the generating input; z1, z2 are the base
    variables. It is completely nonholonomic with growth vector (2, 3, ..., n) and nilpotent,
    so under the zero-order-hold input the flow is polynomial in t and integrated exactly
    (closed form in `systems/chained.py`).

    The task is to drive z to a goal (default: the origin); by Brockett's theorem no smooth
    static feedback does it (see `clock`).

    ## Action Space

    `Box(-u_max, u_max, (2,), float32)`, default u_max = (2.0, 2.0) (dimensionless).

    | Num | Action | Min | Max |
    |-----|--------|-----|-----|
    | 0 | generating input u1 | -2.0 | 2.0 |
    | 1 | u2 | -2.0 | 2.0 |

    ## Observation Space

    The chained-form error e in the goal's frame: e_1 = z_1 - g_1,
    e_k = z_k - sum_{j=2}^{k} g_j e_1^(k-j)/(k-j)! (k >= 2). It vanishes exactly at the goal
    and is itself a chained-form state driven by the same inputs (the form's symmetry group
    acts transitively; for the goal 0, e = z). `Box(float32)` of shape (n,), plus 2k with
    `clock=True`.

    | Num | Observation | Min | Max |
    |-----|-------------|-----|-----|
    | k-1 | e_k, k = 1..n | -2 sqrt(n) b | 2 sqrt(n) b |
    | n.. | with `clock=True`: sin(w_i t), then cos(w_i t) | -1 | 1 |

    (b = state_bound, default 10.)

    ## Rewards

    r = -dt (|e|^2 + 0.01 |u / u_max|^2); weights set by `error_weights`, `input_weight`.
    Leaving the box |z_k| <= state_bound adds -`out_of_bounds_penalty` once.

    ## Starting State

    z uniform in [-1, 1]^n; goal: the origin. `reset(options={"state": z0, "goal": zf})`.

    ## Episode End

    * Termination: success (|e|_2 < pos_tol = 0.05) when `terminate_on_success`; some
      |z_k| > state_bound (`info["out_of_bounds"] = True`).
    * Truncation: 400 steps (20 s at dt = 0.05).

    ## Arguments

    `gym.make("ChainedForm-v0", n=4, dt=0.05, u_max=(2.0, 2.0), ...)` plus the task arguments
    of `Unicycle-v0`. n must be an integer >= 3. Invalid values raise `ValueError`.

    With `order=2`: the second-order kinematic model (7.43), state (q, v1, v2) with v_i the
    order-1 input u_i, action the accelerations (a1, a2) = (v1dot, v2dot) bounded by `a_max`
    (default (4, 4)), observation followed by (v1, v2), success also at rest; see `envs.core`.
    """

    system_cls = ChainedForm
    task_cls = ChainedStabilization
    system_kwargs = ("n",)
    env_defaults = {"dt": 0.05, "u_max": (2.0, 2.0), "render_extent": (-2.5, 4.5, -3.5, 3.5)}
    drawer = chained_drawer

    def agent_constants(self) -> dict[str, Any]:
        return {"n": self.system.n}
