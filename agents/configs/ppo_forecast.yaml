# Shared base of the setups with a forecast module (otherwise as ppo_none.yaml).
# Per pedestrian slot the policy sees the env's top-3 intention trajectories at 0.5, 1, 1.5,
# 2, 3 and 4 s (dense over the first 2 s) with their probabilities, and per trajectory the
# predicted closest approach (gap, time) if the robot keeps its velocity or heads to the
# goal (agents.obs_wrappers.ForecastFeatures); the 34-intention belief is dropped. The
# reduction happens agent-side, so the env's forecast caches (built for its default spec:
# top 3 intentions x 8 points) are reused unchanged.
# Reward: CrowdNav++'s prediction-aware term from the setup's own forecasts
# (envs.rewards.prediction_intrusion, weight = the collision penalty).
base: ppo_none.yaml
name: ppo_forecast
env:
  observation:
    predictor: cv
  rewards:
    prediction_intrusion: -20.0
forecast_subset:
  top_n: 3
  points: [0, 1, 2, 3, 5, 7]
forecast_features: true
drop_observations: [belief]
