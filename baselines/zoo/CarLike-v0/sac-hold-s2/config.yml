CarLike-v0:
  n_envs: 16
  n_timesteps: 800000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: dict(net_arch=[64, 64])
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
  - baselines.sb3.wrappers.UnitActions
  - baselines.sb3.wrappers.ShapedReward:
      log_weight: 0.1
      log_scale: 0.02
      success_bonus: 0.1
