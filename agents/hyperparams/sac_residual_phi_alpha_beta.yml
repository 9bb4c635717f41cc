# SAC, the recipe of the shipped residual agent on its hard profile (agents/retired/sac_residual_phi_alpha_beta.zip,
# the 175k-step checkpoint of this configuration with --seed 25, chosen on validation draws by
# python -m inversion_gym.agents.selection): derivatives uncertain by +-30 %, realistic actuators, random
# (phi, alpha, beta) maneuvers with |phi*| <= 180 deg and lambda_c in [1, 1.5] (rolls the weakest
# aircraft can follow), agent at 50 Hz over the 200 Hz inversion, the model mismatch in the
# observation, residual authority 5 deg per surface engaged by the mismatch (gate 1 to 5 deg/s^2:
# never on the nominal aircraft), total command clipped to the limits, reward error scale 0.1 deg.
# The actor is behaviour-cloned from agents.IncrementalExpert first (pretrain), then SAC fine-tunes it
# with an ExpertAnchor of 4 steps per rollout and a low learning rate.
#   python train.py --algo sac --env InversionGym/PhiAlphaBeta-v0 --seed 25 --conf-file agents/hyperparams/sac_residual_phi_alpha_beta.yml
InversionGym/PhiAlphaBeta-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  learning_rate: 0.00003
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 4
  ent_coef: 0.001
  residual: true
  warmup_steps: 20000
  initial_log_std: -3.0
  pretrain: {expert: incremental, samples: 200000, epochs: 30, anchor_steps: 4, anchor_learning_rate: 0.00003}
  policy_kwargs:
    net_arch: [128, 128]
  env_kwargs:
    uncertainty: uniform
    spread: 0.3
    actuators: realistic
    envelope: {phi: [-180, 180], lambda_c: [1, 1.5]}
    action_repeat: 4
    clip_command: true
    observe_mismatch: true
    residual_scale_deg: [5, 5, 5]
    residual_gate_deg_s2: [1.0, 5.0]
    reward_error_scale_deg: 0.1
    residual_penalty: 0.01
