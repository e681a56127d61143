"""The compiled step (`nonholonomic_envs.kernels`) against independent references.

* the numpy methods of the system and task (`transition_reference`), on random batches that
  include out-of-bounds states, rows at the goal, angles at the wrap and clipped actions;
* `solve_ivp` at tight tolerance on the sympy model itself (`G_reference`), for the flow;
* numpy's own summation order, for the generated reductions;
* the contract: a Python override the kernel does not know raises, `compiled=False` runs the
  numpy methods, and a new system gets its kernel from its sympy model alone.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from conftest import registered_variants, variant_id
from scipy.integrate import solve_ivp

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.kernels.step import _sum
from nonholonomic_envs.systems.base import SymbolicModel, System


def _kernel_variants():
    out = []
    for v in registered_variants():
        env = gym.make(v[0], **v[1]).unwrapped
        if env.kernel_unavailable is None:
            out.append(v)
    return out


KERNEL_VARIANTS = _kernel_variants()
KIDS = [variant_id(v) for v in KERNEL_VARIANTS]


def test_every_env_but_the_physics_twin_has_a_kernel():
    """Every registered env and variant runs the compiled step, at order 1 and 2 and with a
    dynamic plant, except the plants integrated otherwise (the pymunk twin, the plate-ball's
    SO(3) integrator at order 2) and the order-2 lift of a system with a steering stop; those
    say why not."""
    ids = {v[0] for v in KERNEL_VARIANTS}
    for env_id in ("Unicycle-v0", "UnicycleDynamic-v0", "ChainedForm-v0", "RollingDisk-v0", "CarLike-v0", "NTrailer-v0", "PPR-v0",
                   "SpaceRobot-v0", "SpaceRobotDynamic-v0", "PlateBall-v0", "UnicycleGoal-v0", "CarLikeGoal-v0", "SpaceRobotGoal-v0"):
        assert env_id in ids, env_id
    for v in registered_variants():
        env = gym.make(v[0], **v[1]).unwrapped
        stop_at_order_2 = env.plant is not env.system and env.system.steering_stop() is not None
        integrated_otherwise = (v[0], v[1]) in (("SpaceRobotPhysics-v0", {}), ("SpaceRobotPhysics-v0", {"n_bodies": 2}),
                                                ("SpaceRobotPhysics-v0", {"clock": True}), ("PlateBall-v0", {"order": 2}))
        expected = integrated_otherwise or stop_at_order_2
        assert (env.kernel_unavailable is not None) == expected, (v, env.kernel_unavailable)
        if stop_at_order_2:
            assert "steering stop" in env.kernel_unavailable


def _batch(env, rng, B=400):
    """Starts over the start box and beyond the arena, goals, some rows at the goal, angles at
    the wrap, actions up to 1.5 u_max (then clipped)."""
    task = env.task
    lo, hi = task.start_low, task.start_high
    q = rng.uniform(lo, hi, (B, env.system.n))
    mask = np.asarray(env.system.angle_mask)
    lin = np.flatnonzero(~mask)
    # beyond the arena: out-of-bounds ends
    q[: B // 8, lin] = rng.choice([-1.0, 1.0], (B // 8, lin.size)) * task.state_bound[lin] * 1.02
    q[B // 8 : B // 4, mask] = np.pi * rng.choice([-1.0, 1.0], (B // 4 - B // 8, int(mask.sum())))
    q = env.system.wrap(q)
    if hasattr(task, "phi_index"):  # inside the steering stop, some on it
        i = task.phi_index
        q[:, i] = np.clip(q[:, i], -task.phi_max, task.phi_max)
        q[B // 4 : B // 3, i] = task.phi_max
    goal = np.broadcast_to(task.goal, q.shape).copy()
    goal[B // 2 :] = env.system.wrap(rng.uniform(lo, hi, (B - B // 2, env.system.n)) * 0.5)
    if hasattr(task, "phi_index"):
        goal[:, task.phi_index] = np.clip(goal[:, task.phi_index], -task.phi_max, task.phi_max)
    q[B // 3 : B // 3 + 10] = goal[B // 3 : B // 3 + 10]  # at the goal
    u = env.clip_action(rng.uniform(-1.5, 1.5, (B, env.plant.m)) * env.u_max)
    u[B // 3 : B // 3 + 10] = 0.0
    t = rng.uniform(0.0, 10.0, B)
    if env.order == 2:  # (q, v): velocities of either sign, some at rest (success needs rest)
        v = rng.normal(scale=0.5, size=(B, env.plant.m))
        v[B // 3 : B // 3 + 10] = 0.0
        v[B // 3 + 10 : B // 3 + 20] = rng.choice([-1.0, 1.0], (10, env.plant.m)) * env.task.vel_tol * 0.999
        return env.plant.join(q, v), goal, t, u
    return q, goal, t, u


@pytest.mark.parametrize("variant", KERNEL_VARIANTS, ids=KIDS)
def test_kernel_transition_equals_numpy_methods(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw).unwrapped
    rng = np.random.default_rng(7)
    q, goal, t, u = _batch(env, rng)
    tr = env.transition(q, goal, t, u)
    ref = env.transition_reference(q, goal, t, u)
    for name in ("state", "reward", "error", "e", "t"):
        np.testing.assert_allclose(getattr(tr, name), getattr(ref, name), rtol=1e-12, atol=1e-12, err_msg=name)
    for name in ("success", "terminated", "out_of_bounds", "singular", "fault"):
        assert np.array_equal(getattr(tr, name), getattr(ref, name)), name
    assert not tr.out_of_bounds.all() and (tr.out_of_bounds.any() or env.system.angle_mask.count(False) == 0)
    if env.goal_mode is None:
        np.testing.assert_allclose(tr.obs, env.observe(ref.state, goal, ref.t), rtol=1e-6, atol=1e-6)
        assert tr.obs.dtype == np.float32


@pytest.mark.parametrize("variant", KERNEL_VARIANTS, ids=KIDS)
def test_kernel_first_observation_equals_numpy_methods(variant):
    """`StepKernel.observe` (the vector env's autoreset rows) against task.error, error_norm,
    the success test and `observe` of the same states: bitwise where the kernel says so
    (`observe_exact`, the vector env then uses it), else to 1e-12 (the float32 observation
    still equal); `observe_exact` is False only where the printed error has atan2, a power
    other than a square, or a rounded coefficient."""
    env_id, kw = variant
    env = gym.make(env_id, **kw).unwrapped
    kernel = env.step_kernel()
    q, goal, t, _ = _batch(env, np.random.default_rng(1))
    f = kernel.observe(np.ascontiguousarray(q), np.ascontiguousarray(goal), t)
    e = env.task.error(env.plant.configuration(q), goal)
    obs = env.observe(q, goal, t)
    if env.goal_mode is not None:
        got = kernel.split_goal_obs(f["obs"])
        assert all(np.array_equal(got[k], obs[k]) for k in obs)
    else:
        assert f["obs"].dtype == np.float32 and np.array_equal(f["obs"], obs)
    assert np.array_equal(f["success"], env._is_success(q, e))
    if kernel.observe_exact:
        assert np.array_equal(f["e"], e) and np.array_equal(f["error"], env.task.error_norm(e))
    else:
        assert (env_id, kw.get("n")) in (("ChainedForm-v0", 6), ("PlateBall-v0", None)), variant
        np.testing.assert_allclose(f["e"], e, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f["error"], env.task.error_norm(e), rtol=1e-12, atol=1e-12)


GOAL_KERNEL_VARIANTS = [v for v in KERNEL_VARIANTS if gym.make(v[0], **v[1]).unwrapped.goal_mode is not None]


@pytest.mark.parametrize("reward_type", ["dense", "sparse"])
@pytest.mark.parametrize("variant", GOAL_KERNEL_VARIANTS, ids=[variant_id(v) for v in GOAL_KERNEL_VARIANTS])
def test_goal_kernel_observation_and_reward_equal_numpy_methods(variant, reward_type):
    """Goal-conditioned envs: the compiled step's Dict observation equals `GoalMode.observe` of
    the numpy transition's state, and its reward equals `compute_reward` of that observation
    with the applied input, bitwise, on rows with one goal each and runs of rows sharing one
    (the desired goal is computed once per run)."""
    env_id, kw = variant
    env = gym.make(env_id, **{**kw, "reward_type": reward_type}).unwrapped
    assert env.goal_mode.reward_type == reward_type
    rng = np.random.default_rng(5)
    q, goal, t, u = _batch(env, rng)
    tr, reward = env.goal_transition(env.step_kernel(), q, goal, t, u)
    ref = env.transition_reference(q, goal, t, u)
    obs = env.observe(ref.state, goal, ref.t)
    assert set(tr.obs) == set(obs)
    for k in obs:
        assert tr.obs[k].dtype == np.float32 and np.array_equal(tr.obs[k], obs[k]), k
        assert np.array_equal(np.signbit(tr.obs[k]), np.signbit(obs[k])), k
    expected = env.compute_reward(obs["achieved_goal"], obs["desired_goal"], {"u": u})
    assert reward.dtype == np.float64 and np.array_equal(reward, expected)
    # rewards of both kinds in the batch (the test can fail): dense varies; sparse has the
    # rows at the goal (0) and the others (-1, and the out-of-bounds rows' penalty)
    assert len(np.unique(expected)) >= (10 if reward_type == "dense" else 2)


@pytest.mark.parametrize("variant", KERNEL_VARIANTS, ids=KIDS)
def test_single_env_step_equals_numpy_methods(variant):
    """env.step (the kernel on one row, which clips the action itself) against the numpy
    transition and observation of the same inputs, through terminations and resets."""
    env_id, kw = variant
    env = gym.make(env_id, **kw).unwrapped
    ref = gym.make(env_id, **kw, compiled=False).unwrapped
    assert ref.step_kernel() is None
    rng = np.random.default_rng(3)
    env.reset(seed=11)
    ref.reset(seed=11)
    m = env.plant.m
    for _ in range(150):
        a = (rng.uniform(-1.5, 1.5, m) * env.u_max).astype(np.float32)
        ref.state, ref.goal, ref.t = env.state.copy(), env.goal.copy(), env.t
        obs, r, term, trunc, info = env.step(a)
        robs, rr, rterm, _, rinfo = ref.step(a)
        np.testing.assert_allclose(env.state, ref.state, rtol=1e-12, atol=1e-12)
        if isinstance(obs, dict):
            for k in obs:
                np.testing.assert_allclose(obs[k], robs[k], rtol=1e-6, atol=1e-6)
        else:
            np.testing.assert_allclose(obs, robs, rtol=1e-6, atol=1e-6)
            assert obs.dtype == np.float32
        assert r == pytest.approx(rr, rel=1e-12, abs=1e-12) and type(r) is float
        assert term == rterm and trunc is False and set(info) == set(rinfo)
        assert info["is_success"] == rinfo["is_success"] and info["out_of_bounds"] == rinfo["out_of_bounds"]
        if term:
            env.reset()


def _solve(system, q0, u, dt):
    G = system.G_reference

    def rhs(_, x):
        return G(x) @ u

    return solve_ivp(rhs, (0.0, dt), q0, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]


@pytest.mark.parametrize("env_id", ["Unicycle-v0", "ChainedForm-v0", "RollingDisk-v0", "CarLike-v0", "NTrailer-v0", "PPR-v0", "SpaceRobot-v0",
                                    "PlateBall-v0"])
def test_kernel_flow_against_solve_ivp(env_id):
    """The kernel's state after one step against solve_ivp of the sympy G(q) u (steering
    inputs small enough not to reach the stop): exact flows to 1e-12, RK4 to its own error."""
    env = gym.make(env_id).unwrapped
    rng = np.random.default_rng(1)
    exact = env.system.flow_expr(sp.symbols("a:9")[: env.system.n], sp.symbols("b:2"), sp.Symbol("d")) is not None
    for _ in range(20):
        q0 = env.task.sample_start(rng, env.task.goal)
        u = rng.uniform(-0.3, 0.3, env.plant.m) * env.u_max
        tr = env.transition(q0[None], env.task.goal[None], np.zeros(1), u[None])
        want = env.system.wrap(_solve(env.system, q0, u, env.dt))
        d = env.system.relative(tr.state[0], want)
        assert np.max(np.abs(d)) < (1e-12 if exact else 1e-9), (q0, u, d)


@pytest.mark.parametrize("env_id,kw", [("UnicycleDynamic-v0", {}), ("SpaceRobotDynamic-v0", {}), ("Unicycle-v0", {"order": 2}),
                                       ("PPR-v0", {"order": 2}), ("ChainedForm-v0", {"order": 2})])
def test_kernel_flow_of_second_order_and_dynamic_plants_against_solve_ivp(env_id, kw):
    """Order 2 (7.43) and the reduced dynamic models (7.40)-(7.42): the kernel's state after one
    step against solve_ivp of the plant's sympy model f(x) + g(x) u (lambdified from
    `symbolic()`, not the numpy methods), from moving states, to the RK4 error."""
    env = gym.make(env_id, **kw).unwrapped
    plant = env.plant
    rng = np.random.default_rng(2)
    for _ in range(10):
        q0 = env.task.sample_start(rng, env.task.goal)
        x0 = plant.join(q0, rng.normal(scale=0.5, size=plant.m))
        u = rng.uniform(-0.5, 0.5, plant.m) * env.u_max
        tr = env.transition(x0[None], env.task.goal[None], np.zeros(1), u[None])
        want = solve_ivp(lambda _, x: plant.f_reference(x) + plant.G_reference(x) @ u, (0.0, env.dt), x0, rtol=1e-12, atol=1e-13,
                         method="DOP853").y[:, -1]
        d = plant.wrap(tr.state[0] - want)
        assert np.max(np.abs(d)) < 1e-8, (x0, u, d)


def test_steering_stop_is_hit_exactly():
    """phi is driven by u2 alone: the kernel reaches the stop at the exact time and holds it,
    and the pose follows solve_ivp of the two pieces."""
    env = gym.make("CarLike-v0").unwrapped
    phi_max = env.system.params.phi_max
    q0 = np.array([0.3, -0.2, 0.4, phi_max - 0.02])
    u = np.array([0.8, 2.0])  # reaches the stop after 0.01 s of the 0.05 s step
    tr = env.transition(q0[None], env.task.goal[None], np.zeros(1), u[None])
    assert tr.state[0, 3] == phi_max
    t_hit = 0.02 / 2.0
    x1 = _solve(env.system, q0, u, t_hit)
    x2 = _solve(env.system, np.r_[x1[:3], phi_max], np.array([0.8, 0.0]), env.dt - t_hit)
    np.testing.assert_allclose(tr.state[0, :3], x2[:3], atol=1e-9)


@pytest.mark.parametrize("k", list(range(1, 40)) + [64, 127, 128])
def test_generated_sums_follow_numpy_order(k):
    """The kernel's reductions (`kernels.step._sum`) are numpy's np.sum over a last axis, bitwise."""
    rng = np.random.default_rng(k)
    a = rng.standard_normal((30, k)) * 10.0 ** rng.integers(-8, 8, size=(30, k))
    src = "\n".join(_sum([f"x[{j}]" for j in range(k)]))
    for row in a:
        ns = {"x": row.tolist()}
        exec(src, ns)
        assert ns["acc"] == np.sum(row.reshape(1, -1), axis=-1)[0]


# ----- the contract ------------------------------------------------------------------------------
class _Chained3(System):
    """The (2, 3) chained form of section 7.4 given by its sympy G alone (no exact flow, no
    numpy kernels): the compiled step must come from the model by itself."""

    name = "chained3_test"
    state_names = ("x1", "x2", "x3")
    input_names = ("u1", "u2")
    angle_mask = (False, False, False)

    def _build_symbolic(self):
        x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)
        return SymbolicModel(q=(x1, x2, x3), G=sp.Matrix([[1, 0], [0, 1], [x2, 0]]))


class _Chained3Env(NonholonomicEnv):
    system_cls = _Chained3


def test_a_new_system_gets_its_kernel_from_the_sympy_model():
    env = _Chained3Env()
    assert env.kernel_unavailable is None and env.step_kernel() is not None
    rng = np.random.default_rng(0)
    for _ in range(20):
        q0 = rng.uniform(-1, 1, 3)
        u = rng.uniform(-1, 1, 2)
        tr = env.transition(q0[None], np.zeros((1, 3)), np.zeros(1), u[None])
        # closed form of the chained flow: x3 gains x2 u1 dt + u1 u2 dt^2 / 2
        dt = env.dt
        want = [q0[0] + u[0] * dt, q0[1] + u[1] * dt, q0[2] + q0[1] * u[0] * dt + u[0] * u[1] * dt**2 / 2]
        np.testing.assert_allclose(tr.state[0], want, atol=1e-14)


class _SqrtChain(_Chained3):
    """x3dot = sqrt(x1) u1: the flow is NaN for x1 < 0 (a model evaluated outside its domain)."""

    name = "sqrt_chain_test"

    def _build_symbolic(self):
        x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)
        return SymbolicModel(q=(x1, x2, x3), G=sp.Matrix([[1, 0], [0, 1], [sp.sqrt(x1), 0]]))


class _SqrtChainEnv(NonholonomicEnv):
    system_cls = _SqrtChain


def test_kernel_nan_flow_is_a_fault():
    """A non-finite step keeps the previous state and ends the episode (`transition`'s
    contract), with a finite observation and reward, as the numpy methods do."""
    for compiled in (True, False):
        env = _SqrtChainEnv(compiled=compiled)
        start = np.array([-0.5, 0.2, 0.1])
        obs0, _ = env.reset(seed=0, options={"state": start})
        with np.errstate(invalid="ignore"):
            obs, r, term, _, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
        assert term and info["numerical_fault"] and np.isfinite(r) and np.array_equal(obs, obs0), compiled
        assert np.array_equal(env.state, start)
        assert (env.step_kernel() is not None) == compiled


def test_python_override_without_description_raises():
    from nonholonomic_envs.envs.tasks import PointStabilization
    from nonholonomic_envs.envs.unicycle import UnicycleEnv
    from nonholonomic_envs.systems.unicycle import Unicycle

    class Shifted(Unicycle):
        def step(self, q, u, dt):
            return super().step(q, u, dt) + np.array([0.001, 0.0, 0.0])

    class ShiftedEnv(UnicycleEnv):
        system_cls = Shifted

    with pytest.raises(TypeError, match=r"Shifted\.step overrides System\.step.*compiled = False"):
        ShiftedEnv()

    class Bonus(PointStabilization):
        def reward(self, e, u, u_max, dt, out_of_bounds):
            return super().reward(e, u, u_max, dt, out_of_bounds) + 1.0

    class BonusEnv(UnicycleEnv):
        task_cls = Bonus

    with pytest.raises(TypeError, match=r"Bonus\.reward"):
        BonusEnv()

    # declared: the numpy methods, with the override in effect
    Bonus.compiled = False
    env = BonusEnv()
    assert env.kernel_unavailable == "Bonus declares compiled = False" and env.step_kernel() is None
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    _, r, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert r == pytest.approx(1.0)
    # or for one env
    env = ShiftedEnv(compiled=False)
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    env.step(np.zeros(2, dtype=np.float32))
    assert env.state[0] == pytest.approx(0.001)


def test_instance_attribute_shadowing_a_kernel_method_raises():
    env = gym.make("Unicycle-v0").unwrapped
    env.reset(seed=0)
    env.task.reward = lambda *a: 0.0
    with pytest.raises(TypeError, match="reward.*compiled=False"):
        env.step(np.zeros(2, dtype=np.float32))


def test_one_compiled_kernel_serves_every_parameter_value():
    """The parameters are data: two wheelbases share one generated module, and each env's
    step uses its own value (theta advances by v tan(phi) / l dt)."""
    a = gym.make("CarLike-v0", l=0.5).unwrapped
    b = gym.make("CarLike-v0", l=1.0).unwrapped
    assert a.step_kernel().module is b.step_kernel().module
    q0 = np.array([[0.0, 0.0, 0.0, 0.3]])
    u = np.array([[1.0, 0.0]])
    ta = a.transition(q0, np.zeros((1, 4)), np.zeros(1), u).state[0, 2]
    tb = b.transition(q0, np.zeros((1, 4)), np.zeros(1), u).state[0, 2]
    assert ta == pytest.approx(math.tan(0.3) / 0.5 * 0.05, rel=1e-9) and tb == pytest.approx(math.tan(0.3) / 1.0 * 0.05, rel=1e-9)


def test_rebinding_a_configuration_attribute_rebuilds_the_kernel():
    env = gym.make("Unicycle-v0").unwrapped
    k1 = env.step_kernel()
    env.dt = 0.1
    assert env.step_kernel() is not k1
    tr = env.transition(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), np.array([[1.0, 0.0]]))
    assert tr.state[0, 0] == pytest.approx(0.1)


def test_a_new_system_renders_without_a_drawer(monkeypatch):
    """No drawer: the generic view (the first two coordinates as a point, the numbers)."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    pytest.importorskip("pygame")
    env = _Chained3Env(render_mode="rgb_array", render_size=(128, 128))
    env.reset(seed=0, options={"state": [1.0, 1.0, 0.0]})
    a = env.render()
    env.step(np.array([-1.0, -1.0], dtype=np.float32))
    b = env.render()
    assert a.shape == (128, 128, 3) and a.dtype == np.uint8 and not np.array_equal(a, b)
    assert len(env._trail) == 2


@pytest.mark.parametrize("env_id,a,b", [("UnicycleDynamic-v0", {"m": 1.3, "J": 0.2}, {"m": 2.5, "J": 0.05}),
                                        ("SpaceRobotDynamic-v0", {"m": (1.1, 2.0, 1.5)}, {"m": (1.3, 2.2, 1.7), "l": (1.0, 0.9, 1.1)})])
def test_a_dynamic_plant_compiles_once_for_its_parameter_values(env_id, a, b):
    """The reductions keep parameter values as numbers; the kernel lifts them into data, so two
    parameter sets of one structure share a module, and each still equals its numpy methods."""
    envs = [gym.make(env_id, **kw).unwrapped for kw in (a, b)]
    assert envs[0].step_kernel().module is envs[1].step_kernel().module
    rng = np.random.default_rng(5)
    for env in envs:
        x, goal, t, u = _batch(env, rng, B=200)
        tr, ref = env.transition(x, goal, t, u), env.transition_reference(x, goal, t, u)
        np.testing.assert_allclose(tr.state, ref.state, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(tr.reward, ref.reward, rtol=1e-12, atol=1e-12)
    assert not np.allclose(envs[0].transition(x, goal, t, u).state, envs[1].transition(x, goal, t, u).state)
