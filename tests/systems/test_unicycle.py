"""Unicycle-v0 specifics: exact flow vs solve_ivp, goal frame, reward, termination, clock."""

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nonholonomic_envs.integrators import unicycle_flow
from nonholonomic_envs.systems import Unicycle


def _ivp(q0, v, w, dt):
    sol = solve_ivp(lambda t, q: [v * np.cos(q[2]), v * np.sin(q[2]), w], (0, dt), q0, rtol=1e-12, atol=1e-13, method="DOP853")
    return sol.y[:, -1]


@pytest.mark.parametrize("w", [0.0, 1e-12, 1e-7, 1e-3, 0.7, -3.0, 25.0])
def test_exact_flow_matches_solve_ivp(w):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q0 = rng.uniform([-3, -3, -np.pi], [3, 3, np.pi])
        v = rng.uniform(-2, 2)
        for dt in (0.05, 0.5, 2.0):
            exact = unicycle_flow(q0, v, w, dt)
            ref = _ivp(q0, v, w, dt)
            assert np.allclose(exact, ref, rtol=1e-10, atol=1e-10), (q0, v, w, dt, exact - ref)


def test_sinc_is_within_an_ulp_of_the_exact_value_on_both_branches():
    """`integrators.sinc` (Taylor polynomial below SINC_POLY_MAX, sin(x)/x above) against
    sin(x)/x in 200-bit arithmetic (mpmath): at most 1 ulp everywhere, and the polynomial on
    average far below the 0.34 ulp of float sin(x)/x; batched, 0-d and the compiled kernels'
    values (`kernels.runtime.sinc`) agree bitwise, including at the branch point, 0, -0,
    subnormals and non-finite inputs."""
    import math

    import mpmath
    import numba

    from nonholonomic_envs.integrators import SINC_POLY_MAX, sinc
    from nonholonomic_envs.kernels.runtime import sinc as sinc_row

    @numba.njit
    def sinc_rows(x):
        out = np.empty_like(x)
        for i in range(x.shape[0]):
            out[i] = sinc_row(x[i])
        return out

    def sinc_scalar(v):
        return sinc_rows(np.array([v]))[0]

    rng = np.random.default_rng(3)
    edge = [SINC_POLY_MAX, -SINC_POLY_MAX, np.nextafter(SINC_POLY_MAX, 0), np.nextafter(-SINC_POLY_MAX, 0), 0.0, -0.0, 5e-324, 1e-300, 1e-8]
    x = np.concatenate([edge, rng.uniform(-SINC_POLY_MAX, SINC_POLY_MAX, 3000), rng.uniform(-1e-4, 1e-4, 500), rng.uniform(-4.0, 4.0, 1000)])
    got = sinc(x)
    assert np.array_equal(got, [sinc_scalar(float(v)) for v in x])
    assert all(sinc(v) == sinc_scalar(float(v)) for v in x[:50])
    with mpmath.workprec(200):
        exact = [float(mpmath.sin(mpmath.mpf(float(v))) / mpmath.mpf(float(v))) if v != 0 else 1.0 for v in x]
    ulps = np.abs(got - exact) / np.array([math.ulp(e) for e in exact])
    small = np.abs(x) < SINC_POLY_MAX
    assert ulps.max() <= 1.0 and np.mean(ulps[small]) < 0.05
    assert sinc(np.array([0.0, -0.0]))[0] == 1.0 and sinc_scalar(0.0) == 1.0
    with np.errstate(invalid="ignore"):  # sin(inf) is nan, with numpy's warning
        bad = sinc(np.array([np.nan, np.inf, -np.inf, 0.1]))
    assert np.all(np.isnan(bad[:3])) and bad[3] == sinc_scalar(0.1)


def test_batched_flow_equals_rowwise():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(16, 3))
    u = rng.normal(size=(16, 2))
    sysm = Unicycle()
    batched = sysm.step(q, u, 0.1)
    rows = np.stack([sysm.step(q[i], u[i], 0.1) for i in range(16)])
    assert np.array_equal(batched, rows)


