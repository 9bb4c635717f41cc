# SAC residual agent for full rolls (agents/retired/sac_residual_phi_alpha_beta_fullroll.zip): random
# (phi, alpha, beta) maneuvers with |phi*| up to 360 deg and lambda_c 1 to 2, derivatives uncertain by
# +-30 %, realistic actuators, on top of the saturation-aware law with the anti-windup and the reference
# governor (of the laws, the one that departs least on this profile), trained under moderate Dryden
# turbulence with the typical sensor set (the suite sets its own disturbances). The recipe of the
# narrowed-profile agent: behaviour cloning from agents.IncrementalExpert, then SAC with an ExpertAnchor at
# a low learning rate; the roll error is rewarded up to 2 deg (rolls lag where the ailerons saturate).
#   python train.py --algo sac --env InversionGym/PhiAlphaBeta-v0 --seed 81 --conf-file agents/hyperparams/sac_residual_phi_alpha_beta_fullroll.yml --save-freq 25000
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
    envelope: {lambda_c: [1, 2]}
    saturation: anti_windup+governor
    turbulence: moderate
    sensor_noise: typical
    action_repeat: 4
    clip_command: true
    observe_mismatch: true
    residual_scale_deg: [5, 5, 5]
    residual_gate_deg_s2: [1.0, 5.0]
    reward_error_scale_deg: [2.0, 0.1, 0.1]
    residual_penalty: 0.01
