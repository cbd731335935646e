# PPO with the mif-wlstm forecast module in the observation (see ppo_forecast.yaml), at the
# predictor's default config (the tuned algorithm: 3 forecast goal samples for the top
# intention and 1 for the others, 1 in the filter, float32 recurrences, window 5; docs/mif.md
# "Fewer LSTM rows per point"), whose forecast caches of all 13 days took 19 min on 2 AVX2
# cores (`crowdnav-mif cache build --predictor mif-wlstm`, the same caches).
# The shipped policies/ppo_mif_wlstm-d3.zip was trained before that with one goal sample per
# intention (goal_slots 1, filter_goal_slots 1: the ablation it records in
# its metadata, and the config it is evaluated with).
base: ppo_forecast.yaml
name: ppo_mif_wlstm
env:
  observation:
    predictor: mif-wlstm