def test_goal_frame_error_and_observation():
    env = gym.make("Unicycle-v0")
    goal = np.array([1.0, 2.0, np.pi / 2])
    # a pose 0.5 m ahead of the goal along its heading, rotated by 0.3 rad
    q0 = np.array([1.0, 2.5, np.pi / 2 + 0.3])
    obs, info = env.reset(options={"state": q0, "goal": goal})
    assert np.allclose(obs, [0.5, 0.0, np.cos(0.3), np.sin(0.3)], atol=1e-6)
    assert info["error"] == pytest.approx(np.hypot(0.5, 0.3))


def test_reward_is_weighted_cost():
    env = gym.make("Unicycle-v0")
    env.reset(options={"state": [1.0, 0.0, 0.0], "goal": [0.0, 0.0, 0.0]})
    u = np.array([0.0, 0.0], dtype=np.float32)
    _, r, *_ = env.step(u)
    assert r == pytest.approx(-0.05 * (1.0 ** 2))
    env.reset(options={"state": [0.0, 0.0, 1.0]})
    _, r, *_ = env.step(np.array([0.0, 2.0], dtype=np.float32))
    # theta moves to 1.1 during the step; input cost 0.01 * (2/4)^2
    assert r == pytest.approx(-0.05 * (0.5 * 1.1 ** 2 + 0.01 * 0.25))


def test_actions_are_clipped():
    env = gym.make("Unicycle-v0")
    env.reset(options={"state": [0.0, 0.0, 0.0]})
    env.step(np.array([100.0, 0.0], dtype=np.float32))
    assert env.unwrapped.state[0] == pytest.approx(2.0 * 0.05)


def test_success_termination_and_out_of_bounds():
    env = gym.make("Unicycle-v0")
    env.reset(options={"state": [0.01, 0.0, 0.0]})
    _, _, term, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert term and info["is_success"]
    env = gym.make("Unicycle-v0", terminate_on_success=False)
    env.reset(options={"state": [0.01, 0.0, 0.0]})
    _, _, term, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert not term and info["is_success"]
    env.reset(options={"state": [9.95, 0.0, 0.0]})
    _, r, term, _, info = env.step(np.array([2.0, 0.0], dtype=np.float32))
    assert term and info["out_of_bounds"] and r < -999


def test_truncation_at_registered_limit():
    env = gym.make("Unicycle-v0")
    assert env.spec.max_episode_steps == 400
    env.reset(options={"state": [1.0, 1.0, 0.0]})
    for k in range(400):
        _, _, term, trunc, _ = env.step(np.zeros(2, dtype=np.float32))
        assert not term
    assert trunc


def test_clock_features():
    env = gym.make("Unicycle-v0", clock=True, clock_frequencies=(1.0, 3.0))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8,)
    assert np.allclose(obs[4:], [0, 0, 1, 1])
    for _ in range(10):
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    t = 0.5
    assert np.allclose(obs[4:], [np.sin(t), np.sin(3 * t), np.cos(t), np.cos(3 * t)], atol=1e-6)


def test_public_attributes():
    env = gym.make("Unicycle-v0")
    env.reset(seed=0)
    u = env.unwrapped
    assert u.system.n == 3 and u.system.m == 2
    assert u.state.shape == (3,) and u.goal.shape == (3,) and u.dt == 0.05 and u.t == 0.0


def test_import_free_make():
    import subprocess
    import sys

    code = "import gymnasium as gym; e = gym.make('nonholonomic_envs:Unicycle-v0'); e.reset(seed=0); print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().endswith("ok")


def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("Unicycle-v0", render_mode="rgb_array"), str(tmp_path), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(20):
        env.step(env.action_space.sample())
    env.close()
    assert list(tmp_path.glob("*.mp4"))
