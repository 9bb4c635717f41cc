# PPO hyperparameters keyed by env id (rl_zoo3 style); "default" serves any other id.
# log_std_init keeps the initial exploration small around the zero residual.
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  residual: true
  warmup_steps: 0
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.5
InversionGym/PhiAlphaBeta-v0:
  n_timesteps: 400000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  residual: true
  warmup_steps: 0
  policy_kwargs:
    net_arch: [256, 256]
    log_std_init: -1.5
  env_kwargs:
    uncertainty: uniform
    spread: 0.3
    actuators: realistic
    action_repeat: 4
    clip_command: true
    reward_error_scale_deg: 5.0
