"""The spectral execution of the open-loop plans (section 7.8.1) against independent references.

`chained.input_sampler` computes the chained trajectory of (7.45) by piecewise Chebyshev
integration of the iterated integrals z_k = z_k0 + int z_{k-1} v1 (`spectral`); here it is
compared with `solve_ivp` (DOP853, rtol 1e-12) of (7.45) written out in this file, and the
Chebyshev tools with numpy's exact polynomial integration.
"""


import numpy as np
import pytest
from numpy.polynomial import Polynomial
from scipy.integrate import solve_ivp
from test_classical_chained import chain_rhs, reference_averages  # solve_ivp references of (7.45)

import baselines.classical.chained as ch
from baselines.classical import spectral
from baselines.classical.car import CarChart
from baselines.classical.chained import IdentityChart, plan, sampled_inputs
from baselines.classical.openloop import UnicycleChart


def reference_trajectory(p, z0):
    """Dense solve_ivp solutions of (7.45) per segment: [(segment start, sol), ...]."""
    z = np.asarray(z0, dtype=float)
    out, t0 = [], 0.0
    for seg in p.segments:
        sol = solve_ivp(chain_rhs(seg.v), (0.0, seg.duration), z, method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
        out.append((t0, sol.sol))
        z = sol.y[:, -1]
        t0 += seg.duration
    return out


# ----- the Chebyshev tools ---------------------------------------------------------------------
@pytest.mark.parametrize("N", [8, 33, 64])
def test_lobatto_integrates_polynomials_exactly(N):
    rng = np.random.default_rng(N)
    L = spectral.lobatto(N)
    f = Polynomial(rng.normal(size=N))  # degree N - 1: interpolated exactly
    F = f.integ(lbnd=-1.0)
    np.testing.assert_allclose(L.cum @ f(L.x), F(L.x), rtol=0, atol=1e-12 * np.max(np.abs(F(L.x))))
    anti = L.anti @ f(L.x)
    y = np.linspace(-1, 1, 17)
    np.testing.assert_allclose(np.polynomial.chebyshev.chebval(y, anti), F(y), rtol=0, atol=1e-12 * np.max(np.abs(F(y))))
    assert L.x[0] == -1.0 and L.x[-1] == 1.0 and np.all(np.diff(L.x) > 0)
    np.testing.assert_allclose(spectral.vander_t(y, N), np.polynomial.chebyshev.chebvander(y, N).T, rtol=0, atol=1e-13)


def test_resolved_tells_resolved_from_unresolved():
    L16, L64 = spectral.lobatto(16), spectral.lobatto(64)
    f = lambda x: np.exp(np.sin(3 * x))  # noqa: E731
    assert not spectral.resolved(L16, f(L16.x))
    assert spectral.resolved(L64, f(L64.x))
    assert spectral.resolved(L64, np.stack([f(L64.x), L64.x ** 3], axis=-1))
    assert not spectral.resolved(L64, np.stack([f(L64.x), np.abs(L64.x)], axis=-1))  # |x|: a kink
    # rounding noise (1e-13 relative) is a plateau that bisection cannot remove: accepted;
    # noise at 1e-8 is not (it would be an error of that size)
    rng = np.random.default_rng(0)
    big = 1e3 * f(L64.x)
    assert spectral.resolved(L64, big * (1 + 3e-13 * rng.normal(size=64)))
    assert not spectral.resolved(L64, big * (1 + 1e-8 * rng.normal(size=64)))
    assert spectral.resolved(L64, np.full(64, np.nan))  # not refinable: left to the caller
    with pytest.raises(ValueError, match="N must be"):
        spectral.Lobatto(3)


# ----- the chained trajectory --------------------------------------------------------------------
CASES = [  # (method, z0, zf): one-leg and intermediate-point (two-leg) plans, n = 3..6
    ("sinusoidal", [1.0, -0.5, 2.0], [0.0, 0.0, 0.0]),
    ("sinusoidal", [0.4, 0.3, -0.8, 0.6], [0.0, 0.0, 0.0, 0.0]),
    ("sinusoidal", [-0.3, 0.8, 0.5, -0.9, 0.7], [0.2, 0.0, 0.0, 0.1, 0.0]),
    ("sinusoidal", [0.5, -0.6, 0.4, 0.9, -0.7, 0.8], np.zeros(6)),
    ("piecewise", [1.0, -0.5, 2.0], [0.0, 0.0, 0.0]),
    ("piecewise", [0.3, 1.0, -2.0, 0.5], [0.3, 0.0, 0.0, 0.0]),  # z1 unchanged: two legs
    ("piecewise", [2.5, 0.4, -0.6, 0.8, 0.3], np.zeros(5)),
    ("piecewise", [0.5, -0.6, 0.4, 0.9, -0.7, 0.8], np.zeros(6)),
    ("polynomial", [1.0, -0.5, 2.0], [0.0, 0.0, 0.0]),
    ("polynomial", [0.3, 1.0, -2.0, 0.5], [0.3, 0.0, 0.0, 0.0]),
    ("polynomial", [-3.0, 0.4, -0.6, 0.8, 0.3], np.zeros(5)),
    ("polynomial", [0.5, -0.6, 0.4, 0.9, -0.7, 0.8], np.zeros(6)),
]


@pytest.mark.parametrize("method,z0,zf", CASES)
def test_chain_trajectory_matches_solve_ivp(method, z0, zf):
    """z at every Chebyshev node of every piece equals solve_ivp of (7.45) (rtol 1e-12)."""
    z0, zf = np.asarray(z0, dtype=float), np.asarray(zf, dtype=float)
    n = z0.shape[0]
    p = plan(method, z0, zf, **IdentityChart(n).default_timing(method))
    if method != "sinusoidal" and abs(zf[0] - z0[0]) < IdentityChart(n).default_timing(method).get("min_dz1", 0.5):
        assert len(p.segments) == 2 * (n - 1 if method == "piecewise" else 1)  # via the intermediate point
    ref = reference_trajectory(p, z0)
    pieces = ch._chain_pieces(p, z0, [ch.MAX_PIECES])
    assert {pc.segment for pc in pieces} == set(range(len(p.segments)))
    L = spectral.lobatto(ch.CHAIN_NODES)
    scale = max(1.0, float(np.max(np.abs([pc.Z for pc in pieces]))))
    for pc in pieces:
        s = pc.a + 0.5 * pc.h * (L.x + 1.0)
        expected = ref[pc.segment][1](s).T
        np.testing.assert_allclose(pc.Z, expected, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(pieces[-1].Z[-1], zf, atol=1e-9)


def test_polynomial_plan_chain_is_the_exact_polynomial():
    """With v1 = a and v2 a polynomial the chain is polynomial in t (numpy, exactly)."""
    z0 = np.array([-3.0, 0.4, -0.6, 0.8, 0.3, -0.2])
    p = plan("polynomial", z0, np.zeros(6))
    (seg,) = p.segments
    T = seg.duration
    a = float(seg.v(0.0)[0])
    t = np.linspace(0.0, T, 9)
    v2 = Polynomial.fit(t, seg.v(t)[1], 4, domain=[0, T], window=[0, T])
    z = [Polynomial([z0[0], a]), v2.integ(lbnd=0.0) + z0[1]]
    for k in range(2, 6):
        z.append((a * z[-1]).integ(lbnd=0.0) + z0[k])
    pieces = ch._chain_pieces(p, z0, [ch.MAX_PIECES])
    assert len(pieces) == 1  # resolved without bisection
    L = spectral.lobatto(ch.CHAIN_NODES)
    s = 0.5 * T * (L.x + 1.0)
    np.testing.assert_allclose(pieces[0].Z, np.stack([zk(s) for zk in z], axis=-1), rtol=0, atol=1e-11)


# ----- the per-period averages --------------------------------------------------------------------


@pytest.mark.parametrize("method,z0,zf", [c for c in CASES if len(c[1]) >= 4])
def test_sampled_chained_inputs_match_solve_ivp(method, z0, zf):
    """IdentityChart, n = 4..6, one- and two-leg plans, unscaled and time-scaled."""
    z0 = np.asarray(z0, dtype=float)
    chart = IdentityChart(z0.shape[0])
    p = plan(method, z0, np.asarray(zf, dtype=float), **chart.default_timing(method))
    sample = ch.input_sampler(p, z0, chart)
    for s in (1.0, 2.73):
        expected = reference_averages(p.scaled(s), z0, chart, 0.05)
        got = sample(0.05, s)
        assert got.shape == expected.shape
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * max(1.0, np.max(np.abs(expected))))


def test_sampled_inputs_far_from_the_chart_origin():
    """The car's chart at |z| ~ 3e3 (heading near pi/2): the inputs reach ~8e4 and carry
    rounding noise that no bisection removes; the averages still match solve_ivp to 1e-9
    relative, and the plan is cut into few pieces (the noise plateau is accepted)."""
    z0 = np.array([1.42397451e00, -3.26799687e03, 1.96065863e01, -3.00927669e-01])
    chart = CarChart(0.5)
    p = plan("sinusoidal", z0, chart.goal_z(), **chart.default_timing("sinusoidal"))
    assert len(ch._input_pieces(p, z0, chart)) < 100
    expected = reference_averages(p, z0, chart, 0.05)
    got = sampled_inputs(p, z0, chart, 0.05)
    assert np.max(np.abs(expected)) > 1e4
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))


