# PPO + oracle warm-started by cloning the MPC planner that reads the true future, with that
# planner's risk of its 97 candidate velocities in the observation (planner_costs):
# ppo_bc_costs_cv with the oracle's forecast. Against ppo_bc_costs_none it measures what the
# learner takes from (perfect) foresight. docs/agents.md, "Dense crowds: cloning the planner".
base: ppo_bc_costs_cv.yaml
name: ppo_bc_costs_oracle
env:
  observation:
    predictor: oracle
