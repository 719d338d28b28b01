# @package _global_
# A newcomer's first run: the small arena, PPO tuned for small batches, about 20 minutes on 2 cores
# (scale short), climbing the learning ladder of conf/league/curriculum.yaml by itself: a still
# target close by and pinged first, then farther, then a slowed bt_easy, bt_easy, bt_medium, bt_hard.
# Collected asynchronously (one worker of 32 lanes plays while the learner learns, V-trace corrects
# for the lag): on 2 cores it learns faster in wall-clock than sync (README, "Sync or async?"); add
# algo.mode=sync collector=sync for the synchronous setup. Watch curriculum/stage and
# curriculum/eval_win_rate in tensorboard.
defaults:
  - override /env: quickstart
  - override /league: curriculum
  - override /algo: fast
  - override /collector: async
  - override /scale: short
experiment: quickstart
algo:
  mode: async
  vtrace_lambda: 1.0  # plain V-trace, as this setup was measured (README); the default is 0.95
