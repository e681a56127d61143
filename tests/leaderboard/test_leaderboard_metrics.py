"""Leaderboard metrics against hand-computed trajectories (baselines/leaderboard/metrics.py),
and the rollout's perturbations against what they must do to a known agent."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.agents import Agent
from baselines.leaderboard import metrics as M
from baselines.leaderboard.runner import cell_metrics, rollout
from baselines.leaderboard.suites import load_config, make_env, resolve
from nonholonomic_envs.systems.unicycle import Unicycle


def test_within_tolerance_linear_norm_and_max_angle():
    mask = (False, False, True)
    e = np.array([[0.03, 0.03, 0.05], [0.03, 0.04, 0.05], [0.0, 0.0, -0.11], [0.0, 0.0, 0.099]])
    # |(0.03, 0.03)| = 0.0424 < 0.05; |(0.03, 0.04)| = 0.05 is not < 0.05; angle 0.11 > 0.1
    assert M.within_tolerance(e, mask, 0.05, 0.1).tolist() == [True, False, False, True]


def test_time_to_tolerance_enter_and_stay():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    ok = np.array([
        [False, True, False, True, True],   # enters at 1, leaves, re-enters at 3 and stays
        [True, True, True, True, True],     # inside from the start
        [False, True, True, True, False],   # leaves at the end: never "stays"
        [False, False, False, False, True],  # only the last sample
    ])
    assert M.time_to_tolerance(ok, t).tolist() == [3.0, 0.0, math.inf, 4.0]


def test_control_effort_is_the_zoh_integral():
    u = np.array([[[1.0, 2.0], [0.0, 3.0]]])  # |u|^2 = 5 then 9, each held 0.5 s
    assert M.control_effort(u, 0.5).tolist() == [7.0]


def test_path_length_of_a_polyline():
    p = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [4.0, 5.0]]])
    assert M.path_length(p).tolist() == [7.0]


def test_motion_reversals_with_deadband():
    v = np.array([
        [1.0, 0.5, -0.5, -1.0, 0.0, 1.0],          # + - (stop) + : 2 reversals
        [1.0, 0.0, 0.0, 0.5, 1e-4, -1e-4],         # tiny values inside the deadband: 0
        [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0],         # 5
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],            # 0
    ])
    assert M.motion_reversals(v, 1e-3).tolist() == [2, 0, 5, 0]


def test_peak_input_is_the_max_euclidean_norm():
    u = np.array([[[3.0, 4.0], [1.0, 0.0]], [[0.0, -2.0], [0.0, 0.0]]])
    assert M.peak_input(u).tolist() == [5.0, 2.0]


def test_constraint_residual_zero_on_arcs_and_equal_to_slip_speed():
    sys = Unicycle()
    dt = 0.1
    # exact arcs of the zero-order-hold flow: the chord points along the mean heading
    q = [np.array([0.3, -0.2, 0.4])]
    for k in range(30):
        q.append(sys.step(q[-1], np.array([1.0, 2.0 * math.sin(k)]), dt))
    q = np.asarray(q)[None]
    assert M.constraint_residual(sys, q, dt)[0] < 1e-12
    # a sideways slide of 0.1 m per 0.1 s at heading 0: lateral speed 1 m/s
    slide = np.array([[[0.0, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.2, 0.0]]])
    assert M.constraint_residual(sys, slide, dt)[0] == pytest.approx(1.0, abs=1e-12)
    # steps after the episode ended are ignored
    alive = np.array([[True, True, False]])
    jump = np.array([[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 5.0, 0.0]]])
    assert M.constraint_residual(sys, jump, dt, alive)[0] < 1e-12


def test_quantile_with_failures():
    x = np.array([1.0, 2.0, 3.0, np.inf, np.inf])
    assert M.quantile(x, 0.5) == 3.0
    assert M.quantile(x, 0.9) == math.inf
    assert M.quantile(np.array([1.0, 2.0, 3.0, 4.0]), 0.5) == 2.5


# ----- the rollout and its perturbations on agents whose motion is known in closed form ------
class ConstantAgent(Agent):
    """u = (v, 0): drives straight along its heading; records what it observes."""

    name = "const"
    v = 1.0

    def allocate(self, n_envs):
        super().allocate(n_envs)
        self.seen = []

    def act(self, obs):
        self.seen.append(np.array(obs, copy=True))
        return np.tile([self.v, 0.0], (obs.shape[0], 1))


class BangAgent(ConstantAgent):
    """v = +1, -1, +1, ...: a reversal at every step, back and forth on a segment of dt."""

    def act(self, obs):
        super().act(obs)
        k = len(self.seen) - 1
        return np.tile([1.0 if k % 2 == 0 else -1.0, 0.0], (obs.shape[0], 1))


def _cfg(suite_kind: dict | None = None, horizon: int = 20):
    suites = {"s": dict(suite_kind or {})}
    return load_config(data={
        "seed": 3, "episodes": 2, "suites": suites,
        "envs": {"Unicycle-v0": {"env_kwargs": {"dt": 0.05, "u_max": [2.0, 4.0]}, "horizon": horizon,
                                  "cases": [{"name": "A", "state": [0.0, 0.0, 0.0], "goal": [1.02, 0.0, 0.0]},
                                            {"name": "B", "state": [-1.0, 2.0, "pi/2"], "goal": [0.0, 0.0, 0.0]}]}},
    })


def _run(agent_cls, suite_kind=None, horizon=20):
    spec = resolve(_cfg(suite_kind, horizon), "Unicycle-v0", "s")
    env = make_env("Unicycle-v0", spec.env_kwargs)
    from baselines.leaderboard.runner import agent_constants

    agent = agent_cls(agent_constants(env, spec))
    ro = rollout(env, agent, spec)
    row, extra = cell_metrics(env, spec, ro)
    return spec, agent, ro, row, extra


def test_rollout_metrics_of_a_straight_drive():
    spec, agent, ro, row, extra = _run(ConstantAgent)
    T, dt = 20, 0.05
    assert ro.q.shape == (4, T + 1, 3) and ro.u.shape == (4, T, 2)
    # case A: from the origin along x for T dt = 1 s at 1 m/s, towards the goal (1.02, 0, 0)
    assert ro.q[0, -1] == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)
    assert extra["episodes"]["final_error"][0] == pytest.approx(0.02, abs=1e-12)
    # within the nominal tolerance (pos 0.05) once x > 0.97: first at the last sample, t = 1.0
    # (at t = 0.95 the error is 0.07)
    assert extra["episodes"]["time_to_tol"][0] == pytest.approx(1.0)
    # case B heads +y from (-1, 2): ends at (-1, 3), error |(-1, 3, pi/2)| in the goal frame
    assert extra["episodes"]["final_error"][1] == pytest.approx(math.sqrt(1 + 9 + (math.pi / 2) ** 2), rel=1e-12)
    assert row["effort_mean"] == pytest.approx(T * dt * 1.0)
    assert row["path_length_mean"] == pytest.approx(T * dt * 1.0)
    assert row["reversals_mean"] == 0 and row["peak_input"] == pytest.approx(1.0)
    assert row["constraint_residual_max"] < 1e-12
    assert row["episodes"] == 4 and row["ended_early"] == 0.0


def test_rollout_counts_reversals_and_path_of_back_and_forth():
    spec, agent, ro, row, extra = _run(BangAgent)
    assert extra["episodes"]["reversals"] == [19, 19, 19, 19]
    assert row["path_length_mean"] == pytest.approx(20 * 0.05)
    assert ro.q[0, -1] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)


def test_observation_noise_reaches_the_agent_not_the_env():
    spec, agent, ro, row, extra = _run(ConstantAgent, {"obs_noise": {"linear": 0.01, "angle": 0.02}}, horizon=200)
    # the true motion is exactly the noiseless one
    assert ro.q[0, -1, 0] == pytest.approx(200 * 0.05) and abs(ro.q[0, -1, 1]) < 1e-12
    # what it saw: x_e of case A is (x - 1); the noise on x_e has std 0.01
    seen = np.asarray(agent.seen)  # (T, B, 4)
    true_xe = ro.q[0, :-1, 0] - 1.02
    dev = seen[:, 0, 0] - true_xe
    assert 0.007 < np.std(dev) < 0.013 and abs(np.mean(dev)) < 0.003
    heading = np.arctan2(seen[:, 0, 3], seen[:, 0, 2])
    assert 0.014 < np.std(heading) < 0.026


def test_input_gain_mismatch_scales_the_applied_input_only():
    spec, agent, ro, row, extra = _run(ConstantAgent, {"mismatch": {"input_gain": [1.1, 0.9]}})
    assert ro.q[0, -1, 0] == pytest.approx(1.1 * 20 * 0.05)
    assert row["effort_mean"] == pytest.approx(20 * 0.05)  # the agent's own input
    assert row["path_length_mean"] == pytest.approx(1.1 * 20 * 0.05)


def test_input_disturbance_moves_a_zero_agent():
    class Zero(ConstantAgent):
        v = 0.0

    spec, agent, ro, row, extra = _run(Zero, {"input_disturbance": {"bias": 0.05, "noise": 0.0}})
    # constant bias +-0.05 u_max = +-0.1 m/s and +-0.2 rad/s for 1 s: a circular arc of length 0.1
    assert row["effort_mean"] == 0.0
    assert extra["episodes"]["path_length"] == pytest.approx([0.1] * 4, rel=1e-3)
    assert np.abs(ro.q[:, -1, 2] - ro.q[:, 0, 2]) == pytest.approx([0.2] * 4, abs=1e-12)


def test_perturbed_start_is_unseen_at_the_first_step():
    class Zero(ConstantAgent):
        v = 0.0

    spec, agent, ro, row, extra = _run(Zero, {"start_perturbation": {"linear": 0.1, "angle": 0.1}})
    env = make_env("Unicycle-v0", spec.env_kwargs)
    nominal_obs = env.observe(spec.starts, spec.goals, 0.0)
    true_obs = env.observe(ro.q[:, 0], spec.goals, 0.0)
    seen = np.asarray(agent.seen)
    assert np.allclose(seen[0], nominal_obs)          # the plan is made from the nominal start
    assert np.allclose(seen[1], true_obs, atol=1e-6)  # then the truth (zero input: it did not move)
    offset = ro.q[:, 0] - spec.starts
    assert np.all(np.abs(offset) > 0) and np.all(np.abs(offset) < 0.5)


def test_params_mismatch_names_an_existing_field():
    with pytest.raises(ValueError, match="has no parameter 'l'"):
        resolve(_cfg({"mismatch": {"params": {"l": 1.1}}}), "Unicycle-v0", "s")


def test_non_finite_actions_end_only_those_episodes():
    class HalfNan(ConstantAgent):
        def act(self, obs):
            u = super().act(obs)
            u[1] = np.nan
            return u

    spec, agent, ro, row, extra = _run(HalfNan)
    assert not ro.alive[1, 1] and ro.alive[0].all()
    assert extra["episodes"]["end_reasons"] == {"non-finite action": 1}
    assert extra["episodes"]["final_error"][1] is None  # inf: an ended episode fails


def test_params_mismatch_changes_only_the_agents_model():
    """CarLike-v0's param_mismatch suite: the agent's EnvConstants.params has the wheelbase
    1.1 l, the env integrates with l (the registered 0.5 m)."""
    from baselines.leaderboard.runner import agent_constants

    cfg = load_config()  # the shipped suites
    spec = resolve(cfg, "CarLike-v0", "param_mismatch")
    env = make_env("CarLike-v0", spec.env_kwargs)
    c = agent_constants(env, spec)
    assert c.params.l == pytest.approx(1.1 * env.system.params.l) and env.system.params.l == 0.5
    assert c.params.phi_max == env.system.params.phi_max
    nominal = agent_constants(env, resolve(cfg, "CarLike-v0", "nominal"))
    assert nominal.params == env.system.params


def test_trail_points_agree_for_every_drawer_style():
    """Row-first, coordinate-first and one-at-a-time drawers give the same path points."""
    from types import SimpleNamespace

    from baselines.leaderboard.runner import _trail_points

    def one_only(system, q):
        q = np.asarray(q, dtype=float)
        if q.ndim != 1:
            raise TypeError("one configuration at a time")
        return np.array([q[0] + math.cos(q[2]), q[1]])

    styles = {
        "row-first": lambda system, q: np.stack([np.asarray(q)[..., 0] + np.cos(np.asarray(q)[..., 2]), np.asarray(q)[..., 1]], -1),
        "coordinate-first": lambda system, q: np.asarray([q[0] + np.cos(q[2]), q[1]]),
        "one-only": one_only,
    }
    q = np.random.default_rng(1).uniform(-2, 2, size=(3, 11, 3))
    expected = np.stack([q[..., 0] + np.cos(q[..., 2]), q[..., 1]], -1)
    for name, fn in styles.items():
        env = SimpleNamespace(drawer=SimpleNamespace(trail_point=fn), system=None)
        assert np.allclose(_trail_points(env, q), expected, rtol=0, atol=1e-15), name
