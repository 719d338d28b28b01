# @package _global_
# The default setup (mirror self-play on the paper's map) at scale=smoke: what CI runs.
defaults:
  - override /scale: smoke
experiment: smoke
