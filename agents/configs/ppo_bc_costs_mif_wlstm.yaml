# PPO + mif-wlstm warm-started by cloning the MPC planner that reads the same forecast
# (agents.bc), with the planner's predicted risk of its own 97 candidate velocities in the
# observation (planner_costs): ppo_bc_costs_cv with the predictor at its default config.
# Dense crowds: train with --density 10. docs/agents.md, "Dense crowds: cloning the planner".
base: ppo_bc_costs_cv.yaml
name: ppo_bc_costs_mif_wlstm
env:
  observation:
    predictor: mif-wlstm
