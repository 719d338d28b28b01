# @package _global_
# A newcomer's first run: the small arena against easy fixed opponents (random and the easy
# behaviour tree), PPO tuned for small batches, about 25 minutes on 2 cores (scale short).
# Watch result/win_rate_random climb in tensorboard: measured on 2 cores, from 47% at minute 3 to
# about 75% by minute 10 (200k and 500k frames); against bt_easy it stays near 0 at this budget.
defaults:
  - override /env: small
  - override /league: easy
  - override /algo: fast
  - override /scale: short
experiment: quickstart
