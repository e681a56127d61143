"""N-trailer (NTrailer-v0) chained chart and agents (section 7.8.1, refs. [41, 56]).

* sympy, from the env's own G(q) (7.28): z1 = x_N, h = g1 / L_{g1} x_N, z_{k-1} = L_h z_k
  gives exactly the chained form (7.45) under u1 = v1 / L_{g1} x_N,
  u2 = (v2 - L_{g1} z2 u1) / L_{g2} z2, because z1, z3..zn do not contain phi (exact,
  structural) and z2 does; the numeric chart (jets, `baselines.classical.trailer`) equals
  these expressions and input maps at random points, and its Jacobian determinant equals
  sympy's;
* the inverse chart: from_z(to_z(q)) = q on the domain and to_z(from_z(z)) = z for any z;
* N = 0 is the car's chart of section 7.8.1 (the printed formula);
* the registered agents reach their documented tolerances from seeded starts.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from agent_checks import check_batched_equals_single

import nonholonomic_envs  # noqa: F401
from baselines.agents import agents_for, constants_of, make_agent
from baselines.classical.trailer import TrailerChart, trailer_decode
from nonholonomic_envs.systems.n_trailer import NTrailer


def _symbolic_chart(N: int, lengths):
    """(w, z(w), u-map pieces, dw/dq) in w = (x_N, y_N, psi, beta_1..beta_N, phi), from the env's G."""
    system = NTrailer(n_trailers=N, l_i=tuple(lengths) if N else 0.5)
    model = system.symbolic()
    q = list(model.q)
    x, y, ph = q[:3]
    th = q[3:]
    li = [sp.Rational(str(v)) for v in system.lengths]
    xN, yN, psi = sp.symbols("x_N y_N psi", real=True)
    b = sp.symbols(f"beta_1:{N + 1}", real=True)
    w_of_q = [x - sum(li[j] * sp.cos(th[j + 1]) for j in range(N)), y - sum(li[j] * sp.sin(th[j + 1]) for j in range(N)), th[N]]
    w_of_q += [th[i - 1] - th[i] for i in range(1, N + 1)] + [ph]
    thw = [None] * (N + 1)
    thw[N] = psi
    for i in range(N, 0, -1):
        thw[i - 1] = thw[i] + b[i - 1]
    sub = {th[i]: thw[i] for i in range(N + 1)}
    sub[x] = xN + sum(li[j] * sp.cos(thw[j + 1]) for j in range(N))
    sub[y] = yN + sum(li[j] * sp.sin(thw[j + 1]) for j in range(N))
    Jw = sp.Matrix(w_of_q).jacobian(q)
    W = [xN, yN, psi, *b, ph]
    # the env's g1, g2 pushed forward to w (each component simplified: small trig expressions)
    g1 = [sp.simplify(sp.expand_trig(e.subs(sub))) for e in Jw * model.G[:, 0]]
    g2 = [sp.simplify(sp.expand_trig(e.subs(sub))) for e in Jw * model.G[:, 1]]
    c = g1[0]  # L_{g1} x_N
    h = [sp.simplify(g / c) for g in g1]
    # the flow of h as documented in baselines/classical/trailer.py (beta_0 = phi, l_0 = l)
    l = [sp.Rational(str(system.params.l)), *li]
    bb = [ph, *b]
    cosprod = lambda i: sp.Mul(*[sp.cos(bb[j]) for j in range(i + 1, N + 1)])  # noqa: E731
    documented = [1, sp.tan(psi), sp.tan(bb[N]) / (l[N] * sp.cos(psi))]
    documented += [(sp.tan(bb[i - 1]) / (l[i - 1] * sp.cos(bb[i])) - sp.tan(bb[i]) / l[i]) / (sp.cos(psi) * cosprod(i)) for i in range(1, N + 1)]
    assert all(sp.simplify(hk - dk) == 0 for hk, dk in zip(h, documented + [0]))
    L = lambda f, g: sum(sp.diff(f, W[i]) * g[i] for i in range(len(W)))  # noqa: E731
    n = N + 4
    z = {1: xN, n: yN}
    for k in range(n, 2, -1):
        z[k - 1] = L(z[k], h)
    zs = [z[k] for k in range(1, n + 1)]
    # dz/dw is lower triangular in the orders (z1, zn, z_{n-1}, ..., z2) and
    # (x_N, y_N, psi, beta_N, ..., beta_1, phi): its determinant is the diagonal product
    rows = [zs[0], zs[-1], *zs[-2:0:-1]]
    cols = [xN, yN, psi, *b[::-1], ph]
    for r, zr in enumerate(rows):
        assert zr.free_symbols <= set(cols[: r + 1]), r
    det_zw = sp.Mul(*[sp.diff(zr, cr) for zr, cr in zip(rows, cols)])
    return W, zs, c, L(zs[1], g1), L(zs[1], g2), g2, Jw.subs(sub), det_zw


