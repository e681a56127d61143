"""The SB3 agent interface of the classical agents, the `agents` CLI and the `reproduce` CLI.

* `stable_baselines3.common.evaluation.evaluate_policy` runs with every classical agent;
* a batched predict equals per-env predicts (including per-env resets inside the batch);
* stateful agents (clock, mode, stage, plan) start every episode afresh on episode_start;
* `nonholonomic-envs agents` lists applicability; `reproduce --fast` writes its JSON/figures.
"""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import nonholonomic_envs  # noqa: F401
from baselines.agents import agent_names, agents_for, constants_of, make_agent
from baselines.cli import main

UNICYCLE = ["samson", "hybrid", "rtr", "polar", "canudas", "sinusoidal", "piecewise", "polynomial"]
SUCCEED_IN_20S = ["hybrid", "rtr", "polar", "canudas"]


def test_every_unicycle_agent_is_registered_and_applies():
    names = agent_names()
    env = gym.make("Unicycle-v0")
    c = constants_of(env)
    applicable = {a.name for a in agents_for(c)}
    for n in UNICYCLE:
        assert n in names and n in applicable
        assert make_agent(n, env).kind == "classical"


def test_kinematic_agents_refuse_other_envs():
    c = constants_of(gym.make("Unicycle-v0"))
    with pytest.raises(ValueError, match="does not apply"):
        make_agent("polar", c.replace(order=2))
    with pytest.raises(ValueError, match="does not apply"):
        make_agent("samson", c.replace(system="space_robot", n=3))


@pytest.mark.parametrize("name", UNICYCLE)
def test_evaluate_policy_runs(name):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: Monitor(gym.make("Unicycle-v0")) for _ in range(2)])
    venv.seed(0)
    agent = make_agent(name, venv.envs[0])
    rewards, lengths = evaluate_policy(agent, venv, n_eval_episodes=2, deterministic=True, return_episode_rewards=True)
    assert len(rewards) == 2 and np.all(np.isfinite(rewards))
    assert min(rewards) > -1000.0  # never left the arena
    if name in SUCCEED_IN_20S:
        assert max(lengths) < 400  # terminated on success before the 400-step limit


def _lockstep(name, n_envs, steps, reset_at, clock=True):
    """Batched rollout; env 1 restarts a new episode (episode_start) at step `reset_at`."""
    envs = [gym.make("Unicycle-v0", clock=clock, terminate_on_success=False, max_episode_steps=10**6) for _ in range(n_envs)]
    agent = make_agent(name, envs[0])
    obs = np.stack([e.reset(seed=10 + i)[0] for i, e in enumerate(envs)])
    start = np.ones(n_envs, dtype=bool)
    log_obs, log_start, log_act = [], [], []
    for k in range(steps):
        if k == reset_at:
            obs[1] = envs[1].reset(seed=99)[0]
            start[1] = True
        a, _ = agent.predict(obs, episode_start=start)
        log_obs.append(obs.copy()); log_start.append(start.copy()); log_act.append(a.copy())
        start[:] = False
        for i, e in enumerate(envs):
            obs[i] = e.step(a[i])[0]
    return envs[0], np.array(log_obs), np.array(log_start), np.array(log_act)


@pytest.mark.parametrize("name", UNICYCLE)
def test_batched_predict_equals_per_env_predict(name):
    env, obs, start, act = _lockstep(name, n_envs=4, steps=60, reset_at=25)
    for i in range(obs.shape[1]):
        single = make_agent(name, env)
        for k in range(obs.shape[0]):
            a, _ = single.predict(obs[k, i][None], episode_start=start[k, i][None])
            assert np.allclose(a[0], act[k, i], atol=1e-6), (name, i, k, a[0], act[k, i])


@pytest.mark.parametrize("name", ["samson", "hybrid", "rtr", "sinusoidal", "piecewise", "polynomial"])
def test_stateful_agents_reset_on_episode_start(name):
    """Episode 2 of a used agent equals episode 1 of a fresh agent from the same start."""
    env = gym.make("Unicycle-v0", terminate_on_success=False, max_episode_steps=10**6)

    def episode(agent, q0, steps=120):
        obs, _ = env.reset(options={"state": q0})
        acts = []
        for k in range(steps):
            a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
            acts.append(a)
            obs = env.step(a)[0]
        return np.array(acts)

    used = make_agent(name, env)
    episode(used, [1.5, -1.0, 2.0], steps=170)  # leaves clock/mode/stage/plan mid-way
    second = episode(used, [-1.0, 3.0, math.pi / 3])
    fresh = episode(make_agent(name, env), [-1.0, 3.0, math.pi / 3])
    assert np.allclose(second, fresh, atol=1e-7)


