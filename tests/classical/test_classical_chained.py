"""Open-loop steering of the chained form (7.45), section 7.8.1, checked with solve_ivp.

The planners' segments are integrated here by an independent solve_ivp on (7.45) (not the
planner's own simulate); the sinusoidal amplitude formula is checked against solve_ivp,
which also shows the chapter's printed formula lacks the factor T (docs/errata.md).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from baselines.classical.chained import IdentityChart, plan, sampled_inputs, sinusoidal_change
from baselines.classical.openloop import UnicycleChart
from nonholonomic_envs.integrators import unicycle_flow


def chain_rhs(v):
    def rhs(t, z):
        v1, v2 = v(t)
        return np.concatenate([[v1, v2], z[1:-1] * v1])

    return rhs


def reference_averages(p, z0, chart, dt):
    """Per-period input averages of plan p by solve_ivp (rtol 1e-12) of (7.45) with U = int u
    appended (`simulate_plan(dense=True)`), U differenced on the control grid."""
    from baselines.classical.chained import simulate_plan

    sols = simulate_plan(p, z0, chart, dense=True)
    n = len(z0)
    K = int(math.ceil(p.duration / dt - 1e-9))
    grid = np.minimum(np.arange(K + 1) * dt, p.duration)

    def U(t):
        for t0, d, sol in sols:
            if t <= t0 + d + 1e-12:
                return sol(min(max(t - t0, 0.0), d))[n:]
        return sols[-1][2](sols[-1][1])[n:]

    return np.diff(np.stack([U(float(t)) for t in grid]), axis=0) / dt


def integrate(p, z0):
    z = np.asarray(z0, dtype=float)
    for seg in p.segments:
        z = solve_ivp(chain_rhs(seg.v), (0, seg.duration), z, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    return z


@pytest.mark.parametrize("method", ["sinusoidal", "piecewise", "polynomial"])
@pytest.mark.parametrize("n", [3, 4, 5])
def test_planners_reach_the_goal(method, n):
    rng = np.random.default_rng(n)
    for _ in range(3):
        z0, zf = rng.uniform(-1.5, 1.5, n), rng.uniform(-1.5, 1.5, n)
        p = plan(method, z0, zf)
        assert np.allclose(integrate(p, z0), zf, atol=1e-7), method


@pytest.mark.parametrize("method", ["piecewise", "polynomial"])
def test_intermediate_point_when_z1_does_not_change(method):
    z0 = np.array([0.3, 1.0, -2.0, 0.5])
    zf = np.array([0.3, 0.0, 0.0, 0.0])
    p = plan(method, z0, zf)
    assert len(p.segments) == (2 if method == "polynomial" else 2 * 3)
    assert np.allclose(integrate(p, z0), zf, atol=1e-7)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_sinusoidal_amplitude_formula(k):
    """One period of v1 = a sin wt, v2 = b cos kwt changes z_{k+2} by a^k b T/(k!(2w)^k)."""
    n = k + 2
    a, b, w = 0.9, -0.7, 1.7
    T = 2 * math.pi / w
    z0 = np.random.default_rng(k).uniform(-1, 1, n)
    z = solve_ivp(chain_rhs(lambda t: (a * math.sin(w * t), b * math.cos(k * w * t))), (0, T), z0, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    assert np.allclose(z[: k + 1], z0[: k + 1], atol=1e-9)  # z_1..z_{k+1} return
    change = z[k + 1] - z0[k + 1]
    assert change == pytest.approx(sinusoidal_change(a, b, k, w), rel=1e-8)
    printed = a ** k * b / (math.factorial(k) * (2 * w) ** k)  # the chapter's formula, no T
    assert abs(change - printed) > 0.5 * abs(change)


def test_time_scaling_keeps_the_path():
    z0, zf = np.array([1.0, -0.5, 2.0]), np.zeros(3)
    p = plan("polynomial", z0, zf, T=3.0)
    q = p.scaled(2.5)
    assert q.duration == pytest.approx(2.5 * p.duration)
    sp = solve_ivp(chain_rhs(p.segments[0].v), (0, 3.0), z0, dense_output=True, rtol=1e-11, atol=1e-12).sol
    sq = solve_ivp(chain_rhs(q.segments[0].v), (0, 7.5), z0, dense_output=True, rtol=1e-11, atol=1e-12).sol
    for t in np.linspace(0, 3.0, 7):
        assert np.allclose(sp(t), sq(2.5 * t), atol=1e-8)


def test_sampled_unicycle_inputs_converge_at_second_order():
    """Replaying the per-step averaged inputs under ZOH: the final error is O(dt^2)."""
    q0 = np.array([-1.0, 3.0, math.pi / 3])
    chart = UnicycleChart()
    z0 = chart.to_z(q0[None])[0]
    p = plan("sinusoidal", z0, np.zeros(3))
    errs = []
    for dt in (0.04, 0.02):
        u = sampled_inputs(p, z0, chart, dt)
        q = q0.copy()
        for uk in u:
            q = unicycle_flow(q, uk[0], uk[1], dt)
        errs.append(np.linalg.norm(q - [0, 0, 0]))
    assert errs[1] < errs[0] / 3.0 and errs[1] < 1e-3
    # the identity chart replays v itself: z1 (= integral of v1) is exact
    u = sampled_inputs(p, z0, IdentityChart(3), 0.05)
    assert np.sum(u[:, 0]) * 0.05 == pytest.approx(-z0[0], abs=1e-9)


# ----- feedback laws of the chained form ------------------------------------------------------
def test_sigma_process_chain_is_linear_time_invariant():
    """With v1 = -k z1, xi_i = z_i / z1^(i-2) obeys xi_i' = -k xi_{i-1} + k (i-2) xi_i (sympy)."""
    import sympy as sp

    n = 5
    k, t = sp.symbols("k t", positive=True)
    z = [sp.Function(f"z{i}")(t) for i in range(1, n + 1)]
    v2 = sp.Function("v2")(t)
    rates = {sp.Derivative(z[0], t): -k * z[0], sp.Derivative(z[1], t): v2}
    for i in range(2, n):
        rates[sp.Derivative(z[i], t)] = z[i - 1] * (-k * z[0])
    xi = [z[1]] + [z[i] / z[0] ** (i - 1) for i in range(2, n)]
    for j in range(1, n - 1):  # xi index j <-> chapter xi_{j+2}
        lhs = sp.diff(xi[j], t).subs(rates)
        rhs = -k * xi[j - 1] + k * j * xi[j]
        assert sp.simplify(lhs - rhs) == 0


