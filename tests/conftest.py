import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import nonholonomic_envs  # noqa: E402,F401  (registers the envs)

try:  # property tests: the same examples on every run unless another profile is asked for
    from hypothesis import settings as _hsettings

    # "ci" (the default): derandomized (examples derived from each test's source, so a CI
    # failure replays locally with the same command), no example database (.hypothesis/ is
    # not committed), the reproduce blob printed on failure. "explore": random examples, for
    # a local search with HYPOTHESIS_PROFILE=explore; a failure prints its seed and blob.
    _hsettings.register_profile("ci", derandomize=True, database=None, print_blob=True)
    _hsettings.register_profile("explore", derandomize=False, print_blob=True)
    _hsettings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
except ImportError:  # pragma: no cover - hypothesis is in the test extra
    pass
from nonholonomic_envs.envs.registry import ENVS  # noqa: E402


def registered_variants():
    """(env_id, kwargs) for every registered env and each of its documented variants."""
    return [(e.id, v) for e in ENVS for v in e.variants]


def variant_id(p):
    env_id, kw = p
    return env_id + ("" if not kw else "[" + ",".join(f"{k}={v}" for k, v in kw.items()) + "]")


def flat_obs(obs):
    """An observation as one flat float array (Dict observations of goal-conditioned envs
    are concatenated in key order)."""
    import numpy as np

    if isinstance(obs, dict):
        return np.concatenate([np.ravel(obs[k]) for k in sorted(obs)])
    return np.ravel(obs)


def env_system(env_id, **kw):
    """The kinematic system of a registered env (with those kwargs)."""
    import gymnasium as gym

    env = gym.make(env_id, **kw)
    try:
        return env.unwrapped.system
    finally:
        env.close()



import multiprocessing as _mp  # noqa: E402

import gymnasium.envs.registration as _registration  # noqa: E402
import gymnasium.wrappers as _wrappers  # noqa: E402
import pytest  # noqa: E402

_TIME_LIMIT = _wrappers.TimeLimit
_START_METHOD = _mp.get_start_method()  # the effective one (as the first process start fixes it)


@pytest.fixture(autouse=True)
def _process_state_untouched(request):
    """A test must not leave process-wide changes that alter later tests: gymnasium's TimeLimit
    (importing rl_zoo3 replaces it) and multiprocessing's start method (importing torchrl
    sets 'spawn'); both change what AsyncVectorEnv workers do."""
    yield
    problems = []
    if _wrappers.TimeLimit is not _TIME_LIMIT or _registration.__dict__.get("TimeLimit", _TIME_LIMIT) is not _TIME_LIMIT:
        problems.append("gymnasium's TimeLimit was replaced (rl_zoo3 imported in-process?)")
    if _mp.get_start_method() != _START_METHOD:
        _mp.set_start_method(_START_METHOD, force=True)
        problems.append("multiprocessing's start method was changed (torchrl imported directly?)")
    if problems:
        pytest.fail(f"{request.node.nodeid} left process-wide state changed: " + "; ".join(problems))
