# TD3 hyperparameters in rl-zoo3's format, keyed by env ID (see configs/ppo.yml).

Unicycle-v0:
  n_envs: 1
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  noise_type: 'normal'
  noise_std: 0.2
  policy_kwargs: "dict(net_arch=[128, 128])"
  normalize: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        step_penalty: 0.05
