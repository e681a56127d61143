"""The start curriculum (baselines.sb3.curriculum) and the potential-based shaping wrappers.

References are computed independently: shrunk starts with numpy's own angle wrap
(arctan2) from the default draws of a separately seeded env, observations from single
`gym.make` envs reset to those starts, potentials from the closed form.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import nonholonomic_envs  # noqa: E402,F401
from baselines.sb3 import train as T  # noqa: E402
from baselines.sb3.curriculum import StartSchedule, VecStartCurriculum, curriculum_of  # noqa: E402
from baselines.sb3.vec_adapter import NativeVecEnv  # noqa: E402

CUR = "baselines.sb3.curriculum.VecStartCurriculum"


def _wrap_angle(a):
    return np.arctan2(np.sin(a), np.cos(a))


# ----- the schedule ----------------------------------------------------------------------------
def test_schedule_promotes_on_window_success_rate():
    s = StartSchedule([[0.1, 0.2], [0.5, 0.5], [1.0, 1.0]], promote_at=0.75, window=4)
    assert s.scales == (0.1, 0.2) and s.success_rate() is None
    assert not s.record([True, True, False])  # 3 < window episodes: no rate yet
    assert s.success_rate() is None
    assert s.record([True])  # 3 / 4 = 0.75 >= 0.75
    assert s.stage == 1 and s.scales == (0.5, 0.5) and s.history == [(0, 0), (4, 1)]
    # the window restarts with the stage: the 4 old episodes do not count
    assert s.success_rate() is None
    assert not s.record([True, False, False, True])  # 0.5 < 0.75
    assert not s.record([False])  # window slides: [F, F, T, F] = 0.25
    # episode 10: [F, T, F, T] = 0.5; episode 11: [T, F, T, T] = 0.75 -> promoted there
    assert s.record([True, True, True])
    assert s.stage == 2 and s.final and s.history[-1] == (11, 2)
    assert not s.record([True] * 10) and s.stage == 2  # the last stage is the env's own distribution


def test_schedule_one_promotion_per_call():
    s = StartSchedule([[0.1, 0.1], [0.2, 0.2], [1.0, 1.0]], promote_at=0.5, window=2)
    assert s.record([True] * 10) and s.stage == 1


@pytest.mark.parametrize("kw, msg", [
    ({"stages": [[0.1, 0.1], [0.5, 0.5]]}, "end at"),
    ({"stages": [[0.5, 0.5], [0.1, 0.1], [1.0, 1.0]]}, "widen"),
    ({"stages": [[0.0, 0.5], [1.0, 1.0]]}, r"\(0, 1\]"),
    ({"stages": [[0.5], [1.0]]}, "pairs"),
    ({"stages": [[1.0, 1.0]], "promote_at": 1.5}, "promote_at"),
    ({"stages": [[1.0, 1.0]], "window": 0}, "window"),
])
def test_schedule_rejects_bad_input(kw, msg):
    with pytest.raises(ValueError, match=msg):
        StartSchedule(**kw)


# ----- batched resets --------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ["Unicycle-v0", "CarLike-v0", "UnicycleDynamic-v0"])
def test_reset_shrinks_default_starts_toward_goal(env_id):
    N, d, h = 6, 0.2, 0.4
    plain = NativeVecEnv(env_id, N)
    plain.seed(3)
    plain.reset()
    env = plain.venv.env
    q_default = plain.venv.state.copy() if env.order == 1 else env.plant.configuration(plain.venv.state)
    goal = plain.venv.goal.copy()

    venv = NativeVecEnv(env_id, N)
    venv.seed(3)
    cur = VecStartCurriculum(venv, stages=[[d, h], [1.0, 1.0]], window=8)
    obs = cur.reset()
    mask = env.task.angle_mask
    expected = goal + np.where(mask, h, d) * np.where(mask, _wrap_angle(q_default - goal), q_default - goal)
    expected = np.where(mask, _wrap_angle(expected), expected)
    state = venv.venv.state
    q = state if env.order == 1 else state[:, : env.system.n]
    np.testing.assert_allclose(q, expected, atol=1e-12)
    if env.order == 2:
        np.testing.assert_array_equal(state[:, env.system.n:], 0.0)  # at rest, as the env's own starts
    # the observations are those a single env reports from that start
    for i in range(N):
        single = gym.make(env_id)
        o, _ = single.reset(seed=0, options={"state": expected[i], "goal": goal[i]})
        np.testing.assert_allclose(obs[i], o, atol=1e-6)


def test_autoreset_rows_only_are_moved():
    """Sub-envs whose episodes end are reset from the shrunk distribution; the others keep
    stepping from where they are."""
    N, steps = 8, 5
    # no success termination: the episodes all end at the time limit, together
    venv = NativeVecEnv("Unicycle-v0", N, max_episode_steps=steps, terminate_on_success=False)
    venv.seed(0)
    cur = VecStartCurriculum(venv, stages=[[0.05, 0.05], [1.0, 1.0]], window=1000)
    cur.reset()
    rng = np.random.default_rng(0)
    for k in range(steps - 1):
        obs, _, dones, _ = cur.step(rng.uniform(-1, 1, (N, 2)))
        assert not dones.any()
    before = venv.venv.state.copy()
    obs, _, dones, infos = cur.step(np.zeros((N, 2)))
    assert dones.all()  # all time out together
    # every new start within 5 % of the default box around the goal (the origin)
    assert np.all(np.abs(venv.venv.state[:, :2]) <= 0.05 * 2.0 + 1e-12)
    assert np.all(np.abs(venv.venv.state[:, 2]) <= 0.05 * np.pi + 1e-12)
    assert not np.allclose(before, venv.venv.state)
    assert cur.schedule.episodes == N
    # the terminal observations are those of the last step, untouched
    for i in range(N):
        assert infos[i]["terminal_observation"].shape == obs[i].shape
    # a step where no episode ends moves nothing
    s0 = venv.venv.state.copy()
    u = np.zeros((N, 2))
    cur.step(u)
    ref = NativeVecEnv("Unicycle-v0", N, terminate_on_success=False)
    ref.reset()
    ref.venv.state[:] = s0
    ref.venv.goal[:] = venv.venv.goal
    ref.step(u)
    np.testing.assert_allclose(venv.venv.state, ref.venv.state, atol=1e-12)


def test_final_stage_is_the_default_distribution():
    a = NativeVecEnv("Unicycle-v0", 4)
    a.seed(5)
    b = NativeVecEnv("Unicycle-v0", 4)
    b.seed(5)
    np.testing.assert_array_equal(VecStartCurriculum(a, stages=[[1.0, 1.0]]).reset(), b.reset())


def test_dummy_vec_env_gets_the_same_starts():
    hp = {"n_envs": 3}
    nat = T.make_train_env("Unicycle-v0", 3, 7, {}, [], vec="native", vec_wrappers=[(CUR, {"stages": [[0.3, 0.3], [1, 1]]})])
    dum = T.make_train_env("Unicycle-v0", 3, 7, {}, [], vec="dummy", vec_wrappers=[(CUR, {"stages": [[0.3, 0.3], [1, 1]]})])
    del hp
    np.testing.assert_allclose(nat.reset(), dum.reset(), atol=1e-6)


def test_goal_conditioned_env_refused():
    with pytest.raises(ValueError, match="goal-conditioned"):
        VecStartCurriculum(NativeVecEnv("UnicycleGoal-v0", 2), stages=[[1.0, 1.0]])


# ----- the evaluation distribution is untouched ---------------------------------------------
def test_eval_env_keeps_default_distribution():
    hp = {"n_timesteps": 100, "policy": "MlpPolicy", "env_wrapper": ["baselines.sb3.wrappers.UnitActions"],
          "vec_env_wrapper": [{CUR: {"stages": [[0.1, 0.1], [1.0, 1.0]]}}]}
    prep = T.prepare("ppo", hp, "Unicycle-v0")
    assert prep.vec_wrappers == [(CUR, {"stages": [[0.1, 0.1], [1.0, 1.0]]})]
    train_env = T.make_train_env("Unicycle-v0", 4, 0, prep.env_kwargs, prep.wrappers, vec_wrappers=prep.vec_wrappers)
    assert curriculum_of(train_env) is not None
    for native in (True, False):
        ev = T.make_eval_env("Unicycle-v0", prep, 10, native=native)
        assert curriculum_of(ev) is None
        obs = ev.reset()
        for i in range(10):
            ref, _ = gym.make("Unicycle-v0").reset(seed=T.EVAL_SEED + i)
            np.testing.assert_array_equal(obs[i], ref)


def test_training_run_with_curriculum_records_schedule(tmp_path):
    import json

    import yaml

    hp = {"n_envs": 8, "n_timesteps": 512, "policy": "MlpPolicy", "n_steps": 64, "batch_size": 256, "n_epochs": 1,
          "policy_kwargs": "dict(net_arch=[16, 16])", "normalize": True, "env_kwargs": {"max_episode_steps": 20},
          "env_wrapper": ["baselines.sb3.wrappers.UnitActions",
                          {"baselines.sb3.wrappers.PotentialShaping": {"gamma": 0.99, "weight": 1.0}}],
          "vec_env_wrapper": [{CUR: {"stages": [[0.02, 0.02], [1.0, 1.0]], "promote_at": 0.05, "window": 4}}]}
    cfg = tmp_path / "c.yml"
    cfg.write_text(yaml.safe_dump({"Unicycle-v0": hp}))
    res = T.train("Unicycle-v0", "ppo", config=cfg, out=tmp_path / "r", eval_freq=256, n_eval_episodes=10,
                  n_final_eval_episodes=10, checkpoint_freq=512, progress_bar=False)
    s = json.loads((res.out / "summary.json").read_text())
    assert s["curriculum"]["training_episodes"] >= 8 * 512 // 8 // 20
    assert s["curriculum"]["stages"] == [[0.02, 0.02], [1.0, 1.0]]
    # starts at 2 % of the default box sit mostly inside the tolerance: promoted
    assert s["curriculum"]["final_stage"] == 1 and s["curriculum"]["promotions"]
    saved = T.load_hyperparams(res.out / "config.yml", "Unicycle-v0")
    assert saved["vec_env_wrapper"] == hp["vec_env_wrapper"]


# ----- potential-based shaping ---------------------------------------------------------------
def test_potential_shaping_closed_form_and_twins_agree():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.sb3.wrappers import PotentialShaping

    kw = {"gamma": 0.9, "weight": 2.0, "scale": 0.5, "power": 0.5}
    N = 4
    nat = T.make_train_env("Unicycle-v0", N, 11, {}, [("baselines.sb3.wrappers.PotentialShaping", kw)])
    dum = make_vec_env("Unicycle-v0", n_envs=N, seed=11, wrapper_class=lambda e: PotentialShaping(e, **kw), vec_env_cls=DummyVecEnv)
    bare = make_vec_env("Unicycle-v0", n_envs=N, seed=11, vec_env_cls=DummyVecEnv)
    nat.reset(), dum.reset(), bare.reset()
    rng = np.random.default_rng(1)

    def err(v):
        return np.array([float(np.linalg.norm(np.r_[e.unwrapped.task.error(e.unwrapped.q, e.unwrapped.goal)])) for e in v.envs])

    for _ in range(30):
        a = rng.uniform(-1, 1, (N, 2)).astype(np.float32) * np.array([2.0, 4.0], dtype=np.float32)
        e0 = err(bare)
        _, r0, d0, i0 = bare.step(a)
        e1 = np.array([i["error"] for i in i0])
        term = d0 & ~np.array([i["TimeLimit.truncated"] for i in i0])
        phi0 = -2.0 * (e0 / 0.5) ** 0.5
        phi1 = np.where(term, 0.0, -2.0 * (e1 / 0.5) ** 0.5)
        ref = r0.astype(np.float64) + 0.9 * phi1 - phi0
        _, rn, _, _ = nat.step(a)
        _, rd, _, _ = dum.step(a)
        np.testing.assert_allclose(rn, ref, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(rd, ref, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kw, msg", [({"gamma": 0.0}, "gamma"), ({"gamma": 0.9, "weight": -1.0}, "weight"),
                                     ({"gamma": 0.9, "power": 0.0}, "power")])
def test_potential_shaping_rejects_bad_input(kw, msg):
    from baselines.sb3.wrappers import Potential

    with pytest.raises(ValueError, match=msg):
        Potential(**kw)
