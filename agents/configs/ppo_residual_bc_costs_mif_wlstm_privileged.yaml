# Residual learning on MPC + mif-wlstm in dense crowds, with what the dense grid's learners
# have: the planner's costs of its 97 candidate velocities in the observation and a
# privileged critic (the same costs against the recorded future). The action is a velocity
# correction (up to 0.5 v_max) to the planner's, so the policy starts as the planner itself:
# cloning the planner it corrects gives the zero correction, and the "bc" entry serves to fit
# the critic on 300 planner episodes before PPO (residual + BC). docs/agents.md, "Residual
# on the planner, and a slower fine-tuning".
base: ppo_bc_costs_mif_wlstm_privileged.yaml
name: ppo_residual_bc_costs_mif_wlstm_privileged
residual:
  scale: 0.5
bc:
  dagger_rounds: 0
