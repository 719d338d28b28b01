# One collector worker of 32 lanes, not niced (schema: league.train.config.CollectorConfig): it plays
# on one core while the learner learns on the other. Quickstart collects so: its 4 epochs make the
# learner the limit, and a second worker collected 761 frames/s there against one's 895 (README,
# "Scaling out"). The default (conf/collector/default.yaml) adds a second, niced worker.
defaults:
  - default
  - _self_

workers: 1
worker_nice: 0
