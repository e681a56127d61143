"""NTrailer-v0: point stabilization of a car towing N trailers (section 7.5.1, eq. (7.28))."""

from __future__ import annotations

from typing import Any

import numpy as np

from nonholonomic_envs.envs.car_like import SteeredStabilization
from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.rendering import n_trailer as n_trailer_drawer
from nonholonomic_envs.kernels.codegen import Wrap
from nonholonomic_envs.systems.base import System
from nonholonomic_envs.systems.n_trailer import NTrailer

__all__ = ["NTrailerEnv", "TrailerStabilization"]


class TrailerStabilization(SteeredStabilization):
    """`SteeredStabilization` for the N-trailer: phi at index 2; shape = (phi, theta_i - theta_{i-1});
    starts are drawn from the box and redrawn while jackknifed."""

    phi_index = 2
    start_heading = 0.7  # every heading in [-0.7, 0.7] rad: relative angles <= 1.4 < pi/2
    max_draws = 1000

    @classmethod
    def defaults_for(cls, system: System) -> dict[str, Any]:
        sp = min(cls.start_phi, float(system.params.phi_max))
        # |theta_i| <= h < jackknife_angle / 2 keeps every default start non-jackknifed, also
        # for small jackknife angles (the default pi/2 gives h = start_heading)
        h = [min(cls.start_heading, 0.45 * float(system.params.jackknife_angle))] * (system.n_trailers + 1)
        return {"start_low": [-2.0, -2.0, -sp] + [-v for v in h], "start_high": [2.0, 2.0, sp] + h}

    def __init__(self, system: System, config=None, **kwargs: Any) -> None:
        super().__init__(system, config, **kwargs)
        if np.any(system.singular(self.goal)):
            raise ValueError(f"goal={self.goal.tolist()} is jackknifed (some |theta_i - theta_(i-1)| >= jackknife_angle={system.params.jackknife_angle:g})")

    def sample_start(self, rng: np.random.Generator, goal: np.ndarray) -> np.ndarray:
        for _ in range(self.max_draws):
            q = self.system.wrap(rng.uniform(self.start_low, self.start_high))
            if not bool(self.system.singular(q)):
                return q
        raise ValueError(f"start_low/start_high: no non-jackknifed start found in {self.max_draws} draws; narrow the heading ranges")

    def shape(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        return np.concatenate([q[..., 2:3], self.system.relative_angles(q)], axis=-1)

    def kernel_shape_expr(self, q):
        return [q[2]] + [Wrap(q[i] - q[i - 1]) for i in range(4, self.system.n)]


class NTrailerEnv(NonholonomicEnv):
    r"""
    ## Description

    The N-trailer robot of De Luca & Oriolo, section 7.5.1, Fig. 7.5: a rear-wheel-drive
    car-like robot (wheelbase l) towing N one-axle trailers, each hinged at the axle midpoint
    of the previous body (zero hooking), trailer i with hinge-to-hinge length l_i.
    Configuration q = (x, y, phi, theta_0, theta_1, ..., theta_N) in R^(N+4): rear-axle
    midpoint of the car, steering angle, car heading theta_0 and trailer headings. Inputs:
    rear-wheel driving velocity u1 and steering velocity u2. Model (7.28):

        xdot = cos(theta_0) u1,  ydot = sin(theta_0) u1,  phidot = u2,  thetadot_0 = tan(phi) u1 / l,
        thetadot_i = -(1/l_i) prod_{j=1}^{i-1} cos(theta_j - theta_{j-1}) sin(theta_i - theta_{i-1}) u1.

    The N + 2 rolling constraints are those of section 7.5.1 (`system.A`). The steering angle
    has the steering stop |phi| <= phi_max < pi/2 of `CarLike-v0`.

    **Jackknife.** At |theta_i - theta_{i-1}| = pi/2 the factor cos(theta_i - theta_{i-1}) of
    (7.28) vanishes: trailer i's axle stops and every trailer behind it is no longer driven;
    past it, backing folds the train. When some |wrap(theta_i - theta_{i-1})| >=
    jackknife_angle (default pi/2), i = 1..N, the episode terminates with
    `info["jackknife"] = True` (no extra penalty: the lost future cost already counts).

    The task is to park the train at a goal configuration (default: the origin, all bodies
    aligned with the x axis, wheels straight). Integration: RK4 with 4 substeps per period.

    ## Action Space

    `Box(-u_max, u_max, (2,), float32)`, default u_max = (1.0, 2.0).

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | rear-wheel driving velocity u1 | -1.0 | 1.0 | m/s |
    | 1 | steering velocity u2 = phidot | -2.0 | 2.0 | rad/s |

    ## Observation Space

    The error in the goal frame of the car, e = (x_e, y_e, phi_e, theta_0e, ..., theta_Ne):
    (x_e, y_e) = R(theta_0f)^T (p - p_f), every angle differenced and wrapped; then the shape
    angles (phi, theta_1 - theta_0, ..., theta_N - theta_{N-1}), on which (7.28) depends and
    which SE(2) leaves alone. Angles encoded as (cos, sin): shape (4N + 8,) (16 for N = 2),
    plus 2k with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0, 1 | x_e, y_e (goal frame of the car) | -2 sqrt(N+4) b | 2 sqrt(N+4) b | m |
    | 2, 3 | cos, sin of phi_e | -1 | 1 | |
    | 4 + 2i, 5 + 2i | cos, sin of theta_ie, i = 0..N | -1 | 1 | |
    | 2N + 6, 2N + 7 | cos(phi), sin(phi) | -1 | 1 | |
    | 2N + 8 + 2(i-1), +1 | cos, sin of theta_i - theta_{i-1}, i = 1..N | -1 | 1 | |

    ## Rewards

    r = -dt (x_e^2 + y_e^2 + 0.5 sum of squared angle errors + 0.01 |u / u_max|^2); weights set
    by `error_weights` and `input_weight`. Leaving the arena adds -`out_of_bounds_penalty`.

    ## Starting State

    x, y uniform in [-2, 2] m, phi uniform in [-min(0.3, phi_max), min(0.3, phi_max)], every
    heading theta_0..theta_N uniform in [-h, h] rad, h = min(0.7, 0.45 jackknife_angle) (so no
    default start is jackknifed; draws are repeated while jackknifed). Goal: the origin.
    `reset(options={"state": q0, "goal": qf})` sets either (not jackknifed, |phi| <= phi_max).

    ## Episode End

    * Termination: success (|(x_e, y_e)| < 0.05 m and every angle error < 0.1 rad); jackknife
      (`info["jackknife"] = True`); |x| or |y| > state_bound (`info["out_of_bounds"]`).
    * Truncation: 800 steps (40 s at dt = 0.05 s).

    ## Arguments

    `gym.make("NTrailer-v0", n_trailers=2, l=0.5, l_i=0.5, phi_max=pi/4, jackknife_angle=pi/2,
    dt=0.05, u_max=(1.0, 2.0), ...)` plus the task arguments of `Unicycle-v0`. n_trailers is an
    integer >= 0 (0: the car alone, in these coordinates); l > 0; l_i > 0, one length or one
    per trailer; phi_max in (0, pi/2); jackknife_angle in (0, pi). Invalid values raise
    `ValueError` naming the argument.

    With `order=2`: the second-order kinematic model (7.43), state (q, v1, v2) with v_i the
    order-1 input u_i, action the accelerations (a1, a2) = (v1dot, v2dot) bounded by `a_max`
    (default (2, 4)), observation followed by (v1, v2), success also at rest; see `envs.core`.
    """

    system_cls = NTrailer
    task_cls = TrailerStabilization
    system_kwargs = ("n_trailers",)
    env_defaults = {"dt": 0.05, "u_max": (1.0, 2.0), "render_extent": (-4.5, 4.5, -4.5, 4.5)}
    drawer = n_trailer_drawer

    def agent_constants(self) -> dict[str, Any]:
        N = self.system.n_trailers
        return {
            "n_trailers": N,
            "trailer_lengths": tuple(float(v) for v in self.system.lengths),
            "shape_angles": ("phi",) + tuple(f"theta_{i}-theta_{i - 1}" for i in range(1, N + 1)),
        }