def test_single_observation_gives_single_action():
    env = gym.make("Unicycle-v0")
    obs, _ = env.reset(seed=0)
    for name in UNICYCLE:
        a, state = make_agent(name, env).predict(obs)
        assert a.shape == (2,) and state is None and env.action_space.contains(a)


def test_agents_cli_table_and_json(capsys):
    assert main(["agents"]) == 0
    out = capsys.readouterr().out
    assert "Unicycle-v0" in out and "polar" in out and "Unicycle-v0 [clock=True]" in out
    assert main(["agents", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    row = next(r for r in data["envs"] if r["id"] == "Unicycle-v0" and not r["kwargs"])
    assert set(UNICYCLE) <= set(row["agents"])
    assert {a["name"] for a in data["agents"]} == set(agent_names())
    assert main(["agents", "--env", "Nope-v0"]) == 2


def test_reproduce_fast(tmp_path):
    assert main(["reproduce", "--out", str(tmp_path), "--fast", "--only", "unicycle", "ppr"]) == 0
    data = json.loads((tmp_path / "reproduce.json").read_text())
    uni = data["unicycle"]
    for case in ("I", "II"):
        for method in ("sinusoidal", "piecewise", "polynomial"):
            r = uni[case][method]
            assert r["final_error"] < 5e-3 and r["path_length"] > math.hypot(1.0, 3.0)
        for method in ("samson", "hybrid"):
            assert np.isfinite(uni[case][method]["final_error"])
        assert uni[case]["hybrid"]["final_error"] < 0.05
    ppr = data["ppr"]
    assert abs(ppr["delta"] - 1.5776) < 1e-3 and abs(ppr["gamma_at_delta_deg"] - 60.0) < 1e-3
    assert abs(ppr["gamma_at_delta_deg_solve_ivp"] - ppr["gamma_at_delta_deg"]) < 1e-3 and ppr["final_error"] < 1e-5
    for f in uni["figures"] + ppr["figures"]:
        assert (tmp_path / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_reproduce_space_robot_fast(tmp_path, capsys):
    """The section 7.8.4 case study through the CLI, checked against the first-principles
    model of the rods (zero angular momentum, not (7.33)): theta_1(t1) by solve_ivp, the side
    and cycle count by quadrature of the holonomy along the square."""
    from scipy.integrate import solve_ivp
    from test_classical_holonomy import _first_principles_side, _first_principles_theta1dot

    assert main(["reproduce", "--out", str(tmp_path), "--fast", "--only", "space_robot"]) == 0
    assert "space robot t1" in capsys.readouterr().out
    sr = json.loads((tmp_path / "reproduce.json").read_text())["space_robot"]
    q0, qf = np.radians(sr["q0_deg"]), np.radians(sr["qf_deg"])
    assert sr["q0_deg"] == [30.0, -30.0, 30.0] and sr["qf_deg"] == [90.0, 30.0, -30.0]  # the chapter's example
    ref = solve_ivp(lambda t, x: [_first_principles_theta1dot(x, np.array([1.0, -1.0])), 1.0, -1.0], (0, math.pi / 3), q0,
                    rtol=1e-12, atol=1e-13).y[0, -1]
    assert sr["theta1_t1_deg"] == pytest.approx(math.degrees(ref), abs=1e-6)
    side, cycles = _first_principles_side(qf[1:], math.radians(sr["holonomy_needed_deg"]))
    assert sr["n_cycles"] == cycles and sr["delta_deg"] == pytest.approx(math.degrees(side), abs=1e-5)
    assert sr["n_cycles"] * sr["holonomy_per_cycle_deg"] == pytest.approx(sr["holonomy_needed_deg"], abs=1e-6)
    assert sr["final_error_deg"] < 1e-3
    for f in sr["figures"]:
        assert (tmp_path / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_reproduce_unknown_section_is_a_clear_error(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--fast", "--only", "unicycle", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown section(s) ['nope']" in err and "space_robot" in err  # names it and lists the available ones
    assert not (tmp_path / "reproduce.json").exists()  # nothing ran
