# PPO with the mif-wlstm forecast module in the observation (see ppo_forecast.yaml).
# The filter and the forecasts use one goal sample per intention (goal_slots 1,
# filter_goal_slots 1; the predictor's default is 10/3, and was 10/10 when this setup was
# trained): the forecast caches of all 13 days then build in well under an hour on 2 cores
# (`crowdnav-mif cache build ppo_mif_wlstm`, figures in docs/agents.md) instead of hours. The cost in
# filter accuracy is measured in docs/mif.md ("Plain vs deduplicated accuracy": IEA and mean
# AOE/FOE within seed noise of the plain computation or better).
base: ppo_forecast.yaml
name: ppo_mif_wlstm
env:
  observation:
    predictor: mif-wlstm
    predictor_config:
      goal_slots: 1
      filter_goal_slots: 1
