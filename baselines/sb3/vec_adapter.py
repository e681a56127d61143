"""SB3 `VecEnv` over the native numpy vector env: batched stepping in one process.

`NativeVecEnv(env_id, n_envs, **env_kwargs)` (or `make_native_vec_env`) builds
`nonholonomic_envs.envs.vector.NonholonomicVectorEnv` with `autoreset_mode=SAME_STEP` and
presents it with SB3's semantics, exactly those of `DummyVecEnv` over `gym.make` copies
(tests/learned/test_sb3_adapter.py compares the two transition by transition):

* `step` returns (obs, rewards float32, dones = terminated | truncated, infos), a list of one
  dict per sub-env; a sub-env whose episode ended is reset in the same step, its last
  observation in `infos[i]["terminal_observation"]`, and every info has
  `"TimeLimit.truncated" = truncated and not terminated`; the info of a finished episode is
  that of its last step (as DummyVecEnv), the new episode's reset info is in `reset_infos[i]`;
* `seed(s)` makes the next `reset()` seed sub-env i with s + i (SB3's convention, the same
  as gymnasium's), `set_options` passes reset options (state/goal) to the next reset;
* `get_attr` returns the per-sub-env values of `state`, `goal`, `t`, `np_random`,
  `elapsed_steps`, and for any other name the prototype env's attribute (the sub-envs share
  it: spaces, dt, system, task, ...). `set_attr` of a shared attribute must address all
  sub-envs (ValueError otherwise); `env_method` calls the prototype's method once per index,
  which is right for pure methods (e.g. `compute_reward` for HER) — the prototype holds no
  per-sub-env episode state;
* `get_images` renders each sub-env (with `render_mode="rgb_array"`), so SB3's tiled
  `render()` works; `env_is_wrapped` is False (no gymnasium wrappers in a native batch).

Goal-conditioned envs (Dict observations, `envs.goal`): the observations are SB3's dict of
arrays, an `OrderedDict` in the observation space's key order as DummyVecEnv returns it
(`achieved_goal`, `desired_goal`, `observation`), each (n_envs, dim) float32;
`terminal_observation` is the sub-env's last observation as a dict; each info carries the
applied input `u` as the single env's does. HER (`HerReplayBuffer`) relabels through
`env_method("compute_reward", achieved (B, g), desired (B, g), infos, indices=[0])`: the
prototype's batched `compute_reward`, the very function whose values the batch's step
rewards are (tests/learned/test_sb3_adapter.py compares with DummyVecEnv, HER+SAC included).

Works under `VecNormalize` and `VecMonitor` (tested); use `VecMonitor` rather than the
per-env `Monitor` wrapper.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Iterable, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from nonholonomic_envs.envs.vector import NonholonomicVectorEnv

__all__ = ["NativeVecEnv", "make_native_vec_env"]

#: info keys of the native vector env that are per-step values for every sub-env
_BASE_KEYS = ("error", "is_success", "t", "out_of_bounds")


class NativeVecEnv(VecEnv):
    """SB3 VecEnv adapter of `NonholonomicVectorEnv`; see the module docstring."""

    def __init__(self, env_id: str | NonholonomicVectorEnv, n_envs: int = 1, **env_kwargs: Any) -> None:
        import nonholonomic_envs  # noqa: F401  (registers the IDs)

        if isinstance(env_id, NonholonomicVectorEnv):
            venv = env_id
            if venv.autoreset_mode is not AutoresetMode.SAME_STEP:
                raise ValueError("the native vector env must use autoreset_mode=SAME_STEP for SB3 semantics")
        else:
            if "max_episode_steps" not in env_kwargs:
                env_kwargs["max_episode_steps"] = gym.spec(env_id).max_episode_steps
            venv = NonholonomicVectorEnv(env_id, n_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
        self.venv = venv
        self._actions: np.ndarray | None = None
        space = venv.single_observation_space
        #: Dict observations: the key order of SB3's dict observations (that of the space)
        self._obs_keys: tuple[str, ...] | None = tuple(space.spaces) if isinstance(space, gym.spaces.Dict) else None
        super().__init__(venv.num_envs, space, venv.single_action_space)

    def _sb3_obs(self, obs: Any) -> Any:
        """The native batch's observation as SB3's VecEnv gives it: the array, or for Dict
        observations an OrderedDict of (n_envs, dim) arrays in the space's key order (as
        DummyVecEnv's `dict_to_obs`). The arrays are fresh each step: no copies needed."""
        if self._obs_keys is None:
            return obs
        return OrderedDict((k, obs[k]) for k in self._obs_keys)

    # ----- reset / step ------------------------------------------------------------------------
    def reset(self):
        options = self._batched_options()
        obs, info = self.venv.reset(seed=list(self._seeds), options=options)
        self.reset_infos = self._split_infos(info, range(self.num_envs))
        self._reset_seeds()
        self._reset_options()
        return self._sb3_obs(obs)

    def _batched_options(self) -> dict[str, Any] | None:
        opts = self._options
        if not any(opts):
            return None
        keys = set(opts[0])
        if any(set(o) != keys for o in opts):
            raise ValueError("reset options must name the same keys for every sub-env of a native vector env")
        out: dict[str, Any] = {}
        for k in keys:
            vals = [o[k] for o in opts]
            out[k] = None if all(v is None for v in vals) else np.stack([np.asarray(v, dtype=float) for v in vals])
        return out

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        N = self.num_envs
        final = info.get("final_info")
        infos = self._split_infos(info, range(N))
        if dones.any():
            done_idx = np.flatnonzero(dones)
            final_infos = self._split_infos(final, done_idx)
            final_obs = info["final_obs"]
            for j, i in enumerate(done_idx):
                self.reset_infos[i] = {k: infos[i][k] for k in ("error", "is_success", "t")}
                infos[i] = final_infos[j]
                infos[i]["terminal_observation"] = final_obs[i]
        time_limit = (truncated & ~terminated).tolist()
        for d, tl in zip(infos, time_limit):
            d["TimeLimit.truncated"] = tl
        return self._sb3_obs(obs), reward.astype(np.float32), dones, infos

    @staticmethod
    def _split_infos(info: dict[str, Any], idx: Iterable[int]) -> list[dict[str, Any]]:
        """One dict per sub-env in idx from gymnasium's dict of arrays with `_key` masks."""
        idx = list(idx)
        full_keys, full_vals = [], []  # 1-D entries every sub-env in idx has: one tolist each
        partial = []
        for k, v in info.items():
            if k.startswith("_") or k in ("final_obs", "final_info") or isinstance(v, dict):
                continue
            mask = info.get("_" + k)
            v = np.asarray(v)
            mask = None if mask is None else np.asarray(mask)
            if v.ndim == 1 and v.dtype != object and (mask is None or mask[idx].all()):
                full_keys.append(k)
                full_vals.append(v[idx].tolist())  # Python scalars, as v[i].item()
            else:
                partial.append((k, v, mask))
        out = [dict(zip(full_keys, vals)) for vals in zip(*full_vals)] if full_keys else [{} for _ in idx]
        for k, v, mask in partial:
            for d, i in zip(out, idx):
                if mask is None or mask[i]:
                    d[k] = v[i].item() if v.ndim == 1 and v.dtype != object else (np.array(v[i]) if v.dtype != object else v[i])
        return out

    # ----- attributes, methods -------------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [self.venv.sub_env_attr(attr_name, i) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        idx = self._indices(indices)
        if attr_name in ("state", "goal"):
            arr = getattr(self.venv, attr_name)
            arr[idx] = value
            return
        if attr_name == "t":
            self.venv.t[idx] = value
            return
        if sorted(set(idx)) != list(range(self.num_envs)):
            raise ValueError(
                f"set_attr({attr_name!r}) on a subset of sub-envs: the native vector env shares "
                "non-state attributes among all sub-envs (pass indices=None)"
            )
        setattr(self.venv.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        method = getattr(self.venv.env, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    # ----- rendering, closing --------------------------------------------------------------
    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return [self.venv.render_sub_env(i) for i in range(self.num_envs)]

    def close(self) -> None:
        self.venv.close()


def make_native_vec_env(
    env_id: str,
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    monitor: bool = True,
    info_keywords: tuple[str, ...] = ("is_success",),
) -> VecEnv:
    """Drop-in for SB3's `make_vec_env(env_id, n_envs, seed, env_kwargs=...)`: the native
    adapter, seeded (sub-env i with seed + i), under `VecMonitor` (episode returns/lengths,
    and `info_keywords` of the last step) unless monitor=False."""
    from stable_baselines3.common.vec_env import VecMonitor

    venv: VecEnv = NativeVecEnv(env_id, n_envs, **(env_kwargs or {}))
    if seed is not None:
        venv.seed(seed)
    if monitor:
        venv = VecMonitor(venv, info_keywords=info_keywords)
    return venv
