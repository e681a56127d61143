"""Reliability, part 1: property-based tests over every system and every registered
env and documented variant, generated from the registry (`tests/reliability/_reliability.py`).

* env rollouts with random valid parameters (drawn from the `param(...)` ranges each system
  declares), random env options (dt, action bounds), random start states and velocities,
  and random actions including the action-space extremes and far beyond them: observations
  finite and inside their spaces, rewards finite, angles wrapped, A(q)^T G(q) = 0 along the
  visited states, every termination explained by an `info` flag;
* system kernels at random configurations and inputs: A^T G = 0, admissible velocities,
  wrapped and finite steps, batched == row-wise, the goal-frame error and its inverse;
* identities of the models that provide them: zero angular momentum (space robot),
  dE/dt = power (dynamic models), the integral h(q) of the holonomic PPR inversion,
  qdot = G(q) v for second-order plants.

Bad input, parameter sweeps, singularities and determinism are in the sibling files
test_reliability_inputs.py, test_reliability_faults.py, test_reliability_determinism.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _reliability import (
    VARIANT_IDS,
    VARIANTS,
    check_annihilation,
    check_observation,
    check_state,
    check_termination_explained,
    configuration,
    env_class,
    make_raw,
    plant_of,
    random_valid_params,
    registered_kwargs,
)
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.function_scoped_fixture])

#: fractions of a parameter range (near both ends included: phi_max close to pi/2, tiny l)
fraction = st.one_of(st.sampled_from([1e-4, 0.5, 1.0 - 1e-4]), st.floats(1e-3, 1.0 - 1e-3))

#: action factors in units of the action bound: the extremes of the space and far beyond
action_factor = st.one_of(
    st.sampled_from([-1.0, 1.0, 0.0, -10.0, 10.0, 1e6, -1e6]),
    st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False),
)


def _make_with(env_id: str, kw: dict, fracs: list[float], dt_frac: float, umax_scale: float):
    """An env with random valid parameters and options; None if a cross-field condition
    rejects the combination (such a ValueError must name a parameter)."""
    probe = make_raw(env_id, **kw)
    params = random_valid_params(probe, kw, fracs)
    bound_name = getattr(plant_of(probe), "action_bound_name", "u_max")
    options = {"dt": 0.005 * 10.0 ** (2.0 * dt_frac), bound_name: tuple(float(v) * umax_scale for v in probe.u_max)}
    try:
        env = make_raw(env_id, **{**kw, **params, **options})
    except ValueError as exc:
        assert any(k in str(exc) for k in params), exc
        return None
    return env


ROLLOUT_ARGS = dict(
    seed=st.integers(0, 2**31 - 1),
    fracs=st.lists(fraction, min_size=1, max_size=4),
    dt_frac=st.floats(0.0, 1.0),
    umax_scale=st.sampled_from([1.0, 0.1, 10.0]),
    start=st.sampled_from(["sampled", "random_state"]),
    data=st.data(),
)


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
@settings(max_examples=5, **SETTINGS)
@given(**ROLLOUT_ARGS)
def test_property_rollouts_stay_finite_and_valid(variant, seed, fracs, dt_frac, umax_scale, start, data):
    _rollout(variant, seed, fracs, dt_frac, umax_scale, start, data, steps=15)


@pytest.mark.slow
@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
@settings(max_examples=60, **SETTINGS)
@given(**ROLLOUT_ARGS)
def test_property_rollouts_stay_finite_and_valid_slow(variant, seed, fracs, dt_frac, umax_scale, start, data):
    """The heavier variant (python -m pytest -m slow): more examples, longer rollouts."""
    _rollout(variant, seed, fracs, dt_frac, umax_scale, start, data, steps=100)


def _rollout(variant, seed, fracs, dt_frac, umax_scale, start, data, steps):
    env_id, kw = variant
    env = _make_with(env_id, kw, fracs, dt_frac, umax_scale)
    assume(env is not None)
    u = env.unwrapped
    obs, info = env.reset(seed=seed)
    if start == "random_state":
        # a random configuration (and velocity, at order 2) inside the start box widened by 25%
        rng = np.random.default_rng(seed)
        lo, hi = u.task.start_low, u.task.start_high
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * 1.25
        q = rng.uniform(mid - half, mid + half)
        x = q
        sd = getattr(plant_of(u), "state_dim", u.system.n)
        if sd > u.system.n:
            x = np.concatenate([q, rng.normal(0.0, 1.0, sd - u.system.n)])
        try:
            obs, info = env.reset(seed=seed, options={"state": x})
        except ValueError as exc:  # outside the chart or the bounds: rejected, naming the option
            assert "state" in str(exc), exc
            obs, info = env.reset(seed=seed)
    check_observation(env, obs)
    check_state(u)
    q0 = configuration(u)
    assert not bool(u.system.singular(q0)), "a reset state is at a singularity"
    assert not bool(u.task.out_of_bounds(q0)), "a reset state is out of bounds"
    m = env.action_space.shape[0]
    hi = env.action_space.high.astype(float)
    for _ in range(steps):
        factors = np.array(data.draw(st.lists(action_factor, min_size=m, max_size=m)))
        obs, r, term, trunc, info = env.step((factors * hi).astype(np.float32))
        assert math.isfinite(r), r
        assert math.isfinite(info["error"])
        check_observation(env, obs)
        check_state(u)
        check_termination_explained(u, info, term)
        if term or trunc:
            break
    env.close()


# ----- system kernels at random configurations ---------------------------------------------------
def _system_and_task(env_id, kw, fracs):
    env = _make_with(env_id, kw, fracs, 0.5, 1.0)
    assume(env is not None)
    return env.unwrapped.system, env.unwrapped.task, env.unwrapped


def _random_configurations(system, task, rng, size=32):
    """Configurations far outside the start box too: linear coordinates within the bounds,
    angles unwrapped in [-10, 10] (the kernels must accept them), plus special angles."""
    n = system.n
    mask = np.asarray(system.angle_mask, dtype=bool)
    b = np.asarray(task.state_bound, dtype=float)
    q = rng.uniform(-b, b, size=(size, n))
    q[:, mask] = rng.uniform(-10.0, 10.0, size=(size, int(mask.sum())))
    special = np.array([0.0, np.pi, -np.pi, np.pi / 2, -np.pi / 2, 1e-12])
    q[: len(special), mask] = special[:, None]
    return q[~np.asarray(system.singular(q))]


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
@settings(max_examples=4, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), fracs=st.lists(fraction, min_size=1, max_size=4))
def test_property_system_kernels(variant, seed, fracs):
    env_id, kw = variant
    system, task, u_env = _system_and_task(env_id, kw, fracs)
    rng = np.random.default_rng(seed)
    q = _random_configurations(system, task, rng)
    if len(q) == 0:
        return
    u = rng.uniform(-3.0, 3.0, size=(len(q), system.m))
    if plant_of(u_env) is system:
        u = u * u_env.u_max[: system.m]
    # A(q)^T G(q) = 0 (7.2) and the model velocity is admissible
    check_annihilation(system, q)
    qd = system.qdot(q, u)
    assert np.all(np.isfinite(qd))
    scale = 1.0 + np.max(np.abs(system.A(q)), axis=(-2, -1)) * np.max(np.abs(qd), axis=-1)
    assert np.all(system.constraint_residual(q, qd) <= 1e-10 * scale)
    # one step: finite, angles wrapped; batched == row by row (one code path for single/vector)
    dt = u_env.dt
    q1 = system.step(q, u, dt)
    assert np.all(np.isfinite(q1))
    mask = np.asarray(system.angle_mask, dtype=bool)
    assert np.all(q1[:, mask] >= -np.pi) and np.all(q1[:, mask] < np.pi)
    rows = np.stack([system.step(q[i], u[i], dt) for i in range(min(len(q), 4))])
    np.testing.assert_allclose(rows, q1[: len(rows)], rtol=1e-12, atol=1e-12)
    # goal-frame error: zero at the goal, wrapped angles, and compose inverts it
    goal = system.wrap(q[::-1])
    e = system.relative(q, goal)
    assert np.all(np.isfinite(e))
    assert np.all(e[:, mask] >= -np.pi) and np.all(e[:, mask] < np.pi)
    assert np.allclose(system.relative(goal, goal), 0.0, atol=1e-9)
    back = system.compose(goal, e)
    d = system.wrap(q) - system.wrap(back)
    d[:, mask] = (d[:, mask] + np.pi) % (2 * np.pi) - np.pi
    assert np.allclose(d, 0.0, atol=1e-7 * (1.0 + np.max(np.abs(q)) ** (max(system.n - 2, 1)))), np.max(np.abs(d))


# ----- identities of the models that provide them ---------------------------------------------------
def _variants_with(predicate):
    out = []
    for v in VARIANTS:
        u = make_raw(v[0], **v[1])
        if predicate(u):
            out.append(v)
        u.close()
    return out


MOMENTUM_VARIANTS = _variants_with(lambda u: hasattr(u.system, "angular_momentum"))


@pytest.mark.parametrize("variant", MOMENTUM_VARIANTS, ids=[f"{v[0]}{v[1]}" for v in MOMENTUM_VARIANTS])
@settings(max_examples=6, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), fracs=st.lists(fraction, min_size=1, max_size=4))
def test_property_zero_angular_momentum(variant, seed, fracs):
    """The space robot's kinematic model (7.33) keeps the angular momentum L(q, qdot) zero."""
    env_id, kw = variant
    system, task, _ = _system_and_task(env_id, kw, fracs)
    rng = np.random.default_rng(seed)
    q = _random_configurations(system, task, rng)
    u = rng.uniform(-3.0, 3.0, size=(len(q), system.m))
    qd = system.qdot(q, u)
    L = system.angular_momentum(q, qd)
    # scale: the momentum each joint rate alone would carry
    scale = 1.0 + np.max(np.abs(system.angular_momentum(q, np.ones_like(qd)))) * np.max(np.abs(qd))
    assert np.max(np.abs(L)) <= 1e-10 * scale


