# SAC residual agent (sac_compensated_allocation_sequence.zip) for random maneuver sequences (12 s, the task
# switched at random among (phi, alpha, beta), (phi, theta, beta) and (p, alpha, beta), bumpless), derivatives
# uncertain by +-30 %, realistic actuators, on the non-learned row of the fewest departures on the sequence
# cells' validation draws: the anti-windup with the prioritized allocation and the actuators' lag compensation
# (compensated+anti_windup+allocation). Trained on every benchmark condition side by side (conditions: all).
# The actor is first anchored to the zero residual
# (the base exactly), the critic learns during the warm-up, then SAC fine-tunes at a low learning rate; the
# residual is engaged by the model mismatch (gate 1 to 5 deg/s^2). Selected in the run on the benchmark's
# validation draws of the sequence cells.
#   python train.py --algo sac --env InversionGym/SequenceCompensatedAllocationResidual-v0 --seed 1 --conf-file agents/hyperparams/sac_compensated_allocation_sequence.yml
InversionGym/SequenceCompensatedAllocationResidual-v0:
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
  warmup_steps: 100000
  initial_log_std: -3.0
  policy_kwargs:
    net_arch: [128, 128]
  conditions: all
  select: {episodes: 20, every: 50000}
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
    residual_scale_deg: [5, 5, 5]
    residual_gate_deg_s2: [1.0, 5.0]
    residual_penalty: 0.01
    saturation: anti_windup+allocation
    reward_error_scale_deg: [0.5, 0.1, 0.1]
    lag_compensation: 0.6
