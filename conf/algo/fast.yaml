# PPO tuned for small, quick runs (quickstart, the learning test): small batches, more epochs,
# a higher constant learning rate (schema: league.train.config.AlgoConfig).
defaults:
  - ppo
  - _self_

epochs: 4
minibatch_size: 512
lr: 1.0e-3
lr_schedule: constant
