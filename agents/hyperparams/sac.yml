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
# The hard profile of the shipped residual agent (agents/pretrained/sac_residual_phi_alpha_beta.zip,
# the 225k-step checkpoint of this configuration with --seed 12, chosen on validation draws by
# bench/select_checkpoint.py): derivatives uncertain by +-30 %, realistic actuators, random
# (phi, alpha, beta) maneuvers with lambda_c in [1, 2], agent at 50 Hz over the 200 Hz inversion,
# residual authority (10, 15, 10) deg added to the clipped inversion command and engaged by the model
# mismatch (gate 1 to 5 deg/s^2: never on the nominal aircraft), total command clipped to the limits,
# reward error scales (180, 10, 10) deg for (phi, alpha, beta).
InversionGym/PhiAlphaBeta-v0:
  n_timesteps: 250000
  policy: MlpPolicy
  n_envs: 8
  learning_rate: 0.0003
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 4
  residual: true
  warmup_steps: 10000
  initial_log_std: -2.0
  policy_kwargs:
    net_arch: [128, 128]
  env_kwargs:
    uncertainty: uniform
    spread: 0.3
    actuators: realistic
    envelope: {lambda_c: [1, 2]}
    action_repeat: 4
    clip_command: true
    clip_inversion: true
    residual_scale_deg: [10, 15, 10]
    residual_gate_deg_s2: [1.0, 5.0]
    reward_error_scale_deg: [180, 10, 10]
