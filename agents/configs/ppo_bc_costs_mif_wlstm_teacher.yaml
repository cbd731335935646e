# ppo_bc_costs_mif_wlstm_privileged cloned from a privileged teacher: the planner that labels
# the states plans on the pedestrians' recorded future (the oracle's forecast, MPC + oracle),
# while the student sees only what ppo_bc_costs_mif_wlstm's actor sees (the MIF-WLSTM
# forecast and the planner's costs of it). DAgger rounds let the student drive and the
# teacher label what it visits. docs/agents.md, "A privileged teacher".
base: ppo_bc_costs_mif_wlstm_privileged.yaml
name: ppo_bc_costs_mif_wlstm_teacher
bc:
  expert: truth
