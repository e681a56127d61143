"""Rear-wheel car (CarLike-v0) agents through the chained chart of section 7.8.1.

* the chart and input map of `baselines.classical.car` turn the env's own symbolic G(q)
  (7.27) into the chained form (7.45), n = 4 (sympy, independent of the numeric kernels);
* `CarChart.inputs` (written in z) equals the chapter's input map written in q;
* from seeded starts inside the chart (|theta_e| <= 0.5, |phi| <= 0.2) every registered agent
  reaches a documented tolerance in the env itself (terminate_on_success=False);
* batched predict equals per-env predict.
"""

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from agent_checks import check_batched_equals_single

import nonholonomic_envs  # noqa: F401
from baselines.agents import constants_of, make_agent
from baselines.classical.car import CarChart

OPEN_LOOP = ("sinusoidal", "piecewise", "polynomial")


def _chapter_inputs(th, ph, l, v1, v2, mod):
    """Section 7.8.1: u~1 = v1, u2 = -3 sin(th) sin^2(ph) / (l cos^2 th) v1 + l cos^3(th) cos^2(ph) v2; u1 = u~1 / cos(th)."""
    u1 = v1 / mod.cos(th)
    u2 = -3 * mod.sin(th) * mod.sin(ph) ** 2 / (l * mod.cos(th) ** 2) * v1 + l * mod.cos(th) ** 3 * mod.cos(ph) ** 2 * v2
    return u1, u2


def test_chart_is_the_chained_form():
    env = gym.make("CarLike-v0")
    model = env.unwrapped.system.symbolic()
    x, y, th, ph = model.q
    l = sp.Rational(str(env.unwrapped.system.params.l))
    v1, v2 = sp.symbols("v1 v2", real=True)
    z = sp.Matrix([x, sp.tan(ph) / (l * sp.cos(th) ** 3), sp.tan(th), y])
    u1, u2 = _chapter_inputs(th, ph, l, v1, v2, sp)
    zdot = z.jacobian(model.q) * (model.G * sp.Matrix([u1, u2]))
    chained = sp.Matrix([v1, v2, z[1] * v1, z[2] * v1])
    assert all(sp.simplify(d) == 0 for d in zdot - chained)
    # the numeric chart agrees with the symbolic one
    chart = CarChart(float(l))
    q = np.array([[0.3, -0.7, 0.4, -0.2], [-1.0, 0.5, -1.2, 0.6]])
    zf = sp.lambdify(model.q, z, "numpy")
    for row in q:
        assert np.allclose(chart.to_z(row[None])[0], np.asarray(zf(*row), dtype=float).ravel(), atol=1e-12)


def test_chart_inputs_equal_the_chapter_map():
    rng = np.random.default_rng(0)
    l = 0.5
    chart = CarChart(l)
    e = np.column_stack([rng.uniform(-2, 2, 50), rng.uniform(-2, 2, 50), rng.uniform(-1.4, 1.4, 50), rng.uniform(-0.7, 0.7, 50)])
    v = rng.uniform(-1, 1, (50, 2))
    u = chart.inputs(chart.to_z(e), v)
    u1, u2 = _chapter_inputs(e[:, 2], e[:, 3], l, v[:, 0], v[:, 1], np)
    assert np.allclose(u[:, 0], u1, rtol=1e-10) and np.allclose(u[:, 1], u2, rtol=1e-10, atol=1e-12)


STARTS = [np.array([0.27, -0.46, -0.46, -0.19]), np.array([0.09, 0.87, 0.32, -0.2]), np.array([-0.94, -0.75, 0.17, 0.06])]


def _rollout(name, q0, steps):
    env = gym.make("CarLike-v0", terminate_on_success=False, max_episode_steps=steps)
    obs, _ = env.reset(seed=0, options={"state": q0})
    agent = make_agent(name, env)
    peak_phi = 0.0
    for k in range(steps):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        obs, _, term, trunc, info = env.step(a)
        peak_phi = max(peak_phi, abs(env.unwrapped.state[3]))
        assert not term, info
    return env.unwrapped.state, peak_phi


@pytest.mark.parametrize("name", OPEN_LOOP)
def test_open_loop_plans_park_the_car(name):
    """Planned in chained form, replayed open loop: |q - q_f| < 5e-3 after the default 30 s."""
    for q0 in STARTS:
        q, peak = _rollout(name, q0, 600)
        assert np.max(np.abs(q)) < 5e-3, (name, q0, q)
        assert peak < np.pi / 4  # the plan never reached the steering stop


def test_samson_converges_slowly():
    """Time-varying feedback (algebraic rate): max |q| < 0.15 after 60 s from every start."""
    for q0 in STARTS:
        q, _ = _rollout("samson", q0, 1200)
        assert np.max(np.abs(q)) < 0.15, (q0, q)
        assert np.max(np.abs(q)) < 0.3 * np.max(np.abs(q0))


@pytest.mark.parametrize("name", ("samson", "polynomial"))
def test_batched_predict_equals_per_env_predict(name):
    envs = [gym.make("CarLike-v0", clock=True, terminate_on_success=False, max_episode_steps=10**6) for _ in range(3)]
    check_batched_equals_single(name, envs, [e.reset(options={"state": q0})[0] for e, q0 in zip(envs, STARTS)],
                                lambda e: e.reset(options={"state": STARTS[0]})[0])


def test_car_agents_apply_to_rear_drive_only():
    from baselines.agents import agents_for

    rear = agents_for(constants_of(gym.make("CarLike-v0")))
    front = agents_for(constants_of(gym.make("CarLike-v0", drive="front")))
    names = lambda es: {getattr(e, "name", e) for e in es}  # noqa: E731
    assert {"samson", *OPEN_LOOP} <= names(rear)
    assert not ({"samson", *OPEN_LOOP} & names(front))


def test_car_chart_closed_forms_equal_the_flat_output_recursion():
    """CarChart's closed-form to_z / from_z / inputs (section 7.8.1) are the N = 0 case of the
    general flat-output chart (`TrailerChart`), computed by Taylor jets."""
    from baselines.classical.car import CarChart
    from baselines.classical.trailer import TrailerChart

    ch = CarChart(0.7)
    rng = np.random.default_rng(3)
    B = 300
    e = np.column_stack([rng.uniform(-3, 3, (B, 2)), rng.uniform(-1.4, 1.4, B), rng.uniform(-0.7, 0.7, B), rng.uniform(-1.3, 1.3, B)])
    z = ch.to_z(e)
    ref = TrailerChart.to_z(ch, np.stack([e[:, 0], e[:, 1], e[:, 4], e[:, 2]], axis=-1))
    np.testing.assert_allclose(z, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ch.from_z(z), TrailerChart.from_z(ch, z), rtol=1e-12, atol=1e-12)
    v = rng.normal(size=(B, 2))
    np.testing.assert_allclose(ch.inputs(z, v), TrailerChart.inputs(ch, z, v), rtol=1e-12, atol=1e-12)
    bad = z.copy()
    bad[:3, 1] = np.nan
    assert np.all(ch.inputs(bad, v)[:3] == 0.0) and np.all(np.isfinite(ch.inputs(bad, v)))
