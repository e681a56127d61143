"""Gymnasium / SB3 API conformance of every registered env and documented variant."""

import contextlib
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import flat_obs, registered_variants, variant_id
from gymnasium.utils.env_checker import check_env as gym_check_env

VARIANTS = registered_variants()

# The two documented, expected checker warnings; every other warning fails the check.
#  * the action Box is in physical units (u_max), not normalised to [-1, 1] (Gymnasium's and
#    SB3's wording): README "Conventions", Action;
#  * order-2 and dynamic envs observe the velocities v with infinite bounds (Gymnasium).
KNOWN_WARNINGS = (
    r".*For Box action spaces, we recommend using a symmetric and normalized space",
    r"We recommend you to use a symmetric and normalized Box action space",
    r".*A Box observation space (minimum|maximum) value is -?infinity",
)


@contextlib.contextmanager
def only_known_warnings():
    """Every warning raised inside is an error (Gymnasium reports an observation outside its
    space or a NaN/inf reward only as a warning), except the documented KNOWN_WARNINGS."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for pattern in KNOWN_WARNINGS:
            warnings.filterwarnings("ignore", message=pattern, category=UserWarning)
        yield


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_gymnasium_check_env(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    with only_known_warnings():
        gym_check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_sb3_check_env(variant):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    # SB3 calls compute_reward on the env it is given, and Gymnasium 1.x wrappers do not
    # forward attributes: a goal env is checked unwrapped (SB3's own VecEnvs reach it
    # through get_wrapper_attr).
    target = env.unwrapped if hasattr(env.unwrapped, "compute_reward") else env
    with only_known_warnings():  # warn=True: SB3's space checks and its NaN/inf check (VecCheckNan warns)
        sb3_checker.check_env(target, warn=True)
    env.close()


class _OutsideItsSpace(gym.Env):
    """Observes `value` (5.0: outside its Box(-1, 1)) with a NaN reward: Gymnasium's and SB3's
    checkers only warn about either."""

    def __init__(self, value: float = 5.0) -> None:
        self.value = value

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.full(2, self.value, np.float32), float("nan"), False, False, {}


def test_checker_warnings_other_than_the_known_ones_fail():
    with pytest.raises(UserWarning, match="not within the observation space|NaN"):
        with only_known_warnings():
            gym_check_env(_OutsideItsSpace(), skip_render_check=True)
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with pytest.raises(UserWarning, match="found nan in rewards"):  # only VecCheckNan's warning reports the reward
        with only_known_warnings():
            sb3_checker.check_env(_OutsideItsSpace(value=0.0), warn=True)
    with only_known_warnings():  # the known ones pass
        warnings.warn("\x1b[33mWARN: A Box observation space maximum value is infinity. This is probably too high.\x1b[0m")


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_seed_determinism(variant):
    env_id, kw = variant

    def run():
        env = gym.make(env_id, **kw)
        env.action_space.seed(123)
        obs, _ = env.reset(seed=7)
        out = [obs]
        for _ in range(30):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append(obs)
            out.append(np.array([r]))
            if term or trunc:
                obs, _ = env.reset()
        env.close()
        return np.concatenate([flat_obs(o) for o in out])

    a, b = run(), run()
    assert np.array_equal(a, b)


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_bad_actions_raise_and_env_stays_usable(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    m = env.action_space.shape[0]
    for bad in (np.full(m, np.nan), np.full(m, np.inf), np.zeros(m + 1), np.zeros((2, m)), "go"):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    obs, r, term, trunc, info = env.step(np.zeros(m))
    assert np.all(np.isfinite(flat_obs(obs))) and np.isfinite(r)
    env.close()


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_rgb_array_frame(variant):
    env_id, kw = variant
    env = gym.make(env_id, render_mode="rgb_array", **kw)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[:2] == tuple(reversed(env.unwrapped.render_size))
    assert frame.std() > 0  # something was drawn
    env.close()


@pytest.mark.parametrize("env_id", sorted({v[0] for v in VARIANTS}))
def test_unknown_kwarg_rejected(env_id):
    with pytest.raises(ValueError, match="no_such_option"):
        gym.make(env_id, no_such_option=1)


@pytest.mark.parametrize("env_id", sorted({v[0] for v in VARIANTS}))
@pytest.mark.parametrize(
    "kw,name",
    [({"dt": 0.0}, "dt"), ({"dt": -1.0}, "dt"), ({"dt": float("nan")}, "dt"), ({"u_max": -1.0}, "u_max"),
     ({"u_max": (1.0,) * 7}, "u_max"), ({"pos_tol": 0.0}, "pos_tol"), ({"goal": (0.0,)}, "goal"),
     ({"clock": "yes"}, "clock"), ({"state_bound": -1.0}, "state_bound")],
)
def test_invalid_env_kwargs_named(env_id, kw, name):
    with pytest.raises(ValueError, match=name):
        gym.make(env_id, **kw)


@pytest.mark.parametrize("env_id", sorted({v[0] for v in VARIANTS}))
def test_reset_options_state_goal(env_id):
    env = gym.make(env_id)
    n = env.unwrapped.system.n
    obs, info = env.reset(seed=0)
    q0 = env.unwrapped.state.copy()
    goal = env.unwrapped.goal.copy()
    env.reset(seed=1, options={"state": q0, "goal": goal})
    assert np.allclose(env.unwrapped.state, q0) and np.allclose(env.unwrapped.goal, goal)
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": np.full(n, np.nan)})
    with pytest.raises(ValueError, match="goal"):
        env.reset(options={"goal": np.zeros(n + 1)})
    with pytest.raises(ValueError, match="option"):
        env.reset(options={"stat": q0})
    env.reset(seed=0)  # still usable
    env.close()


@pytest.mark.parametrize("env_id", sorted({v[0] for v in VARIANTS}))
def test_numerical_fault_ends_episode_with_finite_observation(env_id, monkeypatch):
    """The numpy methods (compiled=False: a monkeypatched plant is a Python override)."""
    env = gym.make(env_id, compiled=False)
    obs0, _ = env.reset(seed=0)
    plant = env.unwrapped.plant  # the model the env integrates (the system itself at order 1)
    monkeypatch.setattr(plant, "step", lambda x, u, dt: np.full(np.shape(x), np.nan))
    obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert term and info["numerical_fault"]
    assert np.all(np.isfinite(flat_obs(obs))) and np.isfinite(r)
    assert np.allclose(flat_obs(obs), flat_obs(obs0), atol=1e-6) or env.unwrapped.clock


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the overflow is the point
@pytest.mark.parametrize("compiled", [True, False])
def test_overflowing_step_is_a_numerical_fault(compiled):
    """A finite step whose cost overflows (the chained form's u1^4 u2 dt^5 / 5! term at bounds
    near float32's largest) keeps the previous state and ends the episode, in the compiled
    step as in the numpy methods."""
    env = gym.make("ChainedForm-v0", n=6, u_max=[3e38, 3e38], state_bound=1e300, compiled=compiled)
    obs0, _ = env.reset(seed=0)
    q0 = env.unwrapped.state.copy()
    obs, r, term, trunc, info = env.step(env.action_space.high)
    assert term and info["numerical_fault"] and np.isfinite(r) and np.all(np.isfinite(obs))
    assert np.array_equal(env.unwrapped.state, q0) and np.array_equal(obs, obs0)
    assert (env.unwrapped.step_kernel() is not None) == compiled


@pytest.mark.parametrize("env_id", ["Unicycle-v0", "CarLike-v0", "SpaceRobotDynamic-v0"])
def test_human_render_mode_under_the_dummy_video_driver(env_id, monkeypatch):
    """render_mode="human" opens a pygame window (headless: SDL's dummy driver), redraws it on
    reset and every step, returns None from render(), and shows exactly the frame that
    render_mode="rgb_array" returns for the same episode; close() closes the display."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    pygame = pytest.importorskip("pygame")
    human = gym.make(env_id, render_mode="human")
    array = gym.make(env_id, render_mode="rgb_array")
    human.reset(seed=2)
    array.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(3):
        a = rng.uniform(human.action_space.low, human.action_space.high).astype(np.float32)
        human.step(a)
        array.step(a)
        assert human.render() is None
        shown = np.transpose(pygame.surfarray.array3d(pygame.display.get_surface()), (1, 0, 2))
        assert np.array_equal(shown, array.render())
    assert pygame.display.get_init()
    human.close()
    assert not pygame.display.get_init()
    array.close()
