# Collection for synchronous PPO (algo=ppo collector=sync; schema: league.train.config.CollectorConfig):
# two workers of 16 lanes, one per core, play while the learner waits, then wait while it learns.
# Their batch of 2 x 16 x 128 frames is an async worker's 32 x 128.
defaults:
  - default
  - _self_

lanes: 16
worker_nice: 0            # the learner does not run alongside them
