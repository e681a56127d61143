"""Reliability, part 3: singularities and numerical faults.

States that approach a singularity end the episode with an `info` flag and a finite
observation inside its space, never an exception or a NaN:

* N-trailer jackknife: backing up from a nearly jackknifed train -> info["jackknife"];
* steering at the stop phi_max, with phi_max as close to the rear-drive singularity pi/2 as
  the declared range allows: finite, the stop holds, no exception;
* a state planted at a singular configuration (generic search over every env with a
  singular set) -> the system's `singular_reason()` flag;
* runaway steps (the largest action bounds the float32 action space can carry, long dt,
  extreme actions) on every env: finite observations and rewards, a flagged termination;
* an integrator returning NaN/inf/overflowing states -> info["numerical_fault"], previous
  state kept;
* classical agents at their own singular points (at the goal, zero distance, z_1 = 0, ...):
  finite actions, so an evaluation never stops on a NaN action.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from _reliability import (
    VARIANT_IDS,
    VARIANTS,
    agent_signature,
    check_observation,
    check_termination_explained,
    configuration,
    flat,
    make_raw,
    plant_of,
)

#: the tests provoke overflows and divisions by zero on purpose (runaway steps, states at the
#: singular sets); the envs report them as faults and flags, which the tests check, so
#: numpy's RuntimeWarnings on the way are expected here
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


def _lift(u, q: np.ndarray) -> np.ndarray:
    """The plant state at rest at configuration q."""
    p = plant_of(u)
    return np.asarray(p.join(q), dtype=float) if hasattr(p, "join") and getattr(p, "state_dim", u.system.n) > u.system.n else np.asarray(q, dtype=float)


def _step_checked(env, a):
    obs, r, term, trunc, info = env.step(np.asarray(a, dtype=np.float32))
    check_observation(env, obs)
    assert math.isfinite(r) and math.isfinite(info["error"]), (r, info)
    check_termination_explained(env, info, term)
    return obs, r, term, trunc, info


TRAILERS = [v for v in VARIANTS if getattr(make_raw(v[0], **v[1]).system, "n_trailers", 0) >= 1]


@pytest.mark.parametrize("variant", TRAILERS, ids=[f"{v[0]}{v[1]}" for v in TRAILERS])
@pytest.mark.parametrize("jackknife_angle", [None, 0.4, 2.5])
def test_backing_into_a_jackknife_ends_the_episode(variant, jackknife_angle):
    env_id, kw = variant
    kw = dict(kw, **({} if jackknife_angle is None else {"jackknife_angle": jackknife_angle}))
    env = make_raw(env_id, **kw)
    s = env.system
    ja = float(s.params.jackknife_angle)
    q = np.zeros(s.n)
    q[4] = ja - 0.05  # theta_1 - theta_0 just below the jackknife angle
    env.reset(seed=0, options={"state": _lift(env, q)})
    a = np.zeros(env.action_space.shape)
    a[0] = env.action_space.low[0]  # full reverse: the relative angle grows
    for _ in range(400):
        obs, r, term, trunc, info = _step_checked(env, a)
        if term:
            break
    assert term and info.get("jackknife"), info
    assert np.max(np.abs(s.relative_angles(configuration(env)))) >= ja
    for _ in range(3):  # stepping on after the termination stays finite, no exception
        obs, r, *_ = env.step(a)
        assert np.all(np.isfinite(flat(obs))) and math.isfinite(r)


STEERED = [v for v in VARIANTS if hasattr(make_raw(v[0], **v[1]).task, "phi_max")]


@pytest.mark.parametrize("variant", STEERED, ids=[f"{v[0]}{v[1]}" for v in STEERED])
@pytest.mark.parametrize("phi_max", [math.pi / 4, math.pi / 2 - 1e-3, math.pi / 2 - 1e-9])
def test_steering_at_the_stop_near_the_rear_drive_singularity(variant, phi_max):
    """Driving and steering hard into the stop, with phi_max up to just below pi/2 (where
    tan(phi) of (7.27) is ~1e9): the stop holds and everything stays finite."""
    env_id, kw = variant
    env = make_raw(env_id, **kw, phi_max=phi_max)
    i = env.task.phi_index
    for sign in (1.0, -1.0):
        q = np.zeros(env.system.n)
        q[i] = sign * phi_max
        env.reset(seed=0, options={"state": _lift(env, q)})
        a = sign * env.action_space.high
        for _ in range(15):
            obs, r, term, trunc, info = _step_checked(env, a)
            assert abs(configuration(env)[i]) <= phi_max + 1e-12
            if term:
                break


def _singular_state(u, rng):
    s, t = u.system, u.task
    mask = np.asarray(s.angle_mask, dtype=bool)
    q = rng.uniform(t.start_low, t.start_high, size=(4000, s.n))
    q[:, mask] = rng.uniform(-np.pi, np.pi, size=(4000, int(mask.sum())))
    q = q[np.asarray(s.singular(q))]
    return q[0] if len(q) else None


SINGULAR = [v for v in VARIANTS if _singular_state(make_raw(v[0], **v[1]), np.random.default_rng(0)) is not None]


@pytest.mark.parametrize("variant", SINGULAR, ids=[f"{v[0]}{v[1]}" for v in SINGULAR])
def test_a_singular_state_is_flagged_not_raised(variant):
    """A state at the singular set (planted, as a run that got there would leave it) ends the
    episode with the system's flag; the observation is finite and in its space."""
    env_id, kw = variant
    env = make_raw(env_id, **kw)
    env.reset(seed=0)
    q = _singular_state(env, np.random.default_rng(0))
    env.state = _lift(env, q)
    obs, r, term, trunc, info = _step_checked(env, np.zeros(env.action_space.shape))
    reason = plant_of(env).singular_reason()
    assert term and info.get(reason), info


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
def test_runaway_steps_stay_finite_and_are_flagged(variant):
    """The largest action bounds a float32 Box can carry, dt = 1 s, extreme actions."""
    env_id, kw = variant
    probe = make_raw(env_id, **kw)
    name = getattr(plant_of(probe), "action_bound_name", "u_max")
    big = float(np.finfo(np.float32).max) / 4
    env = make_raw(env_id, **{**kw, "dt": 1.0, name: big})
    rng = np.random.default_rng(0)
    for episode in range(3):
        env.reset(seed=episode)
        for _ in range(6):
            # mixed magnitudes: equal extremes can cancel (a unicycle at v = w turns on a unit circle)
            a = rng.choice([-1.0, -1e-3, 0.0, 1e-6, 1.0], size=env.action_space.shape) * env.action_space.high
            obs, r, term, trunc, info = _step_checked(env, a)
            if term:
                break