ENERGY_VARIANTS = _variants_with(lambda u: hasattr(plant_of(u), "energy") and hasattr(getattr(plant_of(u), "kernels", None), "power"))


@pytest.mark.parametrize("variant", ENERGY_VARIANTS, ids=[f"{v[0]}{v[1]}" for v in ENERGY_VARIANTS])
@settings(max_examples=6, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1))
def test_property_energy_balance(variant, seed):
    """Dynamic models: dE/dt along xdot = f(x) + G(x) tau equals the input power qdot^T S tau
    (central difference of E along the model's own vector field vs the power kernel)."""
    env_id, kw = variant
    u = make_raw(env_id, **kw)
    p = plant_of(u)
    rng = np.random.default_rng(seed)
    q = _random_configurations(u.system, u.task, rng, size=16)
    v = rng.normal(0.0, 1.0, size=(len(q), u.system.m))
    x = p.join(q, v)
    tau = rng.uniform(-1.0, 1.0, size=(len(q), p.m)) * u.u_max
    xd = p.qdot(x, tau)
    h = 1e-6
    dE = (p.energy(x + h * xd) - p.energy(x - h * xd)) / (2 * h)
    power = p.kernels.power(q, v, tau)
    assert np.allclose(dE, power, rtol=1e-5, atol=1e-6 * (1.0 + np.max(np.abs(power))))


