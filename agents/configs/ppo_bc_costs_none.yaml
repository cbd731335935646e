# The no-forecast control of the ppo_bc_costs_* setups: PPO + none warm-started by cloning
# the MPC planner with no forecast (pedestrians held in place over its look-ahead), with that
# planner's risk of its 97 candidate velocities in the observation (planner_costs). The same
# policy, budget and cloning as ppo_bc_costs_cv / _mif_wlstm / _oracle; only the forecast
# differs, so the rows measure what the learner takes from foresight.
# Dense crowds: train with --density 10. docs/agents.md, "Dense crowds: cloning the planner".
base: ppo_none.yaml
name: ppo_bc_costs_none
planner_costs:
  n_headings: 24  # the planner's own candidate set (agents.planner.MPCPlanner defaults)
  speeds: [0.25, 0.5, 0.75, 1.0]
bc:
  episodes: 300
  dagger_rounds: 2
  dagger_episodes: 150
