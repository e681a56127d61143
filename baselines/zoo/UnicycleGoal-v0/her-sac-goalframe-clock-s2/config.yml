UnicycleGoal-v0:
  n_envs: 16
  n_timesteps: 150000
  policy: MultiInputPolicy
  learning_rate: 0.001
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 8000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: dict(net_arch=[64, 64], features_extractor_class=GoalFrameExtractor)
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: dict(goal_selection_strategy='future', n_sampled_goal=4)
  normalize: false
  env_wrapper:
  - baselines.sb3.wrappers.UnitActions
  - baselines.sb3.wrappers.GoalShapedReward:
      log_weight: 0.1
      log_scale: 0.02
      success_bonus: 0.1
  env_kwargs:
    clock: true
