"""The native vector env and the single env's scalar fast path, against the batched kernels.

Every registered env and documented variant is covered. The reference is always the batched
numpy path (`NonholonomicEnv.transition` / `observe`), which the system tests check against
the sympy model and `solve_ivp`.
"""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import registered_variants, variant_id

from nonholonomic_envs.scalar import np_sum
from nonholonomic_envs.systems.base import System


def _goal_conditioned(variant) -> bool:
    """Goal-conditioned (Dict observation) variants: their native vector env is tested in
    tests/envs/test_vector_goal.py (against gymnasium's SyncVectorEnv, all autoreset modes)."""
    env_id, kw = variant
    return bool({**gym.spec(env_id).kwargs, **kw}.get("goal_conditioned", False))


VARIANTS = [v for v in registered_variants() if not _goal_conditioned(v)]
GOAL_VARIANTS = [v for v in registered_variants() if _goal_conditioned(v)]
IDS = [variant_id(v) for v in VARIANTS]


def _exact_twins(env) -> bool:
    """Hand-written scalar twins mirror the batched operations one for one (bitwise); the
    default sympy-lambdified RK4 twin agrees to rounding only."""
    return type(env.system).step_scalar is not System.step_scalar


def _flat(o):
    """An observation as one array (Dict observations: their entries side by side)."""
    if isinstance(o, dict):
        return np.concatenate([np.asarray(o[k], dtype=float) for k in sorted(o)], axis=-1)
    return np.asarray(o)


def _small_arena(env_id, kw):
    """kw with state_bound = 2.5 (frequent out-of-bounds ends) where the env accepts it (a
    goal box may reach beyond it)."""
    try:
        gym.make(env_id, **kw, state_bound=2.5).close()
    except ValueError:
        return dict(kw)
    return {**kw, "state_bound": 2.5}


def _assert_same(a, b, exact, what):
    a, b = _flat(a), _flat(b)
    if exact:
        assert np.array_equal(a, b), (what, a, b)
    else:
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=what)


def test_np_sum_reproduces_numpy_order():
    rng = np.random.default_rng(0)
    for n in list(range(1, 40)) + [127, 128, 129, 300]:
        a = rng.standard_normal((50, n)) * 10.0 ** rng.integers(-8, 8, size=(50, n))
        got = np.array([np_sum(row.tolist()) for row in a])
        assert np.array_equal(got, a.sum(axis=-1)), n


def test_scalar_math_matches_numpy_bitwise():
    """The premise of bitwise scalar twins: math.sin/cos/sqrt and float % equal numpy's here."""
    x = np.random.default_rng(1).uniform(-50, 50, 20000)
    assert np.array_equal(np.cos(x), [math.cos(v) for v in x])
    assert np.array_equal(np.sin(x), [math.sin(v) for v in x])
    assert np.array_equal(np.sqrt(np.abs(x)), [math.sqrt(abs(v)) for v in x])
    assert np.array_equal(np.remainder(x, 2 * np.pi), [v % (2 * math.pi) for v in x])


@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_single_env_fast_path_matches_batched_transition(variant):
    """env.step (scalar twins when available) equals transition/observe on the same inputs."""
    env_id, kw = variant
    env = gym.make(env_id, **kw).unwrapped
    if not env._scalar_ok:
        pytest.skip("no scalar twins (order 2, dynamic plant or overridden kernels): step runs transition itself")
    exact = _exact_twins(env)
    rng = np.random.default_rng(3)
    env.reset(seed=11)
    m = env.system.m
    for k in range(150):
        # 1.5 u_max: exercises the clipping too
        a = (rng.uniform(-1.5, 1.5, m) * env.u_max).astype(np.float32)
        q, goal, t = env.state.copy(), env.goal.copy(), env.t
        obs, r, term, trunc, info = env.step(a)
        u = env.clip_action(a.astype(float))
        tr = env.transition(q, goal, t, u)
        ref_obs = env.observe(tr.state, goal, tr.t)
        _assert_same(env.state, tr.state, exact, "state")
        _assert_same(obs, ref_obs, exact, "obs")
        _assert_same(r, tr.reward, exact, "reward")
        _assert_same(info["error"], tr.error, exact, "error")
        assert term == bool(tr.terminated) and info["is_success"] == bool(tr.success)
        assert info["out_of_bounds"] == bool(tr.out_of_bounds) and trunc is False
        assert info.get(env.system.singular_reason(), False) == bool(tr.singular)
        assert obs.dtype == np.float32 and type(r) is float
        if term:
            env.reset()


