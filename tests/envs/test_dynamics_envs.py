"""Second-order (order=2, (7.43)) and dynamic envs: plants, observation, reset, validation.

Generic over the registry: every env whose class accepts order=2 is checked at order 2
even if its row has no {"order": 2} variant yet, and every plant (order-2 variant or
dynamic env) is checked against its symbolic model and solve_ivp.
"""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from conftest import registered_variants, variant_id
from gymnasium.utils.env_checker import check_env as gym_check_env
from scipy.integrate import solve_ivp

from nonholonomic_envs.cli import main
from nonholonomic_envs.envs.registry import ENVS

ENV_IDS = sorted({e.id for e in ENVS})


def _orders(env_id):
    env = gym.make(env_id)
    try:
        return tuple(env.unwrapped.orders)
    finally:
        env.close()


ORDER2_IDS = [i for i in ENV_IDS if 2 in _orders(i)]
# (env_id, kwargs) whose plant has velocity states: order=2 variants and dynamic envs
PLANT_VARIANTS = [
    (i, kw) for i, kw in registered_variants()
    if not kw.get("clock") and gym.make(i, **kw).unwrapped.order == 2
]
for _i in ORDER2_IDS:
    if 1 in _orders(_i) and (_i, {"order": 2}) not in PLANT_VARIANTS:
        PLANT_VARIANTS.append((_i, {"order": 2}))


def _kw2(env_id):
    """Kwargs that select order 2 for env_id (nothing for envs that are order 2 only)."""
    return {"order": 2} if 1 in _orders(env_id) else {}


