# SAC residual agent (sac_incremental_reconfigure_phi_alpha_beta.zip) for (phi, alpha, beta) on its default
# envelope (phi* to +-360 deg, lambda_c 1 to 3: the benchmark's full envelope and, inside it, its
# within-authority one), derivatives uncertain by +-30 %, realistic actuators, on top of the law that departs
# least under the benchmark's faults (anti_windup+governor+attitude+reconfigure) with the incremental
# correction at every 5 ms sample while the law is within the surfaces' authority (incremental_deg,
# incremental_hold): of the bases measured on the validation draws, the one nearest each cell's best
# non-learned controller on both envelopes. The actor's last layer starts at zero (the base exactly), is
# anchored to the zero residual (2 behaviour-cloning steps a rollout), the critic learns during a 100k-step
# warm-up, then SAC at a low learning rate; the residual (5 deg) is engaged by the model mismatch (gate 1 to 5 deg/s^2);
# the agent sees the mismatch and the commanded maneuver. Trained across the benchmark's nine conditions side
# by side; selected in the run on the benchmark's validation draws (selected_model.zip, selection.json).
#   python train.py --algo sac --env InversionGym/PhiAlphaBetaIncrementalReconfigureResidual-v0 --seed 1 --conf-file agents/hyperparams/sac_incremental_reconfigure_phi_alpha_beta.yml
InversionGym/PhiAlphaBetaIncrementalReconfigureResidual-v0:
  n_timesteps: 600000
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
  warmup_steps: 100000
  initial_log_std: -3.0
  policy_kwargs:
    net_arch: [128, 128]
  conditions: all
  select: {episodes: 20, every: 50000}
  pretrain: {expert: inversion, samples: 9000, epochs: 1, anchor_steps: 2, anchor_learning_rate: 3.0e-05}
  env_kwargs:
    task: phi_alpha_beta
    uncertainty: uniform
    spread: 0.3
    actuators: realistic
    action_repeat: 4
    clip_command: true
    observe_mismatch: true
    observe_command: true
    incremental_deg: [20, 20, 20]
    residual_scale_deg: [5, 5, 5]
    residual_gate_deg_s2: [1.0, 5.0]
    residual_penalty: 0.01
    incremental_hold: true
    saturation: anti_windup+governor+attitude+reconfigure
    reward_error_scale_deg: [2.0, 0.1, 0.1]
