# PPO hyperparameters in rl-zoo3's format, keyed by env ID. Used by
#   python -m baselines.cli train ENV_ID --algo ppo
#   python -m rl_zoo3.train --algo ppo --env ENV_ID --gym-packages nonholonomic_envs --conf-file configs/ppo.yml
# env_wrapper: UnitActions = policy acts in [-1, 1] (mapped to [-u_max, u_max]);
# ShapedReward(step_penalty) = a constant cost per step until success (training only, see
# baselines/sb3/wrappers.py): it keeps paying for precision where the quadratic cost is flat.

Unicycle-v0:
  # large-batch PPO through the native vector env: 256 sub-envs x 64 steps = 16384
  # transitions per update, 4 minibatches of 4096, 5 epochs. The earlier zoo model
  # Unicycle-v0/ppo (8 sub-envs, n_steps 512) keeps its settings in its own config.yml.
  n_envs: 256
  n_timesteps: !!float 5e6
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
  normalize: false
  # the leaderboard's task: inside the tolerance at the horizon, so training episodes run
  # to the time limit and every step inside the tolerance pays (docs/training.md)
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        success_bonus: 0.1
  vec_env_wrapper:
    - baselines.sb3.curriculum.VecStartCurriculum:
        stages: [[0.1, 0.1], [0.25, 0.25], [0.5, 0.5], [1.0, 1.0]]
        promote_at: 0.8
        window: 1024

ChainedForm-v0:
  # the Unicycle-v0 recipe
  n_envs: 256
  n_timesteps: !!float 1e7
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        success_bonus: 0.1
  vec_env_wrapper:
    - baselines.sb3.curriculum.VecStartCurriculum:
        stages: [[0.1, 0.1], [0.25, 0.25], [0.5, 0.5], [1.0, 1.0]]
        promote_at: 0.8
        window: 1024

PPR-v0:
  # the Unicycle-v0 recipe (200-step episodes)
  n_envs: 256
  n_timesteps: !!float 1e7
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        success_bonus: 0.1
  vec_env_wrapper:
    - baselines.sb3.curriculum.VecStartCurriculum:
        stages: [[0.1, 0.1], [0.25, 0.25], [0.5, 0.5], [1.0, 1.0]]
        promote_at: 0.8
        window: 1024

UnicycleDynamic-v0:
  # the Unicycle-v0 recipe (second-order plant: starts at rest)
  n_envs: 256
  n_timesteps: !!float 1e7
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        success_bonus: 0.1
  vec_env_wrapper:
    - baselines.sb3.curriculum.VecStartCurriculum:
        stages: [[0.1, 0.1], [0.25, 0.25], [0.5, 0.5], [1.0, 1.0]]
        promote_at: 0.8
        window: 1024

CarLike-v0:
  # the Unicycle-v0 recipe, gamma 0.99 for the 600-step horizon
  n_envs: 256
  n_timesteps: !!float 2e7
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        success_bonus: 0.1
  vec_env_wrapper:
    - baselines.sb3.curriculum.VecStartCurriculum:
        stages: [[0.1, 0.1], [0.25, 0.25], [0.5, 0.5], [1.0, 1.0]]
        promote_at: 0.8
        window: 1024

# not yet retrained with the large-batch recipe
SpaceRobot-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
  normalize: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        step_penalty: 0.05
