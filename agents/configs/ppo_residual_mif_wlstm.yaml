# Residual learning on the forecast-driven planner (agents.residual.ResidualPlanner): the
# action is a velocity correction (up to 0.5 v_max) added to the MPC planner's velocity,
# the planner reading the mif-wlstm forecast of the observation. The Gaussian policy starts
# narrow (log std -1) so early exploration stays near the planner.
base: ppo_mif_wlstm.yaml
name: ppo_residual_mif_wlstm
residual:
  scale: 0.5
ppo:
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0
