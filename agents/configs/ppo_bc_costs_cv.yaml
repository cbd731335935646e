# PPO + cv warm-started by cloning the MPC planner (agents.bc), with the planner's predicted
# risk of its own 97 candidate velocities in the observation (planner_costs). Dense crowds:
# train with --density 10. docs/agents.md, "Dense crowds: cloning the planner".
base: ppo_cv.yaml
name: ppo_bc_costs_cv
planner_costs:
  n_headings: 24  # the planner's own candidate set (agents.planner.MPCPlanner defaults)
  speeds: [0.25, 0.5, 0.75, 1.0]
bc:
  episodes: 300
  dagger_rounds: 2
  dagger_episodes: 150
