"""Plain pickle and deep copy of every registered env and native vector env, mid-episode.

Gymnasium's own `test_pickle_env` (tests/envs/test_envs.py) pickles `gym.make(ID)` and
compares a step of the loaded env with the original's; here every registered ID and variant
(single env through `gym.make`, native vector env through `gym.make_vec`) is pickled and
deep-copied mid-episode, and the copies are stepped in lockstep with the original through
episode ends and (auto)resets: observations, rewards, flags and infos must be bitwise equal
(`data_equivalence(..., exact=True)`), and the original must continue exactly as an untouched
twin does (a copy shares nothing with it, e.g. no generator addresses).
"""

from __future__ import annotations

import copy
import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from conftest import registered_variants, variant_id
from gymnasium.utils.env_checker import data_equivalence

from nonholonomic_envs.pickling import Rebuildable, is_generated_code

VARIANTS = registered_variants()
#: a short episode cap so that the continued rollouts cross episode ends (and resets)
CAP = 6


def _actions(space: gym.Space, k: int, seed: int) -> list[np.ndarray]:
    space.seed(seed)
    return [space.sample() for _ in range(k)]


def _rollout_single(env: gym.Env, actions) -> list:
    out = []
    for a in actions:
        r = env.step(a)
        out.append(r)
        if r[2] or r[3]:
            out.append(env.reset())  # unseeded: continues the env's own generator
    return out


def _rollout_vec(env, actions) -> list:
    return [env.step(a) for a in actions]


def _copies(env):
    return [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]


@pytest.mark.parametrize("env_id,kw", VARIANTS, ids=[variant_id(p) for p in VARIANTS])
def test_single_env_pickle_and_deepcopy_continue_bitwise(env_id, kw):
    envs = [gym.make(env_id, max_episode_steps=CAP, **kw) for _ in range(2)]  # original + untouched twin
    acts = _actions(envs[0].action_space, 2 + 2 * CAP, 0)
    for e in envs:
        e.reset(seed=3)
        _rollout_single(e, acts[:2])
    original, twin = envs
    copies = _copies(original)
    expected = _rollout_single(twin, acts[2:])
    for env in [original] + copies:
        got = _rollout_single(env, acts[2:])
        assert data_equivalence(got, expected, exact=True)
    for e in envs + copies:
        e.close()


@pytest.mark.parametrize("env_id,kw", VARIANTS, ids=[variant_id(p) for p in VARIANTS])
def test_vector_env_pickle_and_deepcopy_continue_bitwise(env_id, kw):
    envs = [gym.make_vec(env_id, num_envs=3, max_episode_steps=CAP, **kw) for _ in range(2)]
    acts = _actions(envs[0].action_space, 2 + 2 * CAP, 1)
    for e in envs:
        e.reset(seed=5)
        _rollout_vec(e, acts[:2])
    original, twin = envs
    copies = _copies(original)
    expected = _rollout_vec(twin, acts[2:])  # crosses the autoresets (RowDraws, fresh generators)
    for env in [original] + copies:
        assert data_equivalence(_rollout_vec(env, acts[2:]), expected, exact=True)
    for e in envs + copies:
        e.close()


@pytest.mark.parametrize("env_id", ["Unicycle-v0", "CarLike-v0", "SpaceRobot-v0"])
def test_large_batch_vector_env_pickles_with_its_compiled_kernel(env_id):
    """The compiled step is left out of the pickle (a handle into a generated module) and
    fetched again by the loaded env, which continues bitwise."""
    envs = [gym.make_vec(env_id, num_envs=64, max_episode_steps=CAP) for _ in range(2)]
    assert envs[0].env.step_kernel() is not None
    acts = _actions(envs[0].action_space, 2 + 2 * CAP, 2)
    for e in envs:
        e.reset(seed=9)
        _rollout_vec(e, acts[:2])
    loaded = pickle.loads(pickle.dumps(envs[0]))
    assert "_kernel" not in loaded.env.__getstate__()
    expected = _rollout_vec(envs[1], acts[2:])
    assert data_equivalence(_rollout_vec(loaded, acts[2:]), expected, exact=True)
    assert loaded.env.step_kernel() is not None


