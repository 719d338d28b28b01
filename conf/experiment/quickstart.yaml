# @package _global_
# A newcomer's first run: the small arena against easy fixed opponents (random and the easy
# behaviour tree), PPO tuned for small batches, about 25 minutes on 2 cores (scale short).
# Watch result/win_rate_random, then result/win_rate_bt, climb in tensorboard.
defaults:
  - override /env: small
  - override /league: easy
  - override /algo: fast
  - override /scale: short
experiment: quickstart