FAULTS = {
    "nan": lambda x: np.full(np.shape(x), np.nan),
    "one_inf": lambda x: np.where(np.arange(np.shape(x)[-1]) == 0, np.inf, x),
    "overflowing_cost": lambda x: np.where(np.arange(np.shape(x)[-1]) == 0, 1e200, x),
}


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_integrator_faults_end_the_episode_with_the_previous_state(variant, fault, monkeypatch):
    env_id, kw = variant
    # the numpy methods: a monkeypatched plant is a Python override, which the compiled step
    # refuses (its own faults: tests/envs/test_kernels.py::test_kernel_nan_flow_is_a_fault)
    env = make_raw(env_id, **kw, compiled=False)
    obs0, _ = env.reset(seed=0)
    before = np.array(env.state, copy=True)
    p = plant_of(env)
    bad = FAULTS[fault]
    monkeypatch.setattr(p, "step", lambda x, u, dt: bad(np.asarray(x, dtype=float)))
    obs, r, term, trunc, info = _step_checked(env, np.zeros(env.action_space.shape))
    wrapped_away = fault == "overflowing_cost" and bool(np.asarray(env.system.angle_mask)[0])
    if wrapped_away:  # a huge angle is only an angle: no fault, but still finite
        return
    assert term and info.get("numerical_fault"), info
    assert np.array_equal(env.state, before)