def test_pickle_loads_in_a_fresh_process():
    """The pickle names no run-time object: a new interpreter loads and steps it like the
    original (what multiprocessing and checkpoint users do)."""
    env = gym.make("NTrailer-v0")
    env.reset(seed=0)
    a = np.array([0.5, 0.2], dtype=np.float32)
    env.step(a)
    blob = pickle.dumps(env)
    expected = env.step(a)[0]
    code = (
        "import pickle, sys, numpy as np; import nonholonomic_envs; "
        "env = pickle.loads(sys.stdin.buffer.read()); "
        "sys.stdout.buffer.write(env.step(np.array([0.5, 0.2], dtype=np.float32))[0].tobytes())"
    )
    out = subprocess.run([sys.executable, "-c", code], input=blob, capture_output=True, check=True, timeout=120)
    assert out.stdout == expected.tobytes()


def _generated(src: str, name: str):
    ns: dict = {}
    exec(compile(src, f"<generated {name}>", "exec"), ns)
    return ns[name]


def test_generated_code_detection():
    gen = _generated("def f(x):\n    return x\n", "f")
    assert is_generated_code(gen) and is_generated_code((1, gen)) and is_generated_code([gen])
    assert not is_generated_code(np.sin) and not is_generated_code(copy.deepcopy) and not is_generated_code(3.0)

    def local():
        return 0

    assert is_generated_code(local)


class Holder(Rebuildable):
    """Holds generated code and (wrongly) does not say how to rebuild it."""

    def __init__(self):
        self.fn = _generated("def g():\n    return 1\n", "g")


def test_unrebuilt_generated_attribute_is_a_clear_error():
    with pytest.raises(TypeError, match=r"Holder\.fn holds generated code"):
        pickle.loads(pickle.dumps(Holder()))


def test_space_robot_physics_deepcopy_continues_bitwise_over_many_steps():
    """The pymunk twin: a copy made 40 periods (2000 pymunk substeps) into an episode
    continues bitwise for 40 more (chipmunk's warm-start impulses are rebuilt by replay)."""
    env = gym.make("SpaceRobotPhysics-v0")
    env.reset(seed=0)
    acts = _actions(env.action_space, 80, 4)
    for a in acts[:40]:
        env.step(a)
    copies = _copies(env)
    for a in acts[40:]:
        r = [e.step(a) for e in [env] + copies]
        assert all(data_equivalence(r[0], x, exact=True) for x in r[1:])
    assert all(np.array_equal(env.unwrapped.state, c.unwrapped.state) for c in copies)


def test_pymunk_chain_copy_replays_state_changes_and_motor_drive():
    from nonholonomic_envs.physics.space_robot import PymunkSpaceRobot
    from nonholonomic_envs.systems.space_robot import SpaceRobot

    sim = PymunkSpaceRobot(SpaceRobot(), np.array([0.1, 0.4, -0.3]), np.array([0.2, -0.1]), motors=True)
    sim.step_velocity(lambda t: np.array([np.sin(t), 0.5]), 0.05)
    sim.set_state(np.array([0.0, 0.2, 0.1]), np.array([0.0, 0.3]))
    sim.step_velocity(lambda t: np.array([0.1, np.cos(t)]), 0.02)
    loaded = pickle.loads(pickle.dumps(sim))
    assert loaded.t == sim.t and np.array_equal(loaded.x(), sim.x())
    for s in (sim, loaded):
        s.step_velocity(lambda t: np.array([0.3, -t]), 0.03)
    assert np.array_equal(loaded.x(), sim.x()) and loaded.hinge_error() == sim.hinge_error()
