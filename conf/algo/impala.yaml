# IMPALA-style asynchronous PPO (schema: league.train.config.AlgoConfig): the collector's workers
# go on playing with the last weights they received while the learner learns, and V-trace
# corrects the gap between the weights that acted and the learner's (speed/policy_lag in
# tensorboard). One pass per batch: with collection running alongside, the learner is the
# bottleneck, and a second pass over older data buys less than a fresh batch.
defaults:
  - ppo
  - _self_

mode: async
epochs: 1
vtrace_rho_clip: 1.0     # rho bar: clip of the importance weight in the TD target
vtrace_c_clip: 1.0       # c bar: clip in the trace
# lambda of the trace, c_t = lambda min(c bar, pi/mu); 1 is IMPALA's plain V-trace, whose lambda = 1
# returns over 5-minute matches the critic fitted poorly: 25 min of selfplay with two niced workers won
# 1% against bt_easy with 1, 63.5% with 0.95 (README, "Which mode learns fastest")
vtrace_lambda: 0.95