@pytest.mark.parametrize("method", ["sinusoidal", "piecewise", "polynomial"])
def test_unicycle_sampled_inputs_match_solve_ivp_over_random_starts(method):
    rng = np.random.default_rng(7)
    chart = UnicycleChart()
    for _ in range(4):
        q0 = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi, 1)])
        z0 = chart.to_z(q0[None])[0]
        p = plan(method, z0, chart.goal_z(), **chart.default_timing(method))
        expected = reference_averages(p, z0, chart, 0.05)
        np.testing.assert_allclose(sampled_inputs(p, z0, chart, 0.05), expected, rtol=0, atol=1e-9 * max(1.0, np.max(np.abs(expected))))


# ----- the replay ------------------------------------------------------------------------------------
def test_open_loop_agent_replays_its_plans_row_by_row():
    """predict returns plan row k at step k (0 after the plan), per env; an episode start in
    one env re-plans that env only, from its new first observation."""
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401
    from baselines.agents import make_agent

    envs = [gym.make("ChainedForm-v0", n=4) for _ in range(3)]
    agent = make_agent("polynomial", envs[0])
    obs = np.stack([e.reset(seed=10 + i)[0] for i, e in enumerate(envs)])
    starts = np.ones(3, dtype=bool)
    plans = [agent.make_plan(agent.decode(obs[i:i + 1])[0])[0] for i in range(3)]
    K = max(p.shape[0] for p in plans)
    assert all(np.all(np.abs(p) <= agent.constants.u_max) for p in plans)  # replayed unscaled
    for k in range(K + 3):
        if k == 7:  # env 1 starts a new episode
            obs[1] = envs[1].reset(seed=99)[0]
            starts[1] = True
            plans[1] = agent.make_plan(agent.decode(obs[1:2])[0])[0]
            k1 = k
        a, _ = agent.predict(obs, episode_start=starts)
        starts[:] = False
        for i in range(3):
            j = k - k1 if (i == 1 and k >= 7) else k
            expected = plans[i][j] if j < plans[i].shape[0] else np.zeros(2)
            np.testing.assert_array_equal(a[i], expected.astype(np.float32))
        for i, e in enumerate(envs):
            obs[i] = e.step(a[i])[0]


