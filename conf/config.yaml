# Root hydra config. The experiment groups (sensor, exploration, estimator, experiment) join
# this file as they are built; today it selects the object database.
defaults:
  - db: paper45
  - _self_

seed: 0
