# @package _global_
# The fixed-BT curriculum: the learner trains against one BT level at a time, bt_easy, then bt_medium,
# then bt_hard, moving up a stage when its win rate on separate evaluation matches passes the threshold
# (conf/league/bt_curriculum.yaml). Tensorboard: curriculum/stage and curriculum/eval_win_rate.
# The learning ladder with easier first stages is conf/league/curriculum.yaml (quickstart uses it).
defaults:
  - override /league: bt_curriculum
experiment: bt_curriculum
