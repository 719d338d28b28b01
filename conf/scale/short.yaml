# @package _global_
# About 25 minutes on 2 cores with the default network: a million frames.
scale: short
collector:
  total_frames: 1000000
logger:
  checkpoint_seconds: 120
