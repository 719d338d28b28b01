# @package _global_
# Self-play on the paper's map: mirror matches plus scripted opponents.
# (The league issue adds snapshots, matchmaking and the eight-region curriculum.)
defaults:
  - override /league: mixed
experiment: selfplay
