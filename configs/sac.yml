# SAC hyperparameters in rl-zoo3's format, keyed by env ID (see configs/ppo.yml).
# The *Goal-v0 entries are HER settings (rl-zoo3 has no separate HER algorithm: HER is SAC
# with replay_buffer_class: HerReplayBuffer); `nonholonomic-envs train ... --algo her-sac`
# reads them from this file.

Unicycle-v0:
  # many native sub-envs, one gradient step per 4 transitions (train_freq 1 = one batched
  # step of all 16 sub-envs, then 4 updates). The earlier zoo model Unicycle-v0/sac (4
  # sub-envs, one update per transition, 60k steps) keeps its settings in its own config.yml.
  n_envs: 16
  n_timesteps: !!float 2.4e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        step_penalty: 0.05
        log_weight: 0.05

CarLike-v0:
  # the Unicycle-v0 settings (second session zoo run)
  n_envs: 4
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 400000
  batch_size: 128
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        step_penalty: 0.05
        log_weight: 0.05

SpaceRobot-v0:
  # the Unicycle-v0 settings (second session zoo run)
  n_envs: 4
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 400000
  batch_size: 128
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        step_penalty: 0.05
        log_weight: 0.05

UnicycleGoal-v0:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 400000
  batch_size: 128
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[64, 64])"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  normalize: false
  env_kwargs:
    out_of_bounds_penalty: 500.0
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions

CarLikeGoal-v0:
  n_envs: 1
  n_timesteps: !!float 3e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  policy_kwargs: "dict(net_arch=[256, 256])"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  normalize: false
  env_kwargs:
    out_of_bounds_penalty: 700.0
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions

SpaceRobotGoal-v0:
  n_envs: 1
  n_timesteps: !!float 3e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  policy_kwargs: "dict(net_arch=[256, 256])"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  normalize: false
  env_kwargs:
    out_of_bounds_penalty: 700.0
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
