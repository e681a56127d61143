UnicycleGoal-v0:
  n_envs: 4
  n_timesteps: 600000
  policy: MultiInputPolicy
  learning_rate: 0.001
  buffer_size: 400000
  batch_size: 128
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: dict(net_arch=[64, 64])
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: dict(goal_selection_strategy='future', n_sampled_goal=4)
  normalize: false
  env_kwargs:
    out_of_bounds_penalty: 500.0
  env_wrapper:
  - baselines.sb3.wrappers.UnitActions
