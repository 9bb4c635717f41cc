# The short variant of sac_filtered_compensated_incremental_allocation_sequence.yml: the same recipe for 60k steps (the critic's warm-up
# 15k, a candidate every 15k steps on 10 validation draws a cell), to see its learning curve
# (selection.png in the run's folder) within 15 minutes on two cores. Every other entry is the
# full recipe's (a test checks it).
#   python train.py --algo sac --env InversionGym/SequenceFilteredCompensatedIncrementalAllocationResidual-v0 --seed 1 --conf-file agents/hyperparams/sac_filtered_compensated_incremental_allocation_sequence_short.yml
InversionGym/SequenceFilteredCompensatedIncrementalAllocationResidual-v0:
  n_timesteps: 60000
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
  warmup_steps: 15000
  initial_log_std: -3.0
  policy_kwargs:
    net_arch: [128, 128]
  conditions: all
  select: {episodes: 10, every: 15000}
  pretrain: {expert: inversion, samples: 9000, epochs: 1, anchor_steps: 2, anchor_learning_rate: 3.0e-05}
  env_kwargs:
    sequence: random
    duration: 12.0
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
    saturation: anti_windup+allocation
    reward_error_scale_deg: [0.5, 0.1, 0.1]
    lag_compensation: 0.6
    attitude_filter_s: 2.0