def test_unicycle_uses_fast_path():
    env = gym.make("Unicycle-v0").unwrapped
    assert env._scalar_ok and env._scalar_usable()


def test_subclass_overriding_batched_method_falls_back():
    """A subclass that overrides a batched method without its scalar twin gets the batched path."""
    from nonholonomic_envs.envs.unicycle import UnicycleEnv
    from nonholonomic_envs.systems.unicycle import Unicycle

    class Shifted(Unicycle):
        def step(self, q, u, dt):
            return super().step(q, u, dt) + np.array([0.001, 0.0, 0.0])

    class ShiftedEnv(UnicycleEnv):
        system_cls = Shifted

    env = ShiftedEnv()
    assert not env._scalar_ok
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    env.step(np.zeros(2, dtype=np.float32))
    assert env.state[0] == pytest.approx(0.001)


def test_space_robot_uses_fast_path():
    """SpaceRobot-v0's task appends the absolute shape angles to the observation through
    `observe_error(e, q)` and its scalar twin, so the single env keeps the fast path."""
    env = gym.make("SpaceRobot-v0").unwrapped
    assert env._scalar_ok and env._scalar_usable()


@pytest.mark.parametrize("n_bodies", [2, 3, 4, 8, 9, 10])
def test_space_robot_scalar_step_is_bitwise_step(n_bodies):
    """The generated RK4 twin equals the batched `step` bitwise (both below and above numpy's
    8-term pairwise-summation threshold of sum(s * u)), single configurations and batches."""
    from nonholonomic_envs.systems.space_robot import SpaceRobot

    rng = np.random.default_rng(n_bodies)
    masses = rng.uniform(1.0, 20.0, n_bodies).tolist()  # asymmetric H, J: no accidental symmetry
    for system in (SpaceRobot(n_bodies=n_bodies), SpaceRobot(n_bodies=n_bodies, m=masses, d=0.3)):
        Q = rng.uniform(-4.0, 4.0, (40, n_bodies))
        U = rng.uniform(-2.0, 2.0, (40, n_bodies - 1))
        batched = system.step(Q, U, 0.07)
        for q, u, ref in zip(Q, U, batched):
            got = system.step_scalar(q.tolist(), u.tolist(), 0.07)
            assert np.array_equal(got, ref) and np.array_equal(got, system.step(q, u, 0.07))


class _Chained(System):
    """Chained form (2, 3) of section 7.4 with the default RK4 integrator (no exact flow):
    exercises the generic sympy-lambdified scalar twin."""

    name = "chained_test"
    state_names = ("x1", "x2", "x3")
    input_names = ("u1", "u2")
    angle_mask = (False, False, False)

    def _build_symbolic(self):
        import sympy as sp

        x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)
        return __import__("nonholonomic_envs.systems.base", fromlist=["SymbolicModel"]).SymbolicModel(
            q=(x1, x2, x3), G=sp.Matrix([[1, 0], [0, 1], [x2, 0]])
        )


