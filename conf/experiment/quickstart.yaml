# @package _global_
# A newcomer's first run: the small arena, PPO tuned for small batches, about 20 minutes on 2 cores
# (scale short), climbing the learning ladder of conf/league/curriculum.yaml by itself: a still
# target close by and pinged first, then farther, then a slowed bt_easy, bt_easy, bt_medium, bt_hard.
# Watch curriculum/stage and curriculum/eval_win_rate in tensorboard.
defaults:
  - override /env: quickstart
  - override /league: curriculum
  - override /algo: fast
  - override /scale: short
experiment: quickstart
