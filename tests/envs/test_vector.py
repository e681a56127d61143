"""The native vector env against single envs.

Every registered env and documented variant is covered. Both step through the same compiled
kernel (or, where an env has none, the same numpy methods), row by row, so sub-env i equals
`gym.make(ID)` bitwise; the kernel itself is checked against the numpy methods, the sympy
model and `solve_ivp` in tests/envs/test_kernels.py.
"""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import registered_variants, variant_id


def _goal_conditioned(variant) -> bool:
    """Goal-conditioned (Dict observation) variants: their native vector env is tested in
    tests/envs/test_vector_goal.py (against gymnasium's SyncVectorEnv, all autoreset modes)."""
    env_id, kw = variant
    return bool({**gym.spec(env_id).kwargs, **kw}.get("goal_conditioned", False))


VARIANTS = [v for v in registered_variants() if not _goal_conditioned(v)]
GOAL_VARIANTS = [v for v in registered_variants() if _goal_conditioned(v)]
IDS = [variant_id(v) for v in VARIANTS]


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
        exact = True  # one kernel (or one numpy path) for both: the same arithmetic per row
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
        assert np.array_equal(_flat(vobs), np.stack([_flat(x[0]) for x in s]))
        assert np.array_equal(vr, [x[1] for x in s])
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


KERNEL_VARIANTS = [v for v in NATIVE_VARIANTS if gym.make(v[0], **v[1]).unwrapped.kernel_unavailable is None]


@pytest.mark.parametrize("variant", KERNEL_VARIANTS, ids=[variant_id(v) for v in KERNEL_VARIANTS])
def test_vector_env_numpy_methods_equal_single_envs(variant):
    """Made with compiled=False, the vector env and the single envs run the numpy methods:
    they agree with each other bitwise too."""
    env_id, kw = variant
    test_vector_env_equals_single_envs((env_id, {**kw, "compiled": False}), AutoresetMode.NEXT_STEP)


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