@pytest.mark.parametrize("n", [3, 4, 5])
def test_sigma_gains_place_the_poles(n):
    from baselines.classical.chained_feedback import sigma_gains

    k = 1.3
    poles = np.array([-2.0 - 0.5 * j for j in range(n - 1)])
    K = sigma_gains(n, k, poles)
    A = np.zeros((n - 1, n - 1))
    for r in range(1, n - 1):
        A[r, r - 1], A[r, r] = -k, k * r
    B = np.eye(n - 1)[:, :1]
    eig = np.sort(np.linalg.eigvals(A - B @ K[None]).real)
    assert np.allclose(eig, np.sort(poles), atol=1e-8)


@pytest.mark.parametrize("n", [5, 6])
def test_sigma_closed_loop_peak_prediction_matches_solve_ivp(n):
    """The exact LTI peak prediction used to pick the pre-phase target equals a solve_ivp closed loop."""
    from scipy.integrate import solve_ivp

    from baselines.agents import constants_of
    from baselines.classical.chained import IdentityChart
    from baselines.classical.chained_feedback import SigmaExponentialAgent, sigma_exponential_law

    agent = SigmaExponentialAgent(constants_of(gym.make("ChainedForm-v0", n=n)), IdentityChart(n))
    rng = np.random.default_rng(n)
    for _ in range(3):
        z = np.concatenate([[rng.choice([-1, 1]) * rng.uniform(1.0, 3.0)], rng.uniform(-0.5, 0.5, n - 1)])
        xi = np.array([z[1]] + [z[i] / z[0] ** (i - 1) for i in range(2, n)])

        def rhs(t, zz):
            v = sigma_exponential_law(zz[None], agent.k, agent.K)[0]
            return np.concatenate([v, zz[1:-1] * v[0]])

        sol = solve_ivp(rhs, (0.0, 12.0), z, rtol=1e-10, atol=1e-12, max_step=0.01)
        true_peak = np.max(np.abs(sol.y[1:]))  # z2..zn (|z1| only decreases)
        assert agent._closed_loop_peak(np.array([z[0]]), xi[None])[0] == pytest.approx(true_peak, rel=5e-3)


def test_sigma_gains_documented_example():
    from baselines.classical.chained_feedback import sigma_gains

    assert np.allclose(sigma_gains(3, 1.0, np.array([-2.0, -2.5])), [5.5, -10.5])


def test_samson_chained_gains_are_hurwitz():
    from baselines.classical.chained_feedback import hurwitz_gains

    assert np.allclose(hurwitz_gains(4, 2.0), [6, 12, 8])
    for n in (3, 4, 5, 6):
        roots = np.roots(np.concatenate([[1.0], hurwitz_gains(n, 2.0)]))
        assert np.all(roots.real < 0)


# ----- agents through the registered ChainedForm-v0 --------------------------------------------
import gymnasium as gym  # noqa: E402

import nonholonomic_envs  # noqa: E402,F401
from baselines.agents import make_agent  # noqa: E402

