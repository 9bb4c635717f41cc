# SAC residual agent for the (p, alpha, beta) task on its default envelope (p -150 to 150 deg/s, alpha 0 to
# 15 deg, beta -3 to 3 deg, lambda_c 1.5 to 3), derivatives uncertain by +-30 %, realistic actuators, on top
# of the law with the prioritized allocation (inversion_gym.saturation: an aileron beyond its limit is set to
# it and the rudder re-solved from the yaw row). The recipe of the (phi, alpha, beta) agent: behaviour
# cloning from agents.IncrementalExpert, then SAC with an ExpertAnchor and a low learning rate; residual
# engaged by the model mismatch. Shipped: seed 71, the 50k checkpoint, chosen on 100 validation draws.
#   python train.py --algo sac --env InversionGym/PAlphaBeta-v0 --seed 71 --conf-file agents/hyperparams/sac_residual_p_alpha_beta.yml --save-freq 25000
InversionGym/PAlphaBeta-v0:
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
    saturation: allocation
    action_repeat: 4
    clip_command: true
    observe_mismatch: true
    residual_scale_deg: [5, 5, 5]
    residual_gate_deg_s2: [1.0, 5.0]
    reward_error_scale_deg: 0.1
    residual_penalty: 0.01