@pytest.mark.parametrize("env_id", ORDER2_IDS)
def test_every_env_supports_order_2(env_id):
    env = gym.make(env_id, **_kw2(env_id))
    u = env.unwrapped
    assert u.order == 2 and u.plant.order == 2
    n, m = u.system.n, u.system.m
    assert u.plant.state_dim == n + m and u.plant.system is u.system
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check_env(u, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert u.state.shape == (n + m,) and np.all(u.state[n:] == 0.0)  # starts at rest
    assert np.array_equal(u.q, u.state[:n])
    k = u.task.obs_dim
    assert obs.shape == (k + m,) and np.all(obs[k:] == 0.0)
    obs, *_ = env.step(env.action_space.high)
    assert np.allclose(obs[k:], u.state[n:], atol=1e-6)
    env.close()


@pytest.mark.parametrize("env_id", ORDER2_IDS)
def test_order2_observation_layout_with_clock(env_id):
    env = gym.make(env_id, clock=True, clock_frequencies=(1.0, 3.0), **_kw2(env_id))
    u = env.unwrapped
    rng = np.random.default_rng(0)
    env.reset(seed=1)
    for _ in range(3):
        obs, *_ = env.step(rng.uniform(env.action_space.low, env.action_space.high))
    k, m = u.task.obs_dim, u.system.m
    assert obs.shape == (k + m + 4,)
    assert np.allclose(obs[:k], u.task.observe(u.q, u.goal), atol=1e-6)
    assert np.allclose(obs[k : k + m], u.state[u.system.n :], atol=1e-6)
    assert np.allclose(obs[k + m :], u.clock_features(u.t), atol=1e-6)
    env.close()


@pytest.mark.parametrize("env_id", ORDER2_IDS)
def test_order2_reset_options(env_id):
    env = gym.make(env_id, **_kw2(env_id))
    u = env.unwrapped
    n, m = u.system.n, u.system.m
    env.reset(seed=0)
    q0 = u.q.copy()
    env.reset(options={"state": q0})
    assert np.allclose(u.state, np.concatenate([q0, np.zeros(m)]))
    v0 = np.linspace(0.1, 0.3, m)
    env.reset(options={"state": np.concatenate([q0, v0])})
    assert np.allclose(u.state[n:], v0) and np.allclose(u.q, q0)
    for bad in (np.concatenate([q0, np.full(m, np.nan)]), np.zeros(n + m + 1), np.zeros(n - 1), "x"):
        with pytest.raises(ValueError, match="state"):
            env.reset(options={"state": bad})
    env.close()


@pytest.mark.parametrize("env_id", ORDER2_IDS)
def test_order2_success_needs_rest_and_reward_has_velocity_cost(env_id):
    env = gym.make(env_id, terminate_on_success=False, **_kw2(env_id))
    u = env.unwrapped
    n, m = u.system.n, u.system.m
    goal = u.task.goal
    env.reset(options={"state": goal, "goal": goal})
    _, r0, _, _, info = env.step(np.zeros(m))
    assert info["is_success"] and r0 == pytest.approx(0.0, abs=1e-12)
    # at the goal but moving: not a success; the velocity cost is charged
    v = np.zeros(m)
    v[0] = 0.5
    env.reset(options={"state": np.concatenate([goal, v]), "goal": goal})
    _, r, _, _, info = env.step(np.zeros(m))
    assert not info["is_success"]
    vel = u.state[n:]
    e = u.task.error(u.q, goal)
    expected = -u.dt * (np.sum(u.task.error_weights * e ** 2) + u.task.config.velocity_weight * np.sum(vel ** 2))
    assert r == pytest.approx(expected, rel=1e-9, abs=1e-12)
    env.close()


@pytest.mark.parametrize("env_id", ORDER2_IDS)
@pytest.mark.parametrize(
    "kw,name",
    [({"order": 3}, "order"), ({"order": 0}, "order"), ({"order": "2"}, "order"), ({"order": 1.5}, "order"),
     ({"vel_tol": 0.0}, "vel_tol"), ({"vel_tol": float("nan")}, "vel_tol"), ({"velocity_weight": -1.0}, "velocity_weight")],
)
def test_order2_invalid_kwargs_named(env_id, kw, name):
    kw = {**_kw2(env_id), **kw}
    with pytest.raises(ValueError, match=name):
        gym.make(env_id, **kw)


@pytest.mark.parametrize("env_id", ORDER2_IDS)
def test_action_bound_of_the_wrong_order_is_rejected(env_id):
    env = gym.make(env_id, **_kw2(env_id))
    name = env.unwrapped.plant.action_bound_name
    m = env.unwrapped.plant.m
    env.close()
    for other in {"u_max", "a_max", "tau_max"} - {name}:
        with pytest.raises(ValueError, match=other):
            gym.make(env_id, **_kw2(env_id), **{other: 1.0})
    for bad in (0.0, -1.0, float("inf"), (1.0,) * (m + 1)):
        with pytest.raises(ValueError, match=name):
            gym.make(env_id, **_kw2(env_id), **{name: bad})
    env = gym.make(env_id, **_kw2(env_id), **{name: 0.5})
    assert np.allclose(env.action_space.high, 0.5) and np.allclose(env.unwrapped.u_max, 0.5)
    env.close()


@pytest.mark.parametrize("env_id", [i for i in ENV_IDS if 1 in _orders(i)])
def test_order1_rejects_order2_only_kwargs_and_keeps_state_q(env_id):
    for kw in ({"a_max": 1.0}, {"vel_tol": 0.2}, {"velocity_weight": 0.5}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            gym.make(env_id, **kw)
    env = gym.make(env_id)
    u = env.unwrapped
    assert u.order == 1 and u.plant is u.system and u.state.shape == (u.system.n,)
    env.close()


# ----- plants against their symbolic model and solve_ivp -----------------------------------------
def _plant(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    return env.unwrapped.plant, env.unwrapped


def _random_x(plant, env, rng, size):
    q = rng.uniform(env.task.start_low, env.task.start_high, size=(size, env.system.n))
    q = q[~env.system.singular(q)]
    v = rng.uniform(-1.0, 1.0, size=(len(q), env.system.m))
    return np.concatenate([q, v], axis=-1)


@pytest.mark.parametrize("variant", PLANT_VARIANTS, ids=[variant_id(v) for v in PLANT_VARIANTS])
def test_plant_kernels_match_their_own_symbolic_model(variant):
    """Consistency, not physics: the fast kernels against the lambdified reference of the same
    sympy model (the physics is checked against the unreduced constrained Euler-Lagrange
    equations below and in test_dynamics_reduction.py)."""
    plant, env = _plant(variant)
    x = _random_x(plant, env, np.random.default_rng(0), 32)
    assert np.allclose(plant.G(x), plant.G_reference(x), rtol=1e-11, atol=1e-11)
    assert np.allclose(plant.f(x), plant.f_reference(x), rtol=1e-11, atol=1e-11)
    assert np.allclose(plant.A(x), plant.A_reference(x), rtol=1e-12, atol=1e-12)
    u = np.random.default_rng(1).uniform(-1, 1, (len(x), plant.m))
    assert np.allclose(plant.qdot(x, u), plant.f_reference(x) + np.einsum("...ij,...j->...i", plant.G_reference(x), u), atol=1e-11)
    # the lifted constraint [A; 0]^T annihilates both the drift and the input fields
    sym = plant.symbolic()
    if sym.A is not None:
        assert sp.simplify(sym.A.T * sym.G) == sp.zeros(sym.A.shape[1], sym.m)
        assert sp.simplify(sym.A.T * sym.f) == sp.zeros(sym.A.shape[1], 1)
    # single and batched evaluation agree
    assert np.array_equal(plant.step(x[0], u[0], 0.05), plant.step(x, u, 0.05)[0])


@pytest.mark.parametrize("variant", PLANT_VARIANTS, ids=[variant_id(v) for v in PLANT_VARIANTS])
def test_plant_flow_matches_solve_ivp_of_its_symbolic_model(variant):
    """The integrator, not the model: flow() against solve_ivp of the same symbolic plant."""
    plant, env = _plant(variant)
    rng = np.random.default_rng(2)
    dt = env.dt
    # reference right-hand side from the symbolic model (not the fast kernels)
    for x0 in _random_x(plant, env, rng, 6):
        u = rng.uniform(-env.u_max, env.u_max)
        rhs = lambda t, x: plant.f_reference(x) + plant.G_reference(x) @ u  # noqa: E731
        ref = solve_ivp(rhs, (0, dt), x0, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
        got = plant.flow(x0, u, dt)
        assert np.allclose(got, ref, rtol=0, atol=1e-8), (x0, u, got - ref)


@pytest.mark.parametrize("env_id", ORDER2_IDS)
def test_env_rollout_matches_solve_ivp(env_id):
    """20 env steps under a fixed action sequence vs one solve_ivp of the symbolic plant."""
    env = gym.make(env_id, terminate_on_success=False, **_kw2(env_id))
    u = env.unwrapped
    plant = u.plant
    rng = np.random.default_rng(4)
    env.reset(seed=3)
    x0 = u.state.copy()
    acts = [0.3 * rng.uniform(env.action_space.low, env.action_space.high) for _ in range(20)]
    for a in acts:
        env.step(a)
    x = x0
    for a in acts:
        a = np.asarray(a, dtype=np.float32).astype(float)
        x = solve_ivp(lambda t, y: plant.f_reference(y) + plant.G_reference(y) @ a, (0, u.dt), x, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
    d = u.state - plant.wrap(x)
    d[: u.system.n][np.asarray(u.system.angle_mask)] = (d[: u.system.n][np.asarray(u.system.angle_mask)] + np.pi) % (2 * np.pi) - np.pi
    # RK4, 4 substeps per period: measured 2.7e-9 .. 1.1e-8 after 20 periods (RollingDisk-v0
    # the largest); each single period is checked at 1e-8 in test_plant_integration_matches_solve_ivp.
    # A plant simulated independently of its symbolic model (the pymunk twin
    # SpaceRobotPhysics-v0) documents its own agreement as `model_tolerance`.
    assert np.max(np.abs(d)) < getattr(plant, "model_tolerance", 5e-8)
    env.close()


# ----- UnicycleDynamic-v0 -------------------------------------------------------------------------
def _unicycle_euler_lagrange(mass: float, J: float):
    """rhs(t, y, tau) of the unreduced dynamic unicycle of section 7.7, written out here from
    the chapter: y = (q, qdot), q = (x, y, theta), B = diag(m, m, J), S(q) = [[cos, 0],
    [sin, 0], [0, 1]], rolling constraint (7.25) a(q)^T qdot = 0 with a = (sin, -cos, 0);
    B qddot = S tau + a lambda, lambda from the differentiated constraint
    a^T qddot + adot^T qdot = 0 (the index-reduced DAE (7.39)-(7.41)). No code of
    nonholonomic_envs is used."""
    B = np.diag([mass, mass, J])

    def rhs(t, y, tau):
        th, qd = y[2], y[3:]
        S = np.array([[np.cos(th), 0.0], [np.sin(th), 0.0], [0.0, 1.0]])
        a = np.array([np.sin(th), -np.cos(th), 0.0])
        adot = np.array([np.cos(th), np.sin(th), 0.0]) * qd[2]
        K = np.block([[B, -a[:, None]], [a[None, :], np.zeros((1, 1))]])
        sol = np.linalg.solve(K, np.concatenate([S @ tau, [-adot @ qd]]))
        return np.concatenate([qd, sol[:3]])

    return rhs


@pytest.mark.parametrize("kw", [{}, {"m": 3.0, "J": 0.4, "tau_max": (10.0, 2.0)}])
def test_unicycle_dynamic_matches_constrained_euler_lagrange(kw):
    """25 env steps under random torques (zero-order hold) against solve_ivp (1e-12) of the
    unreduced constrained Euler-Lagrange model: the pose, the reduced velocities
    v = (cos theta xdot + sin theta ydot, thetadot), and the constraint kept."""
    env = gym.make("UnicycleDynamic-v0", terminate_on_success=False, **kw)
    u = env.unwrapped
    mass, J = u.plant.params.m, u.plant.params.J
    assert (mass, J) == (kw.get("m", 1.0), kw.get("J", 0.1))  # the documented defaults
    rhs = _unicycle_euler_lagrange(mass, J)
    env.reset(seed=3)
    x0, y0, th0, v10, v20 = u.state
    y = np.array([x0, y0, th0, v10 * np.cos(th0), v10 * np.sin(th0), v20])
    rng = np.random.default_rng(4)
    for _ in range(25):
        tau = rng.uniform(-u.u_max, u.u_max).astype(np.float32)
        env.step(tau)
        y = solve_ivp(rhs, (0.0, u.dt), y, args=(tau.astype(float),), method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        th = y[2]
        assert abs(np.sin(th) * y[3] - np.cos(th) * y[4]) < 1e-9  # the rolling constraint holds
        v = np.array([np.cos(th) * y[3] + np.sin(th) * y[4], y[5]])
        assert np.allclose(u.state[:3], y[:3], rtol=0, atol=1e-8), (u.state, y)
        assert np.allclose(u.state[3:], v, rtol=0, atol=1e-8), (u.state, v)


def test_unicycle_dynamic_with_computed_torque_equals_unicycle_order2():
    """tau = (m a1, J a2) (7.42) makes UnicycleDynamic-v0 step exactly like Unicycle-v0(order=2)."""
    mass, J = 2.0, 0.25
    dyn = gym.make("UnicycleDynamic-v0", m=mass, J=J, tau_max=(100.0, 100.0), terminate_on_success=False)
    kin = gym.make("Unicycle-v0", order=2, a_max=(100.0, 100.0), terminate_on_success=False)
    rng = np.random.default_rng(0)
    o1, _ = dyn.reset(seed=5)
    o2, _ = kin.reset(seed=5)
    assert np.array_equal(o1, o2)
    for _ in range(40):
        a = rng.uniform(-2, 2, 2).astype(np.float32)
        tau = dyn.unwrapped.plant.computed_torque(dyn.unwrapped.state, a.astype(float)).astype(np.float32)
        assert np.allclose(tau, [mass * a[0], J * a[1]], rtol=1e-6)
        o1, r1, *_ = dyn.step(tau)
        o2, r2, *_ = kin.step(a)
        assert np.allclose(dyn.unwrapped.state, kin.unwrapped.state, rtol=0, atol=1e-12)
        assert np.allclose(o1, o2, atol=1e-6)


def test_unicycle_dynamic_spec():
    env = gym.make("UnicycleDynamic-v0")
    u = env.unwrapped
    assert u.order == 2 and u.orders == (2,)
    assert u.plant.state_names == ("x", "y", "theta", "v1", "v2")
    assert u.plant.input_names == ("tau1", "tau2")
    assert np.allclose(env.action_space.high, [4.0, 0.8])
    assert u.plant.params.m == 1.0 and u.plant.params.J == 0.1
    assert env.observation_space.shape == (6,)
    assert type(u.system).__name__ == "Unicycle"
    env.close()
    env = gym.make("UnicycleDynamic-v0", m=3.0, J=0.5)
    assert env.unwrapped.plant.params.m == 3.0 and env.unwrapped.plant.params.J == 0.5
    env.close()


@pytest.mark.parametrize(
    "kw,name",
    [({"m": 0.0}, "m"), ({"m": -2.0}, "m"), ({"m": float("nan")}, "m"), ({"J": 0.0}, "J"), ({"J": "heavy"}, "J"),
     ({"order": 1}, "order"), ({"tau_max": (1.0, -1.0)}, "tau_max"), ({"a_max": 1.0}, "a_max"), ({"u_max": 1.0}, "u_max")],
)
def test_unicycle_dynamic_invalid_kwargs_named(kw, name):
    with pytest.raises(ValueError, match=name):
        gym.make("UnicycleDynamic-v0", **kw)


def test_unicycle_dynamic_driving_force_accelerates_along_heading():
    env = gym.make("UnicycleDynamic-v0", m=2.0, J=0.5, terminate_on_success=False)
    env.reset(options={"state": [0.0, 0.0, np.pi / 3]})
    for _ in range(10):
        env.step(np.array([1.0, 0.0], dtype=np.float32))
    u = env.unwrapped
    t = u.t
    # constant force 1 N on 2 kg from rest: v1 = t / 2, distance t^2 / 4 along the heading
    assert u.state[3] == pytest.approx(t / 2.0, rel=1e-12)
    assert np.allclose(u.q[:2], (t ** 2 / 4.0) * np.array([np.cos(np.pi / 3), np.sin(np.pi / 3)]), atol=1e-12)


def test_list_shows_order():
    import contextlib
    import io
    import json

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["list", "--json"]) == 0
    rows = {r["id"]: r for r in json.loads(buf.getvalue())}
    assert rows["UnicycleDynamic-v0"]["order"] == 2 and rows["UnicycleDynamic-v0"]["orders"] == [2]
    assert rows["UnicycleDynamic-v0"]["state_dim"] == 5
    assert rows["Unicycle-v0"]["order"] == 1 and rows["Unicycle-v0"]["orders"] == [1, 2]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["list"]) == 0
    line = next(ln for ln in buf.getvalue().splitlines() if ln.startswith("UnicycleDynamic-v0"))
    assert line.split()[1:5] == ["3", "2", "2", "2"]


@pytest.mark.parametrize("env_id", ORDER2_IDS)
def test_batched_transition_and_observe_equal_rowwise_at_order_2(env_id):
    """The native vector env calls transition/observe with batches: same results as rows."""
    env = gym.make(env_id, clock=True, **_kw2(env_id))
    u = env.unwrapped
    rng = np.random.default_rng(9)
    goals, states = [], []
    for i in range(6):
        g, x = u.sample_reset(rng, None)
        x = x.copy()
        x[u.system.n :] = rng.uniform(-0.5, 0.5, u.system.m)
        goals.append(g)
        states.append(x)
    goals, states = np.stack(goals), np.stack(states)
    t = rng.uniform(0, 3, 6)
    acts = u.clip_action(rng.uniform(-1.5, 1.5, (6, u.plant.m)) * u.u_max)
    tr = u.transition(states, goals, t, acts)
    obs = u.observe(tr.state, goals, tr.t)
    for i in range(6):
        tri = u.transition(states[i], goals[i], t[i], acts[i])
        assert np.array_equal(tri.state, tr.state[i])
        for name in ("reward", "terminated", "success", "error"):
            assert np.array_equal(np.asarray(getattr(tri, name)), np.asarray(getattr(tr, name))[i]), name
        assert np.array_equal(u.observe(tri.state, goals[i], tri.t), obs[i])
    env.close()


def test_computed_torque_wrapper_turns_unicycle_dynamic_into_order_2():
    from nonholonomic_envs.envs.computed_torque import ComputedTorque

    dyn = ComputedTorque(gym.make("UnicycleDynamic-v0", m=1.7, J=0.3, tau_max=(100.0, 100.0), terminate_on_success=False), a_max=(4.0, 8.0))
    kin = gym.make("Unicycle-v0", order=2, terminate_on_success=False)  # default a_max = (4, 8)
    assert dyn.action_space == kin.action_space
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check_env(dyn, skip_render_check=True)
    rng = np.random.default_rng(1)
    dyn.reset(seed=4)
    kin.reset(seed=4)
    for _ in range(40):
        a = rng.uniform(-6, 6, 2).astype(np.float32)  # beyond a_max too: both clip alike
        o1, _, _, _, info = dyn.step(a)
        o2, *_ = kin.step(a)
        assert not info["torque_saturated"]
        assert np.allclose(dyn.unwrapped.state, kin.unwrapped.state, rtol=0, atol=1e-12)
        assert np.allclose(o1, o2, atol=1e-6)
    sat = ComputedTorque(gym.make("UnicycleDynamic-v0", tau_max=(0.1, 0.1)), a_max=4.0)
    sat.reset(seed=0)
    assert sat.step(np.array([4.0, 0.0], dtype=np.float32))[4]["torque_saturated"]
    for bad in (0.0, -1.0, (1.0, 2.0, 3.0), "x"):
        with pytest.raises(ValueError, match="a_max"):
            ComputedTorque(gym.make("UnicycleDynamic-v0"), a_max=bad)
    with pytest.raises(ValueError, match="dynamic env"):
        ComputedTorque(gym.make("Unicycle-v0", order=2), a_max=1.0)
    with pytest.raises(ValueError, match="action"):
        sat.step(np.array([np.nan, 0.0]))


@pytest.mark.parametrize("env_id", ORDER2_IDS)
def test_env_docstring_documents_order_2(env_id):
    env = gym.make(env_id, **_kw2(env_id))
    doc = type(env.unwrapped).__doc__ or ""
    bound = env.unwrapped.plant.action_bound_name
    env.close()
    assert bound in doc
    if 1 in _orders(env_id):
        assert "order=2" in doc
