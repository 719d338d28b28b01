# Collection for algo.mode=async (schema: league.train.config.CollectorConfig): one worker of 32
# lanes plays on one core while the learner learns on the other. Its batch of 32 x 128 frames is
# sync's 2 workers x 16 lanes x 128; a second worker would leave the learner behind (README, "Speed").
defaults:
  - default
  - _self_

workers: 1
lanes: 32
