# SAC fine-tuning of the DAgger student with the commanded maneuver observed (tried, not shipped; see
# docs/saturation.md). The expert is the pick of `python bench/distill_mpc.py --observe-command --out logs/distill3`:
#   python train.py --algo sac --env InversionGym/PhiAlphaBeta-v0 --conf-file bench/distill_finetune.yml --seed 31 \
#       --save-freq 25000 --eval-freq -1
InversionGym/PhiAlphaBeta-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  learning_rate: 0.00001
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 4
  ent_coef: 0.0001
  residual: true
  warmup_steps: 20000
  initial_log_std: -3.0
  pretrain: {expert: logs/distill3/student_5.zip, anchor_steps: 8, anchor_learning_rate: 0.00003}
  policy_kwargs:
    net_arch: [256, 256]
  env_kwargs:
    uncertainty: uniform
    spread: 0.3
    actuators: realistic
    saturation: anti_windup+governor
    action_repeat: 4
    clip_command: true
    clip_inversion: true
    observe_mismatch: true
    observe_command: true
    residual_scale_deg: [43.0, 60.0, 50.0]
    reward_error_scale_deg: [2.0, 0.1, 0.1]
    residual_penalty: 0.001
