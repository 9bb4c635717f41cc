# SAC residual agent for random maneuver sequences (InversionGym/Sequence-v0: 12 s, the task switched at
# random among (phi, alpha, beta), (phi, theta, beta) and (p, alpha, beta), bumpless), derivatives uncertain
# by +-30 %, realistic actuators, on top of the saturation-aware law with the anti-windup and the prioritized
# allocation (the sequences' best non-learned controller on the benchmark), trained under moderate Dryden
# turbulence with the typical sensor set. The actor's last layer starts at zero (the law exactly), the critic
# learns during the warm-up, then SAC fine-tunes at a low learning rate; the residual is engaged by the
# model mismatch (gate 1 to 5 deg/s^2).
#   python train.py --algo sac --env InversionGym/Sequence-v0 --seed 1 --conf-file agents/hyperparams/sac_on_anti_windup_allocation_sequence.yml --save-freq 25000
InversionGym/Sequence-v0:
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
  policy_kwargs:
    net_arch: [128, 128]
  env_kwargs:
    uncertainty: uniform
    spread: 0.3
    actuators: realistic
    saturation: anti_windup+allocation
    turbulence: moderate
    sensor_noise: typical
    action_repeat: 4
    clip_command: true
    observe_mismatch: true
    residual_scale_deg: [5, 5, 5]
    residual_gate_deg_s2: [1.0, 5.0]
    reward_error_scale_deg: [0.5, 0.1, 0.1]
    residual_penalty: 0.01
