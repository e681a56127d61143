"""The fused compiled step (`nonholonomic_envs.envs.fused`) against the batched numpy methods.

The reference is `NonholonomicEnv.transition` + `observe_error`, which tests/systems/test_systems.py
checks against the sympy model and solve_ivp. The fused step must give the same state,
reward, error and flags bitwise, and the observation within one float32 rounding (its
cos/sin entries come from the flow's own cos/sin by angle addition)."""

import math

import gymnasium as gym
import numpy as np
import pytest

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.envs.fused import fused_step_for
from nonholonomic_envs.envs.tasks import PointStabilization

F32_ULP_AT_1 = 2.0**-23


def _batch(env, N, rng, goal_box):
    """States, goals and actions that hit the kernel's branches: w = 0 and tiny w, headings at
    the wrap (+-pi), actions beyond the bounds (clipping), states at the arena edge (out of
    bounds), states at the goal (success)."""
    b = float(env.task.state_bound[0])
    q = np.column_stack([rng.uniform(-b, b, N), rng.uniform(-b, b, N), rng.uniform(-math.pi, math.pi, N)])
    q[:8, 2] = [math.pi - 1e-12, -math.pi, -math.pi + 1e-15, math.pi - 0.01, 3.0, -3.0, 0.0, 1e-300]
    q[8:16, 0] = b - 1e-3  # a step may leave the arena
    if goal_box:
        goal = np.column_stack([rng.uniform(-1, 1, N), rng.uniform(-1, 1, N), rng.uniform(-math.pi, math.pi, N)])
    else:
        goal = np.tile(env.task.goal, (N, 1))
    q[16:24] = goal[16:24] + rng.normal(0, 1e-3, (8, 3))  # at the goal
    a = rng.uniform(-1.5, 1.5, (N, 2)) * env.u_max
    a[:4, 1] = 0.0
    a[4:6, 1] = [1e-300, -5e-324]
    a[16:20] = 0.0  # stay at the goal
    a[24:28] = [[1e9, -1e9], [-1e9, 1e9], [0.0, 0.0], [-0.0, -0.0]]
    return q, goal, a


@pytest.mark.parametrize("goal_box", [False, True], ids=["fixed-goal", "goal-box"])
@pytest.mark.parametrize("stop", [False, True], ids=["continue", "terminate-on-success"])
@pytest.mark.parametrize("dt", [None, 0.2, 1.0], ids=["dt-default", "dt-0.2", "dt-1"])
def test_fused_unicycle_step_equals_numpy_methods(goal_box, stop, dt):
    """dt 0.2 and 1 reach the half turns |w dt / 2| >= 0.25 (sinc's sin(x)/x branch) and
    > 1.5 (the observation's cos of the half turn from libm)."""
    kw = {"goal_low": [-1.0, -1.0, -math.pi], "goal_high": [1.0, 1.0, math.pi]} if goal_box else {}
    if dt is not None:
        kw["dt"] = dt
    env = gym.make("Unicycle-v0", terminate_on_success=stop, **kw).unwrapped
    step = fused_step_for(env)
    assert step is not None
    rng = np.random.default_rng(7)
    for N in (1, 5, 257):
        q, goal, a = _batch(env, max(N, 32), rng, goal_box)
        q, goal, a = q[:N], goal[:N], a[:N]
        fields, obs = step(q, goal, a)
        ref = env.transition(q, goal, np.zeros(N), env.clip_action(a))
        for name in ("state", "reward", "error", "success", "out_of_bounds", "terminated", "singular", "fault"):
            assert np.array_equal(fields[name], getattr(ref, name)), name
        ref_obs = env.observe_error(ref.e, np.zeros(N), ref.state)
        assert obs.dtype == ref_obs.dtype == np.float32 and obs.shape == ref_obs.shape
        assert np.array_equal(obs[:, :2], ref_obs[:, :2])  # the clipped position error: same ops
        np.testing.assert_allclose(obs, ref_obs, rtol=0, atol=F32_ULP_AT_1)
        assert env.observation_space.contains(obs[0])
        if N == 257:  # the branches were reached
            assert ref.out_of_bounds.any() and ref.success.any() and not ref.out_of_bounds.all()


def test_fused_new_heading_cos_sin_is_accurate():
    """The angle-addition cos/sin of the new heading equal cos/sin of the wrapped heading
    error to a few float64 ulps (before the float32 cast), also at the wrap."""
    env = gym.make("Unicycle-v0", goal_low=[-1.0, -1.0, -math.pi], goal_high=[1.0, 1.0, math.pi]).unwrapped
    step = fused_step_for(env)
    rng = np.random.default_rng(1)
    q, goal, a = _batch(env, 4096, rng, True)
    _, obs = step(q, goal, a)
    ref = env.transition(q, goal, np.zeros(len(q)), env.clip_action(a))
    exact = np.column_stack([np.cos(ref.e[:, 2]), np.sin(ref.e[:, 2])])
    # float32 rounding is <= half an ulp (2^-25 near 1); a few float64 ulps more at most
    assert np.max(np.abs(obs[:, 2:].astype(float) - exact)) <= 2.0**-25 + 1e-15
    assert np.mean(obs[:, 2:] == exact.astype(np.float32)) > 0.999


