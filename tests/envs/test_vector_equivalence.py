"""Native vector envs against gymnasium's SyncVectorEnv and AsyncVectorEnv, to the letter.

For every registered ID and variant, in the NEXT_STEP and SAME_STEP autoreset modes, the
native `gym.make_vec` env and gymnasium's own vector envs over `gym.make` copies are stepped
with the same actions through staggered episode ends (out of bounds in a small arena, a
jackknife where the system has one, truncation by a short time limit, at different steps
in different sub-envs). Rewards, flags and infos must be identical under gymnasium's
`data_equivalence(..., exact=True)`: the same keys, the same `_key` masks, the same values
including the entries behind a False mask (zero, as gymnasium's `_add_info` leaves them),
`final_obs` / `final_info` included. Observations too, bitwise (native and single envs run
the same compiled step row by row). With rendering on, sub-env 0's frames are those of the first sub-env of
SyncVectorEnv (one trail point per step, none doubled by an autoreset).

AsyncVectorEnv starts one process per sub-env: the default suite runs it on a
representative subset (a Box env with a jackknife, a goal env with `u` in its infos), the
whole registry under `-m slow`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import registered_variants, variant_id
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode

from nonholonomic_envs.envs.vector import NonholonomicVectorEnv

VARIANTS = registered_variants()
IDS = [variant_id(v) for v in VARIANTS]
MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP]
MODE_IDS = [m.value for m in MODES]
N, STEPS, MAX_STEPS = 4, 20, 9


def _episode_kwargs(env_id: str, kw: dict) -> dict:
    """kw with a long control period (dt = 0.2 s), the smallest arena the env accepts, and
    success ending the episode under loose tolerances, where the env accepts each: episodes
    then end early, and at different steps in different sub-envs."""
    out = dict(kw)
    for extras in ([{"dt": 0.2}], [{"state_bound": b} for b in (1.5, 2.05, 2.5)],
                   [{**success, **vel} for success in ({"terminate_on_success": True, "pos_tol": 1.0, "ang_tol": 2.0}, {"terminate_on_success": True})
                    for vel in ({"vel_tol": 10.0}, {})]):
        for extra in extras:
            try:
                gym.make(env_id, **out, **extra).close()
            except ValueError:
                continue
            out.update(extra)
            break
    return out


def _actions(rng: np.random.Generator, hi: np.ndarray) -> np.ndarray:
    """Row 0: every input at +130% of its bound (clipped); row 1: the first input only (out
    of the arena); row 2: reversing at full steering (jackknifes a trailer train); row 3:
    uniform in 1.3 x the bounds."""
    act = (rng.uniform(-1.3, 1.3, (N, hi.size)) * hi).astype(np.float32)
    act[0] = 1.3 * hi
    act[1] = 0.0
    act[1, 0] = hi[0]
    act[2] = 1.3 * hi
    act[2, 0] = -1.3 * hi[0]
    return act


def _check(native_result, ref_result, what: str) -> None:
    *head, info_n = native_result
    *ref_head, info_r = ref_result
    if len(head) == 1:  # a reset: (obs, info)
        assert data_equivalence(head[0], ref_head[0], exact=True), what
    else:
        assert data_equivalence(head[0], ref_head[0], exact=True), (what, "obs")
        assert data_equivalence(head[1:], ref_head[1:], exact=True), (what, "reward/terminated/truncated", head[1:], ref_head[1:])
    info_n, info_r = dict(info_n), dict(info_r)
    fo_n, fo_r = info_n.pop("final_obs", None), info_r.pop("final_obs", None)
    assert (fo_n is None) == (fo_r is None) and (fo_n is None or data_equivalence(fo_n, fo_r, exact=True)), (what, "final_obs")
    assert data_equivalence(info_n, info_r, exact=True), (what, "info", info_n, info_r)


def _compare(env_id: str, kw: dict, mode: AutoresetMode, reference: type, render: bool = False) -> dict:
    """Step the native env and the reference vector env in lockstep; returns what was seen
    (info keys, final_info keys, whether episode ends were staggered)."""
    kw = _episode_kwargs(env_id, kw)
    render_kw = {"render_mode": "rgb_array", "render_size": (64, 64)} if render else {}
    native = gym.make_vec(env_id, num_envs=N, max_episode_steps=MAX_STEPS, autoreset_mode=mode, **kw, **render_kw)
    assert isinstance(native, NonholonomicVectorEnv)
    ref = reference([lambda: gym.make(env_id, max_episode_steps=MAX_STEPS, **kw, **render_kw) for _ in range(N)], autoreset_mode=mode)
    seen = {"keys": set(), "final_info": set(), "staggered": False, "true": set()}
    try:
        _check(native.reset(seed=11), ref.reset(seed=11), "reset")
        rng = np.random.default_rng(3)
        hi = native.single_action_space.high
        for k in range(STEPS):
            act = _actions(rng, hi)
            rn, rr = native.step(act), ref.step(act)
            _check(rn, rr, f"step {k}")
            if render:
                assert np.array_equal(native.render(), ref.render()[0]), f"frame {k}"
            done = rr[2] | rr[3]
            seen["staggered"] |= bool(done.any() and not done.all())
            info = rr[4]
            seen["keys"] |= {key for key in info if not key.startswith("_")}
            seen["final_info"] |= set(info.get("final_info", {}))
            seen["true"] |= {key for key, v in info.items() if not key.startswith("_") and getattr(v, "dtype", None) == np.dtype(bool) and v.any()}
            seen["true"] |= {
                key for key, v in info.get("final_info", {}).items() if not key.startswith("_") and getattr(v, "dtype", None) == np.dtype(bool) and v.any()
            }
    finally:
        native.close()
        ref.close()
    return seen


@pytest.mark.parametrize("mode", MODES, ids=MODE_IDS)
@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_infos_equal_sync_vector_env(variant, mode):
    env_id, kw = variant
    seen = _compare(env_id, kw, mode, gym.vector.SyncVectorEnv)
    assert seen["staggered"], "the run must end episodes at different steps in different sub-envs"


def test_runs_cover_out_of_bounds_jackknife_and_truncation():
    """The staggered ends of the comparison runs include each kind of episode end."""
    seen = _compare("NTrailer-v0", {}, AutoresetMode.SAME_STEP, gym.vector.SyncVectorEnv)
    assert {"out_of_bounds", "jackknife"} <= seen["true"], seen
    assert {"final_obs", "final_info"} <= seen["keys"] and "jackknife" in seen["final_info"]
    seen = _compare("Unicycle-v0", {}, AutoresetMode.NEXT_STEP, gym.vector.SyncVectorEnv)
    assert "out_of_bounds" in seen["true"]


@pytest.mark.parametrize("mode", MODES, ids=MODE_IDS)
@pytest.mark.parametrize("env_id", ["Unicycle-v0", "NTrailer-v0", "UnicycleGoal-v0"])
def test_render_frames_equal_sync_vector_env(env_id, mode):
    """Sub-env 0's frames through autoresets: one trail point per step."""
    _compare(env_id, {}, mode, gym.vector.SyncVectorEnv, render=True)


ASYNC_SUBSET = [("NTrailer-v0", {}), ("UnicycleGoal-v0", {"reward_type": "dense"})]


@pytest.mark.parametrize("mode", MODES, ids=MODE_IDS)
@pytest.mark.parametrize("variant", ASYNC_SUBSET, ids=[variant_id(v) for v in ASYNC_SUBSET])
def test_infos_equal_async_vector_env(variant, mode):
    seen = _compare(*variant, mode, gym.vector.AsyncVectorEnv)
    assert seen["staggered"]


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES, ids=MODE_IDS)
@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_infos_equal_async_vector_env_every_variant(variant, mode):
    seen = _compare(*variant, mode, gym.vector.AsyncVectorEnv)
    assert seen["staggered"]