# ----- classical agents at their own singular points ----------------------------------------------
def _agent_cases():
    from baselines.agents import agents_for, constants_of

    cases, seen = [], set()
    for env_id, kw in VARIANTS:
        env = gym.make(env_id, **kw)  # the spec carries the env ID some agents key on
        for e in agents_for(constants_of(env)):
            sig = agent_signature(env, e.name)
            if e.kind != "classical" or sig in seen:
                continue  # classical laws divide by distances; each once per system/order/obs kind
            seen.add(sig)
            cases.append((env_id, kw, e.name))
    return cases


AGENT_CASES = _agent_cases()


def _special_starts(u) -> list[np.ndarray]:
    """Configurations where feedback laws divide by zero: the goal itself, zero distance with a
    heading error, pure lateral offsets, z_1 = 0 (first coordinate zero), and every angle at
    the chart limits +-pi/2 of the chained-form transformations and near the wrap point;
    episodes start at rest (v = 0), the singular point of dynamic feedback linearization."""
    n = u.system.n
    goal = np.asarray(u.goal, dtype=float)
    mask = np.asarray(u.system.angle_mask, dtype=bool)
    out = [goal.copy()]
    for k in range(min(n, 3)):
        for d in (0.5, -1e-9):
            q = np.zeros(n)
            q[k] = d
            out.append(u.system.compose(goal, q))
    # each angle alone at the chart limits of the chained-form transformations (heading
    # +-pi/2: tan/sec blow up) and at the wrap point
    for k in np.flatnonzero(mask):
        for a in (np.pi / 2, -np.pi / 2 + 1e-9, np.pi - 1e-9):
            q = np.zeros(n)
            q[k] = a
            out.append(u.system.compose(goal, q))
    return out


@pytest.mark.parametrize("case", AGENT_CASES, ids=[f"{c[2]}@{c[0]}{c[1] or ''}" for c in AGENT_CASES])
def test_classical_agents_finite_at_their_singular_points(case):
    from baselines.agents import make_agent

    env_id, kw, name = case
    env = make_raw(env_id, **kw)
    agent = make_agent(name, env)
    for q in _special_starts(env):
        try:
            obs, _ = env.reset(seed=0, options={"state": _lift(env, q), "goal": env.goal})
        except ValueError:
            continue  # outside this env's chart: not a state an agent can meet
        start = True
        for _ in range(6):
            a, _ = agent.predict(obs[None], episode_start=np.array([start]))
            start = False
            assert np.all(np.isfinite(a)), (name, q, a)
            obs, r, term, trunc, info = _step_checked(env, a[0])
            if term or trunc:
                break


VECTOR_IDS = sorted({v[0] for v in VARIANTS if gym.spec(v[0]).vector_entry_point is not None})


@pytest.mark.parametrize("env_id", VECTOR_IDS)
def test_vector_env_runaway_steps_stay_finite_and_flagged(env_id):
    """The batched path under the largest action bounds: every row finite and in the single
    observation space, rewards finite, terminations flagged per row."""
    probe = make_raw(env_id)
    name = getattr(plant_of(probe), "action_bound_name", "u_max")
    N = 4
    env = gym.make_vec(env_id, num_envs=N, dt=1.0, **{name: float(np.finfo(np.float32).max) / 4})
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    reason = plant_of(probe).singular_reason()
    for _ in range(6):
        a = rng.choice([-1.0, -1e-3, 0.0, 1e-6, 1.0], size=env.action_space.shape) * env.action_space.high
        obs, r, term, trunc, info = env.step(a.astype(np.float32))
        assert np.all(np.isfinite(flat(obs))) and np.all(np.isfinite(r))
        assert env.observation_space.contains(obs)
        explained = np.zeros(N, dtype=bool)
        for k in ("is_success", "out_of_bounds", "numerical_fault", reason):
            if k in info:
                explained |= np.asarray(info[k], dtype=bool) & np.asarray(info.get("_" + k, np.ones(N, dtype=bool)), dtype=bool)
        assert np.all(explained[np.asarray(term)]), (term, info)
    env.close()