# ----- the 1e-6 estimate and the rejection of hopeless plans ---------------------------------------
def test_estimate_then_full_accuracy_equals_full_accuracy_directly():
    """Resuming the refinement from the estimate's pieces computes what a direct full-accuracy
    sampler computes; the estimate itself is within ~1e-6 relative."""
    z0 = np.array([1.42397451e00, -3.26799687e03, 1.96065863e01, -3.00927669e-01])
    chart = CarChart(0.5)
    p = plan("sinusoidal", z0, chart.goal_z())
    both, direct = ch.input_sampler(p, z0, chart), ch.input_sampler(p, z0, chart)
    est = both.estimate(0.05, 3.0)
    full = direct(0.05, 3.0)
    scale = np.max(np.abs(full))
    np.testing.assert_allclose(both(0.05, 3.0), full, rtol=0, atol=1e-13 * scale)
    assert np.max(np.abs(est - full)) < 1e-5 * scale
    np.testing.assert_array_equal(both.estimate(0.05, 3.0), both(0.05, 3.0))  # full accuracy once known


@pytest.mark.parametrize("method,theta", [("sinusoidal", 1.53), ("polynomial", 1.55)])
def test_hopeless_plan_rejected_from_the_estimate_as_at_full_accuracy(method, theta):
    """A car start near heading pi/2 (|z| ~ 1e3-1e4) needs a time scale beyond max_plan_steps:
    no plan (u = 0), and the reported scale is the first one the saturation loop computes
    at full accuracy, to ~1e-6."""
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401
    from baselines.agents import make_agent

    agent = make_agent(method, gym.make("CarLike-v0"))
    e0 = np.array([0.5, 0.3, theta, 0.1, 0.1])
    u, s = agent._make_plan(e0)
    assert u.shape == (0, 2)
    z0 = agent.chart.to_z(e0[None])[0]
    p = plan(method, z0, agent.chart.goal_z(), **agent.timing)
    first = 1.02 * np.max(np.abs(ch.input_sampler(p, z0, agent.chart)(agent.dt, 1.0)) / agent.constants.u_max)
    assert p.duration * first / agent.dt > agent.max_plan_steps  # rejected at full accuracy too
    assert s == pytest.approx(first, rel=1e-5)
