# Residual learning on the planner reading the cv forecast (see ppo_residual_mif_wlstm.yaml).
base: ppo_cv.yaml
name: ppo_residual_cv
residual:
  scale: 0.5
ppo:
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0
