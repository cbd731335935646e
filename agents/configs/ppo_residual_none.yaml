# Residual learning on the planner with no forecast (the planner holds every pedestrian in
# place, as `mpc + none`): against ppo_residual_oracle and ppo_residual_mif_wlstm it
# measures what the forecast is worth to the residual policy (see ppo_residual_mif_wlstm.yaml).
base: ppo_none.yaml
name: ppo_residual_none
residual:
  scale: 0.5
ppo:
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0