ORDER2_VARIANTS = _variants_with(lambda u: getattr(plant_of(u), "order", 1) == 2)


@pytest.mark.parametrize("variant", ORDER2_VARIANTS, ids=[f"{v[0]}{v[1]}" for v in ORDER2_VARIANTS])
@settings(max_examples=4, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1))
def test_property_second_order_configuration_rate(variant, seed):
    """Order-2 plants: the configuration moves with the kinematic model's rate for the
    velocities v (qdot = G(q) v, (7.43)), so it is admissible (A^T qdot = 0)."""
    env_id, kw = variant
    u = make_raw(env_id, **kw)
    p = plant_of(u)
    rng = np.random.default_rng(seed)
    q = _random_configurations(u.system, u.task, rng, size=16)
    v = rng.normal(0.0, 1.0, size=(len(q), u.system.m))
    a = rng.uniform(-1.0, 1.0, size=(len(q), p.m)) * u.u_max
    xd = p.qdot(p.join(q, v), a)
    qd = xd[..., : u.system.n]
    # the kinematic model's own rate (with the steering stop of the steered vehicles)
    np.testing.assert_allclose(qd, u.system.qdot(q, v), rtol=1e-10, atol=1e-10)
    assert np.all(u.system.constraint_residual(q, qd) <= 1e-10 * (1.0 + np.max(np.abs(qd))))


