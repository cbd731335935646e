# rl-zoo3 hyperparameters for the forum env: the PPO settings of agents/configs/ppo_none.yaml
# (rollout layout, epochs, linearly decaying learning rate) on SB3's own MultiInputPolicy,
# without the project's attention extractor and goal-aligned frame. Use with:
#   python -m rl_zoo3.train --algo ppo --env CrowdNavForum-v0 --gym-packages crowdnav_mif \
#     --conf-file agents/configs/rl_zoo3/ppo.yml \
#     --env-kwargs "config:{'density': 3, 'observation': {'predictor': 'cv'}}"
# (pip install -c constraints.txt rl-zoo3). Evaluation on the held-out pedestrians goes through
# `crowdnav-mif evaluate`, which needs the project's own model metadata: rl-zoo3 runs are for
# hyperparameter search and comparison, the project's `crowdnav-mif train` ships policies.
CrowdNavForum-v0:
  policy: 'MultiInputPolicy'
  n_envs: 16
  n_timesteps: !!float 2e5  # a tryout; the project's table runs train 2M steps
  learning_rate: lin_3e-4
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128])"

CrowdNavForumSynthetic-v0:
  policy: 'MultiInputPolicy'
  n_envs: 16
  n_timesteps: !!float 2e5  # a tryout; the project's table runs train 2M steps
  learning_rate: lin_3e-4
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128])"
