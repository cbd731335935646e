env:
  split: test
  density: 3
  observation:
    predictor: mif-wlstm
    k_nearest: 10
    predictor_config: {goal_slots: 1, filter_goal_slots: 1}
