"""Reliability, part 2: bad input across every registered env and variant.

Every bad input gives a `ValueError` whose message names the offending argument and states
what is allowed (asserted), and the env stays usable after it:

* actions: NaN/inf, wrong shape, wrong dtype -> ValueError at `step`, state untouched;
  out-of-bound finite actions are clipped (same transition as the bound itself);
* reset options: NaN/inf/wrongly shaped/out-of-bounds/out-of-chart `state` and `goal`
  (steering beyond phi_max, jackknifed trailers, singular configurations), unknown keys,
  non-dict options; random option vectors (hypothesis): rejected or a valid episode;
* kwargs: unknown names; every `param()`-ranged Params field swept out of its range (the
  message names the field and the declared range); every Params field declares a range;
  the structural kwargs that are not Params fields (drive, inverse, n, n_trailers, order,
  goal_conditioned, ...) and every env option / task field fuzzed with nonsense values.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from _reliability import (
    ENV_IDS,
    VARIANT_IDS,
    VARIANTS,
    assert_names,
    check_observation,
    configuration,
    env_class,
    flat,
    make_raw,
    names_a_range,
    param_classes,
    plant_of,
    range_texts,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nonholonomic_envs.envs.core import ENV_OPTIONS
from nonholonomic_envs.envs.tasks import TaskConfig


def _snapshot(u):
    return (np.array(u.state, copy=True), np.array(u.goal, copy=True), float(u.t))


def _same(a, b) -> bool:
    return np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


# ----- actions --------------------------------------------------------------------------------------
def _bad_actions(m: int) -> list:
    bad = [
        np.full(m, np.nan), np.full(m, np.inf), np.full(m, -np.inf), np.r_[np.zeros(m - 1), np.nan],
        np.zeros(m + 1), np.zeros((1, m)), np.zeros((2, m)), np.zeros(0), [],
        np.zeros(m, dtype=complex) + 1j, np.array([object()] * m), np.array(["a"] * m), ["a"] * m,
        np.ones(m, dtype=bool), None, "go", {"u": np.zeros(m)},
    ]
    if m > 1:
        bad += [np.zeros(m - 1), 0.0]
    return bad


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
def test_bad_actions_raise_and_leave_the_env_untouched(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    u = env.unwrapped
    m = env.action_space.shape[0]
    for bad in _bad_actions(m):
        before = _snapshot(u)
        with pytest.raises(ValueError) as exc:
            env.step(bad)
        msg = str(exc.value)
        assert "action" in msg and any(w in msg for w in ("shape", "finite", "numeric")), msg
        assert _same(before, _snapshot(u)), f"a rejected action changed the env: {bad!r}"
    # the env is still usable; other real dtypes and containers are accepted
    for ok in (np.zeros(m, dtype=np.float16), np.zeros(m, dtype=np.int8), [0.0] * m, tuple([0] * m)):
        obs, r, term, trunc, info = env.step(ok)
        check_observation(env, obs)
        assert math.isfinite(r)
    env.close()


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
def test_out_of_bound_actions_are_clipped(variant):
    """A finite action beyond the bounds gives exactly the transition of the bound itself."""
    env_id, kw = variant
    a, b = gym.make(env_id, **kw), gym.make(env_id, **kw)
    a.reset(seed=3)
    b.reset(seed=3)
    hi = a.action_space.high
    signs = np.where(np.arange(hi.shape[0]) % 2 == 0, 1.0, -1.0)
    for scale in (1e300, 7.0):
        oa = a.step(signs * scale * hi.astype(float))
        ob = b.step((signs * hi).astype(np.float32))
        assert np.array_equal(flat(oa[0]), flat(ob[0])) and oa[1] == ob[1]
        if oa[2] or oa[3]:
            break


# ----- reset options ------------------------------------------------------------------------------------
def _bad_vectors(u) -> list:
    n = u.system.n
    lin = np.flatnonzero(~np.asarray(u.system.angle_mask, dtype=bool))
    sd = int(getattr(plant_of(u), "state_dim", n))  # (q, v) is a valid `state` at order 2
    bad = [np.full(n, np.nan), np.full(n, np.inf), np.r_[np.zeros(n - 1), -np.inf], np.zeros(max(n, sd) + 1), np.zeros((2, n)),
           np.zeros(0), "abc", {"q": 0}, [None] * n, np.full(n, 1e300)]
    if len(lin):  # just outside the arena
        far = np.zeros(n)
        far[lin[0]] = 1.01 * float(np.asarray(u.task.state_bound)[lin[0]])
        bad.append(far)
    return bad


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
def test_bad_reset_options_raise_and_env_stays_usable(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    u = env.unwrapped
    for key in ("state", "goal"):
        for bad in _bad_vectors(u):
            before = _snapshot(u)
            with pytest.raises(ValueError) as exc:
                env.reset(options={key: bad})
            assert_names(exc.value, key)
            assert _same(before, _snapshot(u))
            # still usable: the running episode continues
            obs, r, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
            check_observation(env, obs)
    for bad_options in ({"stat": u.state}, {"state": u.state, "seed": 1}, "abc", 5, ["state"]):
        with pytest.raises(ValueError) as exc:
            env.reset(options=bad_options)
        assert "option" in str(exc.value) and names_a_range(str(exc.value)), exc.value
    obs, _ = env.reset(seed=0)
    check_observation(env, obs)
    env.close()


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), key=st.sampled_from(["state", "goal"]))
def test_property_random_reset_options_rejected_or_valid(variant, data, key):
    """Any option vector either raises a ValueError naming the option and what is allowed,
    or starts a valid episode (finite observation inside its space, state in the chart)."""
    env_id, kw = variant
    u = make_raw(env_id, **kw)
    n = u.system.n
    b = float(np.max(np.asarray(u.task.state_bound)))
    entry = st.one_of(st.floats(-1.3 * b, 1.3 * b), st.sampled_from([np.nan, np.inf, -np.inf, 1e300, np.pi, -np.pi, 20.0]))
    vec = np.array(data.draw(st.lists(entry, min_size=n, max_size=n)))
    try:
        obs, info = u.reset(seed=0, options={key: vec})
    except ValueError as exc:
        assert_names(exc, key)
        obs, info = u.reset(seed=0)
        check_observation(u, obs)
        return
    check_observation(u, obs)
    q = configuration(u)
    assert np.all(np.isfinite(vec)), "a non-finite option was accepted"
    assert not bool(u.system.singular(q)) and not bool(u.task.out_of_bounds(q))
    assert not bool(u.system.singular(u.goal)) and not bool(u.task.out_of_bounds(u.goal))


def _singular_configurations(u, rng, size=4000):
    """Configurations inside the bounds at which the system is singular (random search)."""
    s, t = u.system, u.task
    mask = np.asarray(s.angle_mask, dtype=bool)
    q = rng.uniform(t.start_low, t.start_high, size=(size, s.n))
    q[:, mask] = rng.uniform(-np.pi, np.pi, size=(size, int(mask.sum())))
    if hasattr(t, "phi_index"):  # steering within its stop: that limit is tested separately
        q[:, t.phi_index] = 0.0
    return q[np.asarray(s.singular(q))][:3]


@pytest.mark.parametrize("variant", VARIANTS, ids=VARIANT_IDS)
def test_singular_option_states_and_goals_rejected(variant):
    """Reset options at a singularity (a jackknifed train, ...) are rejected naming the option
    and the condition; a generic search, so a new system with a singular set is covered."""
    env_id, kw = variant
    u = make_raw(env_id, **kw)
    found = _singular_configurations(u, np.random.default_rng(0))
    for q in found:
        for key in ("state", "goal"):
            with pytest.raises(ValueError) as exc:
                u.reset(options={key: q})
            assert_names(exc.value, key, u.system.singular_reason())
    u.reset(seed=0)


STEERED = [v for v in VARIANTS if hasattr(make_raw(v[0], **v[1]).task, "phi_max")]


@pytest.mark.parametrize("variant", STEERED, ids=[f"{v[0]}{v[1]}" for v in STEERED])
def test_steering_beyond_the_stop_rejected(variant):
    """Steered vehicles: |phi| > phi_max (also phi = +-pi/2, the rear-drive singularity) is
    rejected in reset options, the start/goal boxes and the fixed goal, naming phi_max."""
    env_id, kw = variant
    u = make_raw(env_id, **kw)
    i, pm = u.task.phi_index, u.task.phi_max
    for phi in (1.001 * pm, -1.001 * pm, np.pi / 2, -np.pi / 2, 3.0):
        q = np.array(u.state, dtype=float)[: u.system.n] * 0.0
        q[i] = phi
        for key in ("state", "goal"):
            with pytest.raises(ValueError) as exc:
                u.reset(options={key: q})
            assert_names(exc.value, key, "phi_max")
        with pytest.raises(ValueError) as exc:
            make_raw(env_id, **kw, goal=q)
        assert_names(exc.value, "goal", "phi_max")
        lo, hi = np.array(u.task.start_low), np.array(u.task.start_high)
        hi[i] = abs(phi)
        with pytest.raises(ValueError) as exc:
            make_raw(env_id, **kw, start_low=lo, start_high=hi)
        assert_names(exc.value, "start_high", "phi_max")
    # at the stop itself is fine
    q = np.zeros(u.system.n)
    q[i] = pm
    obs, _ = u.reset(options={"state": q})
    check_observation(u, obs)


# ----- kwargs ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_unknown_kwargs_rejected_naming_them(env_id):
    others = {f.name for e in ENV_IDS for p in param_classes(env_class(e)) for f in dataclasses.fields(p)}
    others |= {k for e in ENV_IDS for k in env_class(e).system_kwargs}
    cls = env_class(env_id)
    foreign = sorted(others - set(cls.allowed_kwargs()))
    for name in ["no_such_option", "DT", "u_maxx", "seed", "render"] + foreign[:4]:
        with pytest.raises(ValueError) as exc:
            gym.make(env_id, **{name: 1})
        assert_names(exc.value, name, "allowed")
    gym.make(env_id).reset(seed=0)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_params_field_declares_its_range(env_id):
    for p in param_classes(env_class(env_id)):
        undeclared = [f.name for f in dataclasses.fields(p) if f.metadata.get("low") is None and f.metadata.get("high") is None]
        assert not undeclared, f"{p.__name__} fields without a param() range: {undeclared}"


def _out_of_range_values(low, high, closed, default):
    bad = [float("nan"), float("inf"), float("-inf"), "abc"]
    if default is not None:
        bad.append(None)
    if math.isfinite(low):
        bad.append(low if not closed[0] else low - max(1e-3, 1e-3 * abs(low)))
        bad.append(low - 1e3)
    if math.isfinite(high):
        bad.append(high if not closed[1] else high + max(1e-3, 1e-3 * abs(high)))
        bad.append(high + 1e3)
    if isinstance(default, (int, np.integer)) and not isinstance(default, bool):
        bad.append((low if math.isfinite(low) else default) + 0.5)  # a non-integer size
    return bad


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_parameter_sweep_out_of_range_names_parameter_and_range(env_id):
    """Every ranged Params field (system and plant), each out-of-range value: at make time
    and on the Params dataclass itself, a ValueError naming the field and the declared range."""
    cls = env_class(env_id)
    for p in param_classes(cls):
        defaults = p()
        for name, (low, high, closed) in p.ranges().items():
            d = getattr(defaults, name)
            texts = range_texts(low, high, closed)
            for bad in _out_of_range_values(low, high, closed, d):
                values = [bad]
                if isinstance(d, tuple) and len(d) > 0:  # a bad element first or last
                    values = [(bad,) + tuple(d[1:]), tuple(d[:-1]) + (bad,)]
                for value in values:
                    with pytest.raises(ValueError) as exc:
                        make_raw(env_id, **{name: value})
                    assert_names(exc.value, name, range_text=texts)
                    with pytest.raises(ValueError) as exc:
                        dataclasses.replace(defaults, **{name: value})
                    assert_names(exc.value, name, range_text=texts)
    obs, _ = make_raw(env_id).reset(seed=0)  # unaffected
    assert np.all(np.isfinite(flat(obs)))


NONSENSE = ["__bogus__", -7, 2.5, float("nan"), None, True, (1,), {}]


def _structural_kwargs(cls) -> list[str]:
    """Kwargs that are neither Params fields nor the options fuzzed below (drive, inverse, n,
    n_trailers, order, goal_conditioned, reward_type, ...)."""
    fuzzed = set(CURATED) | set(TaskConfig.field_names()) | set(ACTION_BOUNDS)
    return sorted(set(cls.system_kwargs) | {k for k in ENV_OPTIONS if k not in fuzzed})


def _works(env_id: str, kw: dict) -> None:
    """An accepted kwarg gives a working env."""
    env = make_raw(env_id, **kw)
    obs, _ = env.reset(seed=0)
    check_observation(env, obs)
    obs, r, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    check_observation(env, obs)
    assert math.isfinite(r)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_structural_kwargs_validated(env_id):
    cls = env_class(env_id)
    names = _structural_kwargs(cls)
    for name in names:
        for bad in NONSENSE:
            try:
                _works(env_id, {name: bad})
            except ValueError as exc:
                assert_names(exc, name)
                continue
            assert bad != "__bogus__", f"{name}='__bogus__' was accepted"


def _documented_default(u, name: str) -> Any:
    """The value the default env uses for kwarg `name` (env option, task field, system or
    plant parameter, system option); the goal options, absent on a plain env, by their type."""
    if name == "goal_conditioned":
        return False
    if name == "reward_type":
        return "dense"
    if name in ("a_max", "tau_max"):
        name = "u_max"  # the env's action bound, whatever its kwarg name
    for obj in (u, u.task.config, getattr(u.system, "params", None), getattr(plant_of(u), "params", None), u.system,
                plant_of(u)):
        if obj is not None and hasattr(obj, name):
            return getattr(obj, name)
    raise AssertionError(f"{type(u).__name__}: no default found for its documented kwarg {name!r}")


def _wrong_types_and_values(default: Any) -> list:
    """Values of the wrong type (or outside every documented domain) for a kwarg whose default
    is `default`: a bool flag, an integer size/order, a real number, an option string, or a
    vector of numbers (None is left out for vectors: it means "the default" for several)."""
    if isinstance(default, (bool, np.bool_)):
        return [None, 1, 0, "yes", 2.5, (True,), np.float64(1.0)]
    if isinstance(default, (int, np.integer)):
        return [2.5, float(default), True, False, None, "1", -1, (int(default),), float("nan"), 1j]
    if isinstance(default, (float, np.floating)):
        return [True, False, "1.0", 1j, (), None, {}, np.bool_(True)]
    if isinstance(default, str):
        return [None, "__bogus__", 1, True, default.upper(), default.encode(), (default,)]
    k = max(np.size(default), 1) if default is not None else 2
    return [True, "abc", ("1.0",) * k, (True,) * k, (1j,) * k, {}]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_documented_kwarg_refuses_wrong_types_and_values(env_id):
    """Generated from the registry: every kwarg an env documents (`allowed_kwargs`: env
    options, task fields, system and plant parameters, system options such as order, drive,
    n_trailers, inverse, n) refuses values of the wrong type - order=2.5, n_trailers=True,
    drive=None, dt="1.0", u_max=(True, True), ... - with a ValueError naming it (never
    another exception, never a silent coercion)."""
    cls = env_class(env_id)
    u = make_raw(env_id)
    accepted = []
    for name in cls.allowed_kwargs():
        default = _documented_default(u, name)
        for bad in _wrong_types_and_values(default):
            try:
                make_raw(env_id, **{name: bad})
            except ValueError as exc:
                assert name in str(exc), f"{env_id}: {name}={bad!r}: the message does not name {name!r}: {exc}"
                continue
            accepted.append(f"{name}={bad!r}")
    assert not accepted, f"{env_id} accepted {accepted}"


def _curated(n: int) -> dict[str, list]:
    nan = float("nan")
    return {
        "dt": [0.0, -1.0, nan, float("inf"), "abc", None],
        "u_max": [0.0, -1.0, nan, 1e40, "abc", (1.0,) * (n + 5), None],
        "clock": ["yes", 1, None],
        "clock_frequencies": [(), (-1.0,), (nan,), "abc"],
        "terminate_on_success": ["no", None, 0],
        "render_extent": [(1.0, 0.0, 0.0, 1.0), (0.0, 1.0), "abc", 5, (nan, 1.0, 0.0, 1.0)],
        "render_size": [(1, 1), "abc", 5, None, (0,)],
        "pos_tol": [0.0, -1.0, nan, "abc"],
        "ang_tol": [0.0, -1.0, nan, "abc"],
        "state_bound": [0.0, -1.0, nan, "abc", (1.0,) * (n + 1)],
        "error_weights": [-1.0, nan, (1.0,) * (n + 1), "abc"],
        "input_weight": [-1.0, nan, float("inf"), "abc", None],
        "out_of_bounds_penalty": [-1.0, nan, float("inf"), "abc", None],
        "goal": [nan, (0.0,) * (n + 1), 1e9, "abc"],
        "start_low": [nan, (0.0,) * (n + 1), "abc", 1e9],
        "start_high": [nan, (0.0,) * (n + 1), "abc", 1e9],
        "goal_low": [(0.0,) * n],  # without goal_high
        "goal_high": [(0.0,) * n],
    }


CURATED = _curated(1)
#: the action-bound options; an env accepts exactly one of them (`plant.action_bound_name`)
ACTION_BOUNDS = ("u_max", "a_max", "tau_max")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_options_and_task_fields_validated(env_id):
    """A curated must-reject value list per env option / task field, then a generic fuzz of
    every option and field: either a working env or a ValueError naming it and the range."""
    u = make_raw(env_id)
    n = u.system.n
    allowed = set(env_class(env_id).allowed_kwargs())
    curated = {k: v for k, v in _curated(n).items() if k in allowed}
    if np.all(u.system.angle_mask):  # a box of angles only: any finite box is a valid one
        for k in ("start_low", "start_high"):
            curated[k] = [v for v in curated.get(k, []) if not (isinstance(v, float) and v == 1e9)]
    bound = getattr(plant_of(u), "action_bound_name", "u_max")
    bound_values = curated.get("u_max", [])
    for other in ACTION_BOUNDS:
        if other in allowed:  # the env's own bound gets the u_max list; the others are refused
            curated[other] = bound_values if other == bound else [1.0, u.u_max]
    if u.task.goal_low is not None:  # the env's default goal box completes a lone goal_low/high
        curated.pop("goal_low", None)
        curated.pop("goal_high", None)
    for name, values in curated.items():
        for bad in values:
            try:
                make_raw(env_id, **{name: bad})
            except ValueError as exc:
                assert_names(exc, name)
                continue
            pytest.fail(f"{env_id}: {name}={bad!r} was accepted")
    generic = [-1.0, 0.0, 1e40, -1e40, (), (float("nan"),) * n, object()]
    for name in [k for k in list(ENV_OPTIONS) + list(TaskConfig.field_names()) if k in allowed and k not in ACTION_BOUNDS]:
        for bad in generic:
            try:
                _works(env_id, {name: bad})
            except ValueError as exc:
                assert_names(exc, name)


# ----- vector envs ------------------------------------------------------------------------------------------
VECTOR_IDS = [e for e in ENV_IDS if gym.spec(e).vector_entry_point is not None]


@pytest.mark.parametrize("env_id", VECTOR_IDS)
def test_vector_env_bad_actions_raise_and_leave_it_untouched(env_id):
    """gym.make_vec (the native batched env, or its SyncVectorEnv fallback): bad action
    batches raise ValueError naming the action; the batch state is untouched."""
    N = 3
    env = gym.make_vec(env_id, num_envs=N)
    env.reset(seed=0)
    m = env.single_action_space.shape[0]
    base = env.unwrapped
    for bad in (np.full((N, m), np.nan), np.r_[np.zeros((N - 1, m)), np.full((1, m), np.inf)], np.zeros((N + 1, m)),
                np.zeros((N, m + 1)), np.zeros(N * m + 1), "go", np.zeros((N, m), dtype=complex)):
        before = np.array(getattr(base, "state", np.zeros(0)), copy=True)
        with pytest.raises(ValueError) as exc:
            env.step(bad)
        assert "action" in str(exc.value), exc.value
        assert np.array_equal(before, np.array(getattr(base, "state", np.zeros(0)))), "a rejected action batch changed the env"
    obs, r, term, trunc, info = env.step(np.zeros((N, m), dtype=np.float32))
    assert np.all(np.isfinite(flat(obs))) and np.all(np.isfinite(r))
    env.close()


def test_sequence_fields_take_one_number_or_one_per_element():
    """A field declared `param(..., sequence=True)` (the trailer lengths) takes one number or
    one per trailer, each range-checked; a scalar field refuses a sequence by name."""
    from nonholonomic_envs.systems.n_trailer import NTrailerParams

    assert NTrailerParams(l_i=(0.5, 0.7)).trailer_lengths(2) == (0.5, 0.7)
    assert NTrailerParams(l_i=0.6).trailer_lengths(3) == (0.6, 0.6, 0.6)
    with pytest.raises(ValueError, match=r"l_i\[1\] must be in"):
        NTrailerParams(l_i=(0.5, -0.7))
    with pytest.raises(ValueError, match="l must be a number, not a sequence"):
        NTrailerParams(l=(0.5, 0.7))
    env = gym.make("NTrailer-v0", n_trailers=2, l_i=(0.5, 0.7))
    assert env.unwrapped.system.params.l_i == (0.5, 0.7)
