# The control of the prediction-aware reward: no forecast in the observation (as ppo_none),
# but the reward's prediction_intrusion term reads the replay's true futures (the oracle).
# Against ppo_none it measures what the reward alone does; against ppo_oracle what the
# forecast in the observation adds.
base: ppo_none.yaml
name: ppo_oracle_reward
env:
  rewards:
    prediction_intrusion: -20.0
    prediction_source: oracle