HOLONOMIC_VARIANTS = _variants_with(lambda u: hasattr(u.system, "holonomic_h") and getattr(u.system, "inverse", None) == "holonomic")


@pytest.mark.parametrize("variant", HOLONOMIC_VARIANTS, ids=[f"{v[0]}{v[1]}" for v in HOLONOMIC_VARIANTS])
@settings(max_examples=4, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), fracs=st.lists(fraction, min_size=1, max_size=2))
def test_property_holonomic_integral_constant(variant, seed, fracs):
    """PPR under (7.38): h(q) = q1 + q2 - w q3 + l (s3 + c3) is a first integral."""
    env_id, kw = variant
    system, task, _ = _system_and_task(env_id, kw, fracs)
    rng = np.random.default_rng(seed)
    q = _random_configurations(system, task, rng, size=16)
    dt, w = 0.05, float(system.params.w)
    # inputs for which one period turns q3 by at most 0.5 rad (q3dot = (u1 + u2) / w): the
    # RK4 error then stays far below the tolerance, whatever l and w are
    u = rng.uniform(-1.0, 1.0, size=(len(q), system.m)) * min(2.0, 0.25 * w / dt)
    q1 = system.flow(q, u, dt)  # unwrapped q3
    scale = 1.0 + np.abs(system.holonomic_h(q)) + float(system.params.l) + w
    assert np.allclose(system.holonomic_h(q1), system.holonomic_h(q), rtol=0, atol=1e-7 * np.max(scale))


# ----- the registry carries the documented variants ---------------------------------------------------
@pytest.mark.parametrize("env_id", sorted({v[0] for v in VARIANTS}))
def test_registry_rows_carry_their_documented_variants(env_id):
    """Every structural kwarg of an env (drive, inverse, n, n_trailers, ...), order=2 where the
    env supports it, and clock=True appear in some documented variant of its registry row, so
    the generic tests (check_env, these property tests) run on them."""
    from nonholonomic_envs.envs.registry import entry

    cls = env_class(env_id)
    if registered_kwargs(env_id):
        return  # an alias row of another row's env class (e.g. a goal-conditioned ID): covered there
    variants = entry(env_id).variants
    given = {k for v in variants for k in v}
    missing = [k for k in cls.system_kwargs if k not in given]
    if 2 in getattr(cls, "orders", (1,)) and len(getattr(cls, "orders", (1,))) > 1 and not any(v.get("order") == 2 for v in variants):
        missing.append("order=2")
    if not any(v.get("clock") for v in variants):
        missing.append("clock=True")
    assert not missing, f"{env_id}: no registry variant sets {missing}"
    assert {} in variants, "the default configuration is a variant"


def test_property_tests_replay_in_ci():
    """The hypothesis profile loaded by conftest: derandomized, no example database (so CI and
    a local run draw the same examples), the reproduce blob printed on failure."""
    import os

    from hypothesis import settings as hsettings

    if os.environ.get("HYPOTHESIS_PROFILE", "ci") != "ci":
        pytest.skip("another hypothesis profile was asked for")
    assert hsettings.default.derandomize is True and hsettings.default.database is None
    assert hsettings.default.print_blob is True
