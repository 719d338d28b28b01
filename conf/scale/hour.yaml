# @package _global_
# Training bounded by the wall clock, not by frames: 30 minutes (nsrl_vs_rl: 30 per arm, an hour of
# training in all, then about 5 minutes of measuring on 2 cores), measured with enough matches for
# 95% intervals of about +-10 points.
scale: hour
time_limit_minutes: 30.0
collector:
  total_frames: 1000000000  # never the limit: the clock is
logger:
  checkpoint_seconds: 120
paper:
  curve_points: 4
  eval_matches: 96
  coverage_matches: 16
