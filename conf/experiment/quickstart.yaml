# @package _global_
# A newcomer's first run: the small arena against easy fixed opponents (random and the easy
# behaviour tree), PPO tuned for small batches, about 20 minutes on 2 cores (scale short).
# Watch result/win_rate_random climb in tensorboard: measured on 2 cores, from 47% at minute 3 to
# about 75% by minute 10 and 88% at the end, minute 20 (200k, 500k, 1M frames); against bt_easy it
# stays near 0 at this budget.
defaults:
  - override /env: small
  - override /league: easy
  - override /algo: fast
  - override /scale: short
experiment: quickstart
