# Residual learning on the planner reading the oracle forecast (the replay's true futures):
# the ceiling of the residual setups (see ppo_residual_mif_wlstm.yaml).
base: ppo_oracle.yaml
name: ppo_residual_oracle
residual:
  scale: 0.5
ppo:
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0
