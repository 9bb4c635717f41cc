# SAC residual agent (sac_reconfigure_phi_alpha_beta.zip) for (phi, alpha, beta) on its default envelope,
# derivatives uncertain by +-30 %, realistic actuators, on top of the law that departs least under the
# benchmark's faults: anti_windup+governor+attitude+reconfigure, without the incremental correction (the
# 10 deg residual, engaged by the model mismatch, learns what the mismatch calls for). Otherwise the recipe
# of sac_incremental_hedged_phi_alpha_beta.yml: zero residual at the start, critic warm-up, SAC at a low
# learning rate, the nine benchmark conditions side by side, selected in the run on the validation draws.
#   python train.py --algo sac --env InversionGym/PhiAlphaBetaReconfigureResidual-v0 --seed 1 --conf-file agents/hyperparams/sac_reconfigure_phi_alpha_beta.yml
InversionGym/PhiAlphaBetaReconfigureResidual-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 9
  learning_rate: 3.0e-05
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  ent_coef: 0.001
  residual: true
  warmup_steps: 20000
  initial_log_std: -3.0
  policy_kwargs:
    net_arch: [128, 128]
  conditions: all
  select: {episodes: 20, every: 50000}
  env_kwargs:
    uncertainty: uniform
    spread: 0.3
    actuators: realistic
    action_repeat: 4
    clip_command: true
    observe_mismatch: true
    observe_command: true
    residual_gate_deg_s2: [1.0, 5.0]
    residual_penalty: 0.01
    residual_scale_deg: [10, 10, 10]
    saturation: anti_windup+governor+attitude+reconfigure
    reward_error_scale_deg: [2.0, 0.1, 0.1]
