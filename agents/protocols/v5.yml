# The benchmark's protocol, version 5 (inversion_gym.agents.benchmark reads it; change nothing here without a
# new version: a result names the version and the digest of this file's content). Version 4's cells, draws,
# rows, ceiling and scoring, with the nominal scenario flown ten times under each cell's condition instead of
# once: on the nominal aircraft with the turbulence and sensor noise of each of the cell's first ten draws,
# its error the RMS pooled over the ten flights (draws.nominal_draws). One flight's error under noise varies
# by draw (0.97 to 1.36 times the base's over twenty draws for one agent under a weakened elevator), so that
# one flight could not tell an agent's nominal error from its base's within 5 %. The ceiling's nominal
# scenario stays one flight: the goal does not score it.
version: v5
# Every cell: every derivative scaled by an independent factor in [0.7, 1.3], realistic actuators.
common: {uncertainty: uniform, spread: 0.3, actuators: realistic}
# The tasks: the env settings that make each (the draws of its default envelope, or the one given).
tasks:
  phi_alpha_beta: {task: phi_alpha_beta}
  phi_alpha_beta_authority: {task: phi_alpha_beta, envelope: {phi: [-180, 180], lambda_c: [1, 1.5]}}
  phi_theta_beta: {task: phi_theta_beta}
  p_alpha_beta: {task: p_alpha_beta}
  sequence: {sequence: random, duration: 12.0}
# The conditions: each a cell per task. A fault strikes under the real condition.
conditions:
  clean: {}
  real: {env: {turbulence: moderate, sensor_noise: typical}}
  severe: {env: {turbulence: severe, sensor_noise: typical}}
  stuck_aileron: {env: {turbulence: moderate, sensor_noise: typical}, fault: "stuck:aileron:2"}
  stuck_rudder: {env: {turbulence: moderate, sensor_noise: typical}, fault: "stuck:rudder:2:0.05"}
  weakened_aileron: {env: {turbulence: moderate, sensor_noise: typical}, fault: "loss_of_effectiveness:aileron:1:0.5"}
  weakened_elevator: {env: {turbulence: moderate, sensor_noise: typical}, fault: "loss_of_effectiveness:elevator:1:0.3"}
  floating_rudder: {env: {turbulence: moderate, sensor_noise: typical}, fault: "floating:rudder:2"}
  floating_elevator: {env: {turbulence: moderate, sensor_noise: typical}, fault: "floating:elevator:2"}
# The draws of a cell: draw i is seed + i; the test draws report, the validation draws select.
# nominal_draws: the nominal scenario's flights a row makes, one on each of the cell's first draws' turbulence
# and noise (at most the draws flown).
draws: {episodes: 100, test_seed: 1000000, validation_seed: 950000, quick_episodes: 10, nominal_draws: 10}
# The non-learned rows on every cell (method names as evaluate.py suite gives them).
non_learned:
  - inversion
  - allocation
  - anti_windup+allocation
  - anti_windup+governor
  - anti_windup+governor+attitude+reconfigure
  - incremental
  - incremental+anti_windup+governor
  - incremental+anti_windup+allocation
  - compensated+anti_windup+allocation
  - compensated+anti_windup+governor
  - compensated+anti_windup+governor+attitude+reconfigure
  - compensated+incremental
  - compensated+incremental+anti_windup+governor
  - compensated+incremental+anti_windup+allocation
  - filtered+inversion
  - filtered+allocation
  - filtered+anti_windup+allocation
  - filtered+anti_windup+governor
  - filtered+anti_windup+governor+attitude+reconfigure
  - filtered+incremental
  - filtered+incremental+anti_windup+governor
  - filtered+incremental+anti_windup+allocation
  - filtered+compensated+anti_windup+allocation
  - filtered+compensated+anti_windup+governor
  - filtered+compensated+anti_windup+governor+attitude+reconfigure
  - filtered+compensated+incremental
  - filtered+compensated+incremental+anti_windup+governor
  - filtered+compensated+incremental+anti_windup+allocation
  - held+incremental+anti_windup+governor
  - held+incremental+anti_windup+allocation
  - held+incremental+anti_windup+governor+attitude+reconfigure
  - compensated+held+incremental+anti_windup+governor
  - compensated+held+incremental+anti_windup+allocation
  - compensated+held+incremental+anti_windup+governor+attitude+reconfigure
  - filtered+held+incremental+anti_windup+governor
  - filtered+held+incremental+anti_windup+allocation
  - filtered+held+incremental+anti_windup+governor+attitude+reconfigure
  - filtered+compensated+held+incremental+anti_windup+governor
  - filtered+compensated+held+incremental+anti_windup+allocation
  - filtered+compensated+held+incremental+anti_windup+governor+attitude+reconfigure
# The accuracy ceiling: the offset-free MPC on the design model (agents.mpc), on these tasks' cells. It plans
# from the true state (measured: false): under sensor noise it knows more than the law, so that it bounds
# what the design model and the maneuver ahead allow. About 25 ms an agent step: its 1,800 draws of 8 s take
# about 5 core-hours.
ceiling: {name: offset_free_mpc, measured: false, tasks: [phi_alpha_beta, phi_alpha_beta_authority]}
# The normalised score of a draw against a reference method on the same draw (lower is better, 1 is the
# reference): a departure scores cap; a completed flight scores its episode RMS over the reference's,
# at most cap, and at most 1 where the reference departed.
scoring: {reference: inversion, cap: 10.0, floor_deg: 1.0e-6}