def test_fused_step_falls_back_on_nonfinite_rows():
    """A step whose cost overflows is not the kernel's to handle: it returns None and the
    vector env gives the numpy path's numerical fault (previous state kept, episode ends)."""
    env = gym.make("Unicycle-v0").unwrapped
    step = fused_step_for(env)
    q = np.array([[1e200, 0.0, 0.0], [1.0, 1.0, 1.0]])
    a = np.array([[1.0, 0.0], [0.0, 0.0]])
    assert step(q, q * 0, a) is None
    results = []
    for fused in (True, False):
        venv = gym.make_vec("Unicycle-v0", num_envs=2)
        venv.use_fused = fused
        venv.reset(seed=3)
        venv.state[0, 0] = 1e200  # a user's assignment far outside the arena
        results.append(venv.step(a))
    (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = results
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(te1, te2)
    assert i1["numerical_fault"][0] and te1[0] and np.all(np.isfinite(o1))


def _assert_step_equals_numpy(env, step, q, goal, a):
    N = len(q)
    out = step(q, goal, a)
    assert out is not None
    fields, obs = out
    ref = env.transition(q, goal, np.zeros(N), env.clip_action(a))
    for name in ("state", "reward", "error", "success", "out_of_bounds", "terminated"):
        got, want = np.asarray(fields[name]), np.asarray(getattr(ref, name))
        assert np.array_equal(got, want), name
        if got.dtype.kind == "f":  # also the sign of every zero
            assert np.array_equal(np.signbit(got), np.signbit(want)), name
    ref_obs = env.observe_error(ref.e, np.zeros(N), ref.state)
    assert np.array_equal(obs[:, :2], ref_obs[:, :2]) and np.array_equal(np.signbit(obs[:, :2]), np.signbit(ref_obs[:, :2]))
    np.testing.assert_allclose(obs, ref_obs, rtol=0, atol=F32_ULP_AT_1)


def test_fused_branch_free_wrap_equals_numpy_mod_on_its_whole_range():
    """The kernel's second loop wraps by one +-2 pi instead of `%`: the same values for
    every angle it accepts (theta + w dt + pi in [-2 pi, 4 pi)), checked at both ends of
    that range, at the multiples of 2 pi and at random headings over it; a heading beyond
    it is handed to the numpy path (None)."""
    env = gym.make("Unicycle-v0", goal_low=[-1.0, -1.0, -math.pi], goal_high=[1.0, 1.0, math.pi]).unwrapped
    step = fused_step_for(env)
    rng = np.random.default_rng(3)
    two_pi = 2.0 * math.pi
    edges = []
    for x in (-two_pi, 0.0, two_pi, 2.0 * two_pi):
        edges += [x, np.nextafter(x, -np.inf), np.nextafter(x, np.inf), x + 1e-12, x - 1e-12]
    xw = np.array([e for e in edges if -two_pi <= e < 2.0 * two_pi] + list(rng.uniform(-two_pi, 2.0 * two_pi, 4000)))
    N = len(xw)
    a = np.zeros((N, 2))
    a[:, 0] = rng.uniform(-1.0, 1.0, N)
    q = np.column_stack([rng.uniform(-2, 2, N), rng.uniform(-2, 2, N), xw - math.pi])  # w = 0: the wrapped value is xw - pi
    goal = np.column_stack([rng.uniform(-1, 1, N), rng.uniform(-1, 1, N), rng.uniform(-math.pi, math.pi, N)])
    _assert_step_equals_numpy(env, step, q, goal, a)
    a[:, 1] = rng.uniform(-1.0, 1.0, N) * env.u_max[1]  # and turning
    q[:, 2] = rng.uniform(-3.0 * math.pi + 0.2, 3.0 * math.pi - 0.2, N)
    _assert_step_equals_numpy(env, step, q, goal, a)
    for far in (-3.0 * math.pi - 0.1, 3.0 * math.pi + 0.1, 1e6, -1e17):
        q_far = q.copy()
        q_far[5, 2] = far
        a_far = a.copy()
        a_far[5, 1] = 0.0
        assert step(q_far, goal, a_far) is None, far


def test_fused_goal_heading_zeros_keep_their_sign():
    """The kernel reuses the goal heading's cos/sin while it repeats; +0.0 and -0.0 are
    different inputs to sin (and to the observation's sign of zero) and are not reused."""
    env = gym.make("Unicycle-v0").unwrapped
    step = fused_step_for(env)
    N = 64
    q = np.zeros((N, 3))
    q[::3, 1] = 1.0  # dy != 0 with cos = 1: ey = -sin(goal) dy + ...
    goal = np.zeros((N, 3))
    goal[1::2, 2] = -0.0
    goal[10:14, 2] = 0.3
    a = np.zeros((N, 2))
    _assert_step_equals_numpy(env, step, q, goal, a)


@pytest.mark.parametrize("goal_box", [False, True], ids=["fixed-goal", "goal-box"])
def test_fused_reset_rows_equal_numpy_methods(goal_box):
    """The autoreset rows' observation, error and success (`FusedStep.reset_rows`) against
    `error`, `error_norm`, `is_success` and `observe_error`; other rows untouched; a heading
    far outside [-pi, pi) is handed back (False)."""
    kw = {"goal_low": [-1.0, -1.0, -math.pi], "goal_high": [1.0, 1.0, math.pi]} if goal_box else {}
    env = gym.make("Unicycle-v0", **kw).unwrapped
    fused = fused_step_for(env)
    rng = np.random.default_rng(5)
    N = 300
    q, goal, _ = _batch(env, N, rng, goal_box)
    idx = np.sort(rng.choice(N, size=120, replace=False))
    idx = np.union1d(idx, np.arange(24))  # the wrap headings and the rows at the goal
    error, success = np.full(N, -7.0), np.zeros(N, dtype=bool)
    obs = np.full((N, 4), 9.0, dtype=np.float32)
    assert fused.reset_rows(q, goal, idx, error, success, obs)
    e = env.task.error(q[idx], goal[idx])
    assert np.array_equal(error[idx], env.task.error_norm(e))
    assert np.array_equal(success[idx], env.task.is_success(e)) and success[idx].any()
    ref_obs = env.observe_error(e, np.zeros(len(idx)), q[idx])
    assert obs.dtype == ref_obs.dtype and np.array_equal(obs[idx], ref_obs)
    assert np.array_equal(np.signbit(obs[idx]), np.signbit(ref_obs))
    rest = np.setdiff1d(np.arange(N), idx)
    assert np.all(error[rest] == -7.0) and not success[rest].any() and np.all(obs[rest] == 9.0)
    q[idx[3], 2] = 40.0
    assert not fused.reset_rows(q, goal, idx, error, success, obs)


class _OtherReward(PointStabilization):
    def reward(self, e, u, u_max, dt, out_of_bounds):
        return super().reward(e, u, u_max, dt, out_of_bounds) - 1.0


def test_fused_step_applies_only_to_the_arithmetic_it_reproduces():
    assert fused_step_for(gym.make("Unicycle-v0").unwrapped) is not None
    for env_id, kw in [("Unicycle-v0", {"clock": True}), ("UnicycleDynamic-v0", {}), ("CarLike-v0", {}), ("ChainedForm-v0", {})]:
        assert fused_step_for(gym.make(env_id, **kw).unwrapped) is None, (env_id, kw)
    env = gym.make("Unicycle-v0").unwrapped
    env.task.__class__ = _OtherReward  # a task that overrides the reward
    assert fused_step_for(env) is None


def test_vector_env_drops_the_fused_step_after_a_monkeypatch():
    """An instance attribute shadowing a method the kernel reproduces (a test's monkeypatch,
    a user's experiment) switches the vector env back to the numpy methods."""
    venv = gym.make_vec("Unicycle-v0", num_envs=64)
    venv.reset(seed=0)
    assert venv._fused_step() is not None
    a = venv.action_space.sample()
    task = venv.env.task
    task.reward = lambda e, u, u_max, dt, oob: PointStabilization.reward(task, e, u, u_max, dt, oob) * 0.0 - 2.0
    _, r, _, _, _ = venv.step(a)
    assert venv._fused is None
    assert np.all(r == -2.0)  # the first step after reset: no sub-env is autoreset


def test_fused_vector_env_equals_numpy_vector_env():
    """Many sub-envs through autoresets: the fused vector env and the numpy one agree."""
    runs = []
    for fused in (True, False):
        venv = gym.make_vec("Unicycle-v0", num_envs=300, max_episode_steps=30, state_bound=2.5)
        venv.use_fused = fused
        obs, _ = venv.reset(seed=11)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(70):
            res = venv.step((rng.uniform(-1.3, 1.3, (300, 2)) * venv.single_action_space.high).astype(np.float32))
            out.append(res)
        assert (venv._fused is not None) == fused
        runs.append((out, venv.state.copy()))
    (a, sa), (b, sb) = runs
    assert np.array_equal(sa, sb)
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=0)
    ended = 0
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_allclose(x[0], y[0], rtol=0, atol=F32_ULP_AT_1)
        for k in (1, 2, 3):
            assert np.array_equal(x[k], y[k])
        for key in ("error", "is_success", "t", "out_of_bounds"):
            assert np.array_equal(x[4][key], y[4][key]), key
        ended += int(np.sum(x[2] | x[3]))
    assert ended > 300