def _random_q(rng, N, size):
    rel = rng.uniform(-0.6, 0.6, (size, N))
    th_N = rng.uniform(-0.6, 0.6, (size, 1))
    th = np.concatenate([th_N + np.cumsum(rel[:, ::-1], axis=-1)[:, ::-1], th_N], axis=-1) if N else th_N
    return np.concatenate([rng.uniform(-2, 2, (size, 2)), rng.uniform(-0.7, 0.7, (size, 1)), th], axis=-1)


@pytest.mark.parametrize("N", [0, 1, 2])
def test_chart_is_the_chained_form(N):
    _check_chained_form(N)


@pytest.mark.slow
def test_chart_is_the_chained_form_three_trailers():
    _check_chained_form(3)


def _check_chained_form(N):
    lengths = [0.5, 0.7, 0.4][:N]
    W, zs, c, a, bq, g2, Jw, det_zw = _symbolic_chart(N, lengths)
    ph = W[-1]
    n = N + 4
    # g2 = d/dphi in w, so L_{g2} z_k = d z_k / d phi: zero *structurally* for k != 2
    assert list(g2) == [0] * (n - 1) + [1]
    for k, zk in enumerate(zs, start=1):
        assert (ph in zk.free_symbols) == (k == 2), k
    # hence zdot = (c u1, L_{g1}z2 u1 + L_{g2}z2 u2, z2 c u1, ..., z_{n-1} c u1), which the
    # input map u1 = v1 / c, u2 = (v2 - a u1) / bq turns into (7.45); compare the numeric chart
    f = sp.lambdify(W, [*zs, c, a, bq, det_zw], "numpy")
    fJ = sp.lambdify(W, Jw, "numpy")
    chart = TrailerChart(0.5, lengths)
    rng = np.random.default_rng(N)
    qs = _random_q(rng, N, 6)
    vs = rng.normal(size=(6, 2))
    for q, v in zip(qs, vs):
        xN, yN, psi, beta = chart.shape_coords(q[None])
        w = [xN[0], yN[0], psi[0], *beta[0, 1:], beta[0, 0]]
        vals = [float(np.asarray(e)) for e in f(*w)]
        z_ref = np.array(vals[:n])
        z_ref[0] += sum(lengths)
        cc, aa, bb, det_zw = vals[n:]
        det_wq = float(np.linalg.det(np.asarray(fJ(*w), dtype=float)))
        z = chart.to_z(q[None])[0]
        assert np.allclose(z, z_ref, rtol=1e-10, atol=1e-10), (z, z_ref)
        u_ref = np.array([v[0] / cc, (v[1] - aa * v[0] / cc) / bb])
        assert np.allclose(chart.inputs(z[None], v[None])[0], u_ref, rtol=1e-8, atol=1e-10)
        assert abs(det_zw) > 1e-6
        assert np.isclose(abs(chart.jacobian_det(q[None])[0]), abs(det_zw * det_wq), rtol=1e-9)
        assert abs(det_wq) == pytest.approx(1.0)


@pytest.mark.parametrize("N", [0, 1, 2, 3, 4])
def test_inverse_chart(N):
    chart = TrailerChart(0.5, [0.5] * N)
    rng = np.random.default_rng(10 + N)
    q = _random_q(rng, N, 20)
    assert np.allclose(chart.from_z(chart.to_z(q)), q, atol=1e-10)
    # any z comes from a configuration in the domain: the chart is global on it
    z = rng.normal(scale=2.0, size=(20, N + 4))
    q2 = chart.from_z(z)
    beta = chart.shape_coords(q2)[3]
    assert np.all(np.abs(beta) < np.pi / 2) and np.all(np.abs(q2[:, -1]) < np.pi / 2)
    assert np.allclose(chart.to_z(q2), z, rtol=1e-9, atol=1e-9)


def test_zero_trailers_is_the_chapter_car_chart():
    """N = 0: z = (x, tan(phi) / (l cos^3 theta), tan(theta), y) and the printed input map (s. 7.8.1)."""
    rng = np.random.default_rng(3)
    l = 0.5
    chart = TrailerChart(l)
    q = _random_q(rng, 0, 30)
    x, y, ph, th = q.T
    assert np.allclose(chart.to_z(q), np.stack([x, np.tan(ph) / (l * np.cos(th) ** 3), np.tan(th), y], -1), atol=1e-12)
    v = rng.normal(size=(30, 2))
    u = chart.inputs(chart.to_z(q), v)
    u2 = -3 * np.sin(th) * np.sin(ph) ** 2 / (l * np.cos(th) ** 2) * v[:, 0] + l * np.cos(th) ** 3 * np.cos(ph) ** 2 * v[:, 1]
    assert np.allclose(u, np.stack([v[:, 0] / np.cos(th), u2], -1), atol=1e-10)