def test_generic_rk4_scalar_twin_matches_batched():
    from nonholonomic_envs.envs.core import NonholonomicEnv

    class ChainedEnv(NonholonomicEnv):
        system_cls = _Chained

    env = ChainedEnv()
    assert env._scalar_ok
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(-2, 2, 3)
        u = rng.uniform(-1, 1, 2)
        np.testing.assert_allclose(env.system.step_scalar(q.tolist(), u.tolist(), 0.05), env.system.step(q, u, 0.05), rtol=1e-12, atol=1e-12)
    env.reset(seed=0)
    for _ in range(100):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        q, goal, t = env.state.copy(), env.goal.copy(), env.t
        obs, r, term, _, info = env.step(a)
        tr = env.transition(q, goal, t, a.astype(float))
        np.testing.assert_allclose(env.state, tr.state, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(r, tr.reward, rtol=1e-12, atol=1e-12)
        assert term == bool(tr.terminated)
        if term:
            env.reset()


def test_uniform_is_generator_uniform():
    from nonholonomic_envs.envs.tasks import uniform

    lo, hi = np.array([-2.0, -2.0, -np.pi, 0.5]), np.array([2.0, 3.0, np.pi, 0.7])
    for seed in range(20):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        for _ in range(5):
            assert np.array_equal(uniform(a, lo, hi), b.uniform(lo, hi))
        assert a.random() == b.random()  # the streams stay in step


# ----- the native vector env ------------------------------------------------------------------
from gymnasium.vector import AutoresetMode  # noqa: E402

from nonholonomic_envs.envs.registry import ENVS  # noqa: E402
from nonholonomic_envs.envs.vector import NonholonomicVectorEnv  # noqa: E402


def _native(env_id):
    cls = gym.spec(env_id).entry_point
    from gymnasium.envs.registration import load_env_creator

    return getattr(load_env_creator(cls), "native_vector", True)


NATIVE_VARIANTS = [v for v in VARIANTS if _native(v[0])]
NATIVE_IDS = [variant_id(v) for v in NATIVE_VARIANTS]


@pytest.mark.parametrize("env_id", [e.id for e in ENVS])
def test_make_vec_uses_the_vector_entry_point(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # make_vec warns if autoreset_mode metadata is missing
        venv = gym.make_vec(env_id, num_envs=3)
    assert isinstance(venv.metadata["autoreset_mode"], AutoresetMode)
    if _native(env_id):
        assert isinstance(venv, NonholonomicVectorEnv)
        assert venv.max_episode_steps == gym.spec(env_id).max_episode_steps
        assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    else:
        assert isinstance(venv, gym.vector.SyncVectorEnv)
    obs, info = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    obs, r, term, trunc, info = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(obs) and r.shape == (3,) and term.dtype == bool
    venv.close()


def _run_against_singles(env_id, kw, mode, n=3, steps=60, seed=100, max_steps=25):
    """Step the vector env and n single envs (seeds seed + i) with the same actions; the
    singles emulate `mode`'s autoreset by hand. Yields per-step pairs to compare."""
    venv = gym.make_vec(env_id, num_envs=n, max_episode_steps=max_steps, autoreset_mode=mode, **kw)
    singles = [gym.make(env_id, max_episode_steps=max_steps, **kw) for _ in range(n)]
    vobs, vinfo = venv.reset(seed=seed)
    sres = [e.reset(seed=seed + i) for i, e in enumerate(singles)]
    yield "reset", (vobs, vinfo, venv), [(o, 0.0, False, False, inf) for o, inf in sres], singles
    rng = np.random.default_rng(seed)
    m = venv.single_action_space.shape[0]
    u_max = venv.single_action_space.high
    pending = [False] * n
    for _ in range(steps):
        act = (rng.uniform(-1.3, 1.3, (n, m)) * u_max).astype(np.float32)
        vres = venv.step(act)
        sres = []
        for i, e in enumerate(singles):
            if pending[i]:  # NEXT_STEP: this call resets
                o, inf = e.reset()
                sres.append((o, 0.0, False, False, inf))
                pending[i] = False
                continue
            o, r, te, tr, inf = e.step(act[i])
            if (te or tr) and mode is AutoresetMode.NEXT_STEP:
                pending[i] = True
            elif te or tr:  # SAME_STEP
                o2, inf2 = e.reset()
                inf = {**inf, "final_obs": o, "reset_info": inf2}
                o = o2
            sres.append((o, r, te, tr, inf))
        yield "step", (vres, venv), sres, singles
    venv.close()


@pytest.mark.parametrize("variant", NATIVE_VARIANTS, ids=NATIVE_IDS)
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next", "same"])
def test_vector_env_equals_single_envs(variant, mode):
    """Sub-env i == gym.make(ID) seeded with seed + i, through terminations (a small arena
    makes out-of-bounds frequent), truncations and autoresets."""
    env_id, kw = variant
    kw = _small_arena(env_id, kw)
    ended = 0
    for kind, v, s, singles in _run_against_singles(env_id, kw, mode):
        exact = _exact_twins(singles[0].unwrapped)
        tol = {} if exact else {"rtol": 1e-12, "atol": 1e-12}
        venv = v[-1]
        for i, e in enumerate(singles):
            _assert_same(venv.state[i], e.unwrapped.state, exact, "state")
            _assert_same(venv.goal[i], e.unwrapped.goal, exact, "goal")
        if kind == "reset":
            vobs, vinfo, _ = v
            _assert_same(vobs, np.stack([_flat(x[0]) for x in s]), exact, "reset obs")
            continue
        (vobs, vr, vte, vtr, vinfo), _ = v
        assert np.array_equal(vte, [x[2] for x in s]) and np.array_equal(vtr, [x[3] for x in s])
        if exact:
            sobs = np.stack([_flat(x[0]) for x in s])
            if venv._fused is not None:
                # the fused kernel's cos/sin entries come from the flow's own cos/sin (angle
                # addition): within one float32 rounding of the single env's (tests/envs/test_fused.py)
                np.testing.assert_allclose(_flat(vobs), sobs, rtol=0, atol=2.0**-23)
            else:
                assert np.array_equal(_flat(vobs), sobs)
            assert np.array_equal(vr, [x[1] for x in s])
        else:
            np.testing.assert_allclose(_flat(vobs), np.stack([_flat(x[0]) for x in s]), rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(vr, [x[1] for x in s], **tol)
        for i, (_, _, te, tr, inf) in enumerate(s):
            if mode is AutoresetMode.SAME_STEP and (te or tr):
                ended += 1
                _assert_same(vinfo["final_obs"][i], inf["final_obs"], exact, "final_obs")
                fi = vinfo["final_info"]
                assert fi["_error"][i] and fi["is_success"][i] == inf["is_success"]
                np.testing.assert_allclose(fi["error"][i], inf["error"], rtol=1e-12)
                np.testing.assert_allclose(vinfo["error"][i], inf["reset_info"]["error"], rtol=1e-12)
                continue
            ended += bool(te or tr)
            np.testing.assert_allclose(vinfo["error"][i], inf["error"], rtol=1e-12, atol=1e-12)
            assert vinfo["is_success"][i] == inf["is_success"]
            # a key no sub-env reported is absent (gymnasium's _add_info)
            assert bool("out_of_bounds" in vinfo and vinfo["_out_of_bounds"][i] and vinfo["out_of_bounds"][i]) == inf.get("out_of_bounds", False)
    assert ended >= 4  # episode ends (and autoresets) were exercised


SCALAR_VARIANTS = [v for v in NATIVE_VARIANTS if gym.make(v[0], **v[1]).unwrapped._scalar_ok]


@pytest.mark.parametrize("variant", SCALAR_VARIANTS, ids=[variant_id(v) for v in SCALAR_VARIANTS])
def test_vector_env_numpy_kernels_equal_single_envs(variant, monkeypatch):
    """With few sub-envs an env with scalar twins steps row by row with them
    (`SCALAR_ROWS_MAX`); forcing the batched numpy kernels gives the same results."""
    monkeypatch.setattr(NonholonomicVectorEnv, "SCALAR_ROWS_MAX", 0)
    monkeypatch.setattr("nonholonomic_envs.envs.vector.fused_step_for", lambda env: None)
    test_vector_env_equals_single_envs(variant, AutoresetMode.NEXT_STEP)


def test_vector_env_rows_and_numpy_kernels_agree():
    """The row-by-row scalar transition and the batched one, on the same batch."""
    for env_id in ("Unicycle-v0", "SpaceRobot-v0"):
        venv = gym.make_vec(env_id, num_envs=8)
        venv.reset(seed=5)
        u = venv.env.clip_action(np.random.default_rng(0).uniform(-2, 2, (8, venv.single_action_space.shape[0])))
        rows = venv._transition_rows(u)
        ref = venv.env.transition(venv.state, venv.goal, venv.t, u)
        for name in ref._fields:
            assert np.array_equal(getattr(rows, name), getattr(ref, name)), name


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next", "same"])
@pytest.mark.parametrize(
    "variant",
    [
        ("Unicycle-v0", {"goal_low": [-1.0, -1.0, -np.pi], "goal_high": [1.0, 1.0, np.pi]}),
        ("SpaceRobot-v0", {"goal_low": [-3.0, -1.0, -1.0], "goal_high": [3.0, 1.0, 1.0], "start_low": [-4.0, -4.0, -4.0], "start_high": [4.0, 4.0, 4.0]}),
    ],
    ids=["unicycle-goal-box", "space-robot-goal-box-wrapped-starts"],
)
def test_vector_env_equals_single_envs_random_goals(variant, mode):
    """The batched autoreset sampling (goal box then start box, per-row generators, wrapped
    starts beyond [-pi, pi)) reproduces the single envs' `sample_reset`."""
    env_id, kw = variant
    assert gym.make_vec(env_id, num_envs=2, **kw)._batched_reset
    test_vector_env_equals_single_envs(variant, mode)


def test_next_step_autoreset_semantics():
    venv = gym.make_vec("Unicycle-v0", num_envs=2, max_episode_steps=3)
    venv.reset(seed=0)
    a = np.zeros((2, 2), dtype=np.float32)
    for _ in range(2):
        _, _, term, trunc, _ = venv.step(a)
        assert not trunc.any()
    obs_last, _, term, trunc, _ = venv.step(a)
    assert trunc.all() and not term.any()
    obs, r, term, trunc, info = venv.step(a)  # the reset step: action ignored
    assert np.array_equal(r, [0.0, 0.0]) and not term.any() and not trunc.any()
    # every sub-env reset: only the reset's keys, as SyncVectorEnv reports them
    assert np.array_equal(info["t"], [0.0, 0.0]) and "out_of_bounds" not in info and "_out_of_bounds" not in info
    single = gym.make("Unicycle-v0")
    single.reset(seed=0)
    assert np.array_equal(obs[0], single.reset()[0])  # the second episode of seed 0


def test_seed_list_and_seed_offsets():
    v1 = gym.make_vec("Unicycle-v0", num_envs=3)
    v2 = gym.make_vec("Unicycle-v0", num_envs=3)
    o1, _ = v1.reset(seed=10)
    o2, _ = v2.reset(seed=[10, 11, 12])
    assert np.array_equal(o1, o2)
    single = gym.make("Unicycle-v0")
    assert np.array_equal(o1[2], single.reset(seed=12)[0])
    with pytest.raises(ValueError, match="seed"):
        v1.reset(seed=[1, 2])


@pytest.mark.parametrize("env_id", sorted({v[0] for v in NATIVE_VARIANTS} | {e.id for e in ENVS}))
def test_vector_bad_actions_raise_and_env_stays_usable(env_id):
    """Every registered ID, the goal-conditioned (Dict observation) ones included."""
    n = 3
    venv = gym.make_vec(env_id, num_envs=n)
    venv.reset(seed=0)
    m = venv.single_action_space.shape[0]
    good = np.zeros((n, m), dtype=np.float32)
    nan = good.copy()
    nan[1, 0] = np.nan
    inf = good.copy()
    inf[2, -1] = np.inf
    state = venv.state.copy()
    for bad in (nan, inf, np.zeros((n + 1, m)), np.zeros((n, m + 1)), np.zeros(m), "go", None):
        with pytest.raises(ValueError, match="action"):
            venv.step(bad)
    assert np.array_equal(venv.state, state)  # nothing moved
    obs, r, term, trunc, info = venv.step(good)
    assert np.all(np.isfinite(_flat(obs))) and np.all(np.isfinite(r))


def test_vector_bad_constructor_arguments():
    for kw, name in [({"num_envs": 0}, "num_envs"), ({"num_envs": 2.5}, "num_envs"),
                     ({"max_episode_steps": 0}, "max_episode_steps"), ({"autoreset_mode": "Sometimes"}, "autoreset_mode"),
                     ({"render_mode": "human"}, "render_mode"), ({"dt": -1.0}, "dt")]:
        kw = {"num_envs": 2, **kw}
        with pytest.raises(ValueError, match=name):
            NonholonomicVectorEnv("Unicycle-v0", **kw)


def test_reset_options_and_reset_mask():
    n = 3
    venv = gym.make_vec("Unicycle-v0", num_envs=n, autoreset_mode=AutoresetMode.DISABLED)
    states = np.array([[0.5, 0.0, 0.0], [0.0, 1.0, 1.0], [-1.0, -1.0, -2.0]])
    venv.reset(seed=0, options={"state": states})
    assert np.allclose(venv.state, states)
    venv.reset(seed=0, options={"state": states[1]})
    assert np.allclose(venv.state, np.broadcast_to(states[1], (n, 3)))
    venv.step(np.ones((n, 2), dtype=np.float32))
    before = venv.state.copy()
    venv.reset(options={"reset_mask": np.array([False, True, False]), "state": states})
    assert np.allclose(venv.state[1], states[1]) and np.array_equal(venv.state[[0, 2]], before[[0, 2]])
    assert venv.t[1] == 0.0 and venv.t[0] > 0.0
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(n, dtype=bool)})
    with pytest.raises(ValueError, match="state"):
        venv.reset(options={"state": np.full(3, np.nan)})


@pytest.mark.parametrize("env_id", ["Unicycle-v0", "UnicycleGoal-v0"])
def test_vector_render_is_sub_env_zero(env_id):
    """The frame equals the single env's frame after the same steps (same trail)."""
    venv = gym.make_vec(env_id, num_envs=3, render_mode="rgb_array")
    single = gym.make(env_id, render_mode="rgb_array")
    venv.reset(seed=4)
    single.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(15):
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        venv.step(a)
        single.step(a[0])
    frame = venv.render()
    assert frame.dtype == np.uint8 and frame.shape == single.render().shape
    assert np.array_equal(frame, single.render())
    venv.close()