# (agent, n) -> (horizon s or None = until the plans end, tolerance), as documented
CHAINED_TOL = {
    ("samson", 3): (40.0, 0.15),
    ("samson", 4): (40.0, 0.4),
    ("exponential", 3): (20.0, 1e-4),
    ("exponential", 4): (20.0, 1e-3),
    ("exponential", 5): (40.0, 1e-3),
    ("exponential", 6): (60.0, 1e-3),
    ("sinusoidal", 3): (None, 1e-2),
    ("sinusoidal", 5): (None, 1e-2),
    ("piecewise", 4): (None, 1e-2),
    ("polynomial", 4): (None, 1e-2),
    ("polynomial", 5): (None, 1e-2),
}


SLOW_CHAINED = {("sinusoidal", 5), ("polynomial", 5), ("samson", 4)}


@pytest.mark.parametrize("name,n", [pytest.param(*k, marks=pytest.mark.slow) if k in SLOW_CHAINED else k for k in CHAINED_TOL])
def test_chained_agents_in_the_env(name, n):
    horizon, tol = CHAINED_TOL[(name, n)]
    N = 3
    envs = [gym.make("ChainedForm-v0", n=n, terminate_on_success=False, max_episode_steps=10**6) for _ in range(N)]
    agent = make_agent(name, envs[0])
    obs = np.stack([e.reset(seed=200 + i)[0] for i, e in enumerate(envs)])
    a, _ = agent.predict(obs, episode_start=np.ones(N, dtype=bool))
    steps = int(round(horizon / 0.05)) if horizon else max(p.shape[0] for p in agent.plans) + 5
    for k in range(steps):
        if k:
            a, _ = agent.predict(obs)
        for i, e in enumerate(envs):
            obs[i], _, term, _, info = e.step(a[i])
            assert not term, (name, n, i, info)
    err = [np.linalg.norm(envs[i].unwrapped.system.relative(envs[i].unwrapped.state, envs[i].unwrapped.goal)) for i in range(N)]
    assert max(err) < tol, (name, n, err)


def test_open_loop_plans_are_memoized_per_first_observation_and_model(monkeypatch):
    """The plan cache returns what an uncached planner computes, integrates each distinct
    (model, first observation) once, and keys on the chart's parameters (the car's l)."""
    import baselines.classical.openloop as ol
    from baselines.classical.car import CarOpenLoopAgent

    calls = []
    real = ol.input_sampler  # one chained-form integration per call

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(ol, "input_sampler", counting)
    monkeypatch.setattr(ol, "_PLAN_CACHE", ol.OrderedDict())
    env = gym.make("CarLike-v0")
    agent = make_agent("polynomial", env)
    e0 = np.array([0.5, -0.4, 0.2, 0.1])
    u1, s1 = agent.make_plan(e0)
    n1 = len(calls)
    assert n1 >= 1
    u2, s2 = agent.make_plan(e0.copy())
    assert len(calls) == n1 and u2 is u1 and s2 == s1 and not u1.flags.writeable
    fresh, s3 = CarOpenLoopAgent(agent.constants, "polynomial")._make_plan(e0)
    np.testing.assert_array_equal(fresh, u1)
    assert s3 == s1
    from dataclasses import replace
    other = CarOpenLoopAgent(replace(agent.constants, params=replace(agent.constants.params, l=agent.constants.params.l * 1.1)), "polynomial")
    u4, _ = other.make_plan(e0)
    assert len(calls) > n1 and not np.array_equal(u4, u1)
    env.close()


@pytest.mark.parametrize("method", ["sinusoidal", "piecewise", "polynomial"])
@pytest.mark.parametrize("which", ["car", "unicycle", "chained5"])
def test_sampled_inputs_equal_the_integral_by_solve_ivp(method, which):
    """The per-period averages (dense z + Gauss quadrature) against an independent integration:
    solve_ivp (rtol 1e-12) of the chained form augmented with U(t) = int u dt, U sampled on
    the control grid (`simulate_plan(dense=True)`); time-scaled plans included."""
    from baselines.classical.car import CarChart

    chart, z0 = {"car": (CarChart(1.2), np.array([0.3, 0.2, -0.3, 1.0])),
                 "unicycle": (UnicycleChart(), np.array([1.0, -0.5, 2.0])),
                 "chained5": (IdentityChart(5), np.array([0.5, 0.1, -0.2, 0.3, 0.4]))}[which]
    dt = 0.05
    for s in (1.0, 1.37):
        p = plan(method, z0, chart.goal_z(), **chart.default_timing(method)).scaled(s)
        expected = reference_averages(p, z0, chart, dt)
        got = sampled_inputs(p, z0, chart, dt)
        assert got.shape == expected.shape
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
