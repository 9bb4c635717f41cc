# SAC hyperparameters keyed by env id (rl_zoo3 style); "default" serves any other id.
# env_kwargs go to the env; residual: zero-initialise the actor's last layer (residual action mode);
# warmup_steps: hold the actor still while the critic learns (agents.residual.ActorWarmup).
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 4
  learning_rate: 0.0003
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  residual: true
  warmup_steps: 5000
  policy_kwargs:
    net_arch: [128, 128]
# The hard profile of the shipped residual agent: derivatives uncertain by +-30 %, realistic actuators,
# random (phi, alpha, beta) maneuvers, agent at 50 Hz over the 200 Hz inversion.
InversionGym/PhiAlphaBeta-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  learning_rate: 0.0003
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  residual: true
  warmup_steps: 10000
  policy_kwargs:
    net_arch: [256, 256]
  env_kwargs:
    uncertainty: uniform
    spread: 0.3
    actuators: realistic
    action_repeat: 4
    clip_command: true
    reward_error_scale_deg: 5.0
