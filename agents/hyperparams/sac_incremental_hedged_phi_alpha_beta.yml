# SAC residual agent (sac_incremental_hedged_phi_alpha_beta.zip) for (phi, alpha, beta) on its default envelope (phi* to +-360 deg, lambda_c 1 to 3; the benchmark's full envelope and, inside it, its within-authority envelope), derivatives uncertain by +-30 %, realistic
# actuators, on top of incremental+anti_windup+governor: the anti-windup and the reference governor with the incremental correction (the best non-learned controller on both (phi, alpha, beta) envelopes of the benchmark), flown at every 5 ms sample below the agent's 20 ms steps
# (incremental_deg). The actor's last layer starts at zero (the base exactly); the critic learns during the
# warm-up, then SAC fine-tunes at a low learning rate. The residual (5 deg) is engaged by the model mismatch
# (gate 1 to 5 deg/s^2); the agent sees the mismatch and the commanded maneuver. Trained across the
# benchmark's nine conditions side by side (clean, real, severe, six faults: one env each). Selected in the
# run on the benchmark's validation draws (20 a cell): selected_model.zip and selection.json (agents.validation).
#   python train.py --algo sac --env InversionGym/PhiAlphaBetaIncrementalHedgedResidual-v0 --seed 1 --conf-file agents/hyperparams/sac_incremental_hedged_phi_alpha_beta.yml
# The learning curve in minutes: the same with -n 30000 --hyperparams "select:{episodes: 5, every: 10000}"
InversionGym/PhiAlphaBetaIncrementalHedgedResidual-v0:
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
    incremental_deg: [20, 20, 20]
    residual_scale_deg: [5, 5, 5]
    residual_gate_deg_s2: [1.0, 5.0]
    residual_penalty: 0.01
    saturation: anti_windup+governor
    reward_error_scale_deg: [2.0, 0.1, 0.1]
