env:
  split: test
  density: 3
  observation:
    predictor: cv
    k_nearest: 10
