# The gated composite on the (phi, alpha, beta) tasks (agents.gated): the shipped agent
# sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta until the aileron or the rudder is seen
# stuck, then a DAgger student of the offset-free MPC trained on the stuck-aileron and stuck-rudder
# conditions over the task's default envelope, on the agent's base with a residual reaching every surface.
# Five DAgger iterations of 40 draws each; each iteration's composite flies 20 validation draws of the two
# stuck conditions on both envelopes, and the lowest mean episode RMS is selected_model.zip. About 10
# minutes on two cores; the shipped zip is seed 1's, of seeds 0 and 1 the lower on those draws
# (docs/specialists.md):
#   python train.py --algo gated --env InversionGym/PhiAlphaBeta-v0 --seed 1 --conf-file agents/hyperparams/gated_sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta.yml
InversionGym/PhiAlphaBeta-v0:
  base_agent: sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta
  conditions: [stuck_aileron, stuck_rudder]
  iterations: 5
  episodes: 40
  validation_episodes: 4
  net_arch: [256, 256]
  epochs: 40
  learning_rate: 1.0e-03
  workers: 2
  monitor: {surfaces: [aileron, rudder], agent_steps: 8, command_motion: 0.1, at_limit: 0.999}
  selection_tasks: [phi_alpha_beta, phi_alpha_beta_authority]
  selection_episodes: 20
