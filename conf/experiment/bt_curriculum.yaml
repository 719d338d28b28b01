# @package _global_
# The fixed-BT curriculum: the learner trains against one BT level at a time, bt_easy, then bt_medium,
# then bt_hard, moving up when its win rate on separate evaluation matches passes the threshold
# (conf/league/bt_curriculum.yaml). Tensorboard: curriculum/level and curriculum/eval_win_rate.
defaults:
  - override /league: bt_curriculum
experiment: bt_curriculum
