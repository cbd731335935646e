# PPO without a forecast module: the robot sees its own state and the K nearest pedestrians.
# Every other setup names this file as its base and changes the predictor (and what follows
# from it). Density is a parameter: `crowdnav-mif train ppo_none --set env.density=3 --seed 1`.
name: ppo_none
env_id: CrowdNavForum-v0
env:
  split: train
  density: 1
  action_type: holonomic
  observation:
    predictor: none
# EvalCallback: fixed held-out episode seeds of the train split (model selection never sees
# the benchmark's test pedestrians)
eval_env:
  split: train
# observations and actions in the robot-centred goal-aligned frame (agents.obs_wrappers.GoalFrame)
goal_frame: true
# robot-query attention over the masked pedestrian slots (agents.features.EgoAttentionExtractor)
features:
  type: attention
  kwargs: {hidden: 64, heads: 4}
seed: 0
# 16 envs x 128 steps per rollout, 5 epochs of minibatches of 512: the layout that trains
# fastest on 2 cores (scripts/bench/bench_train.py, docs/agents.md "Training throughput")
# The learning rate decays linearly to 0 over the run (total_timesteps): with a constant
# rate the held-out curves of the first 1M-step runs swung 5-10 points and the last
# checkpoints scored below the best ones (docs/agents.md)
ppo:
  policy: MultiInputPolicy
  learning_rate: 3.0e-4
  lr_schedule: linear
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [128, 128]
train:
  total_timesteps: 2000000
  n_envs: 16
  vec_env: dummy
  checkpoint_freq: 100000
  eval_freq: 100000
  n_eval_episodes: 100