def test_decode_reads_the_goal_frame_configuration():
    env = gym.make("NTrailer-v0", n_trailers=3)
    q = np.array([0.4, -0.3, 0.2, 0.3, 0.1, -0.2, 0.05])
    goal = np.array([1.0, 0.5, 0.0, 0.4, 0.4, 0.4, 0.4])
    obs, _ = env.reset(options={"state": q, "goal": goal})
    qg = trailer_decode(obs[None], env.unwrapped.system.angle_mask)[0]
    c, s = math.cos(0.4), math.sin(0.4)
    d = q[:2] - goal[:2]
    expected = np.concatenate([[c * d[0] + s * d[1], -s * d[0] + c * d[1], q[2]], q[3:] - 0.4])
    assert np.allclose(qg, expected, atol=1e-6)


# ----- agents ---------------------------------------------------------------------------------
TRAILER_AGENTS = ("samson", "sinusoidal", "piecewise", "polynomial")


def _narrow_env(N, dt=0.05, steps=800, **kw):
    """Starts inside the chart, well away from its border: headings and phi in +-0.3, +-0.2 rad."""
    h = 0.3
    return gym.make("NTrailer-v0", n_trailers=N, dt=dt, terminate_on_success=False, max_episode_steps=steps,
                    start_low=[-2, -2, -0.2] + [-h] * (N + 1), start_high=[2, 2, 0.2] + [h] * (N + 1), **kw)


def test_trailer_agents_are_registered():
    for N in (0, 1, 3):
        names = {a.name for a in agents_for(constants_of(gym.make("NTrailer-v0", n_trailers=N)))}
        assert set(TRAILER_AGENTS) <= names
        assert ("exponential" in names) == (N == 0)  # n = N + 4 <= 4 (see SigmaExponentialAgent)
    assert not {"samson", "polynomial"} & {a.name for a in agents_for(constants_of(gym.make("NTrailer-v0", order=2)))}


def _final_error(env, name, seed, steps, **kw):
    obs, _ = env.reset(seed=seed)
    agent = make_agent(name, env, **kw)
    for k in range(steps):
        a, _ = agent.predict(obs[None], episode_start=np.array([k == 0]))
        obs, _, term, _, info = env.step(a[0])
        assert not term, (name, seed, k, info)
    s = env.unwrapped.state
    return float(np.max(np.abs(np.concatenate([s[:2], (s[2:] + np.pi) % (2 * np.pi) - np.pi]))))


@pytest.mark.parametrize("seed", [2, pytest.param(0, marks=pytest.mark.slow)])
def test_sinusoidal_parks_one_trailer_at_fine_dt(seed):
    """Open loop, N = 1, dt = 0.01, 40 s: max |q - q_f| < 1e-2 (measured 2.2e-3 from seed 0)."""
    env = _narrow_env(1, dt=0.01, steps=10**6)
    assert _final_error(env, "sinusoidal", seed, 4000) < 1e-2


@pytest.mark.parametrize("seed", [2, pytest.param(0, marks=pytest.mark.slow)])
def test_samson_one_trailer_converges_slowly(seed):
    """Time-varying feedback, N = 1: max |q - q_f| < 0.35 after 60 s (measured 0.29 / 0.30)."""
    env = _narrow_env(1, steps=10**6)
    assert _final_error(env, "samson", seed, 1200) < 0.35


@pytest.mark.parametrize("name", ["samson", "sinusoidal"])
def test_trailer_batched_predict_equals_per_env_predict(name):
    envs = [_narrow_env(1, steps=10**6) for _ in range(3)]
    check_batched_equals_single(name, envs, [e.reset(seed=i)[0] for i, e in enumerate(envs)], lambda e: e.reset(seed=7)[0],
                                steps=30, reset_step=12)


def test_trailer_agent_with_evaluate_policy():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: Monitor(_narrow_env(1, steps=100)) for _ in range(2)])
    venv.seed(0)
    agent = make_agent("polynomial", venv.envs[0])
    rewards, lengths = evaluate_policy(agent, venv, n_eval_episodes=2, return_episode_rewards=True)
    assert len(rewards) == 2 and np.all(np.isfinite(rewards)) and min(rewards) > -1000.0


def test_sufficient_condition_holds_for_one_trailer():
    """Erratum (docs/errata.md): the sufficient condition of s. 7.8.1 does hold for N = 1."""
    from nonholonomic_envs.analysis import special_form, sufficient_test

    sf, _ = special_form(gym.make("NTrailer-v0", n_trailers=1).unwrapped.system)
    r = sufficient_test(sf)
    assert r.satisfied and r.Delta1_involutive and r.Delta2_involutive and r.dim_Delta0 == 5
