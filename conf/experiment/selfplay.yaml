# @package _global_
# The league: self-play with snapshots alongside the BT levels, across the eight spawn regions
# (conf/league/league.yaml; snapshots under RUN_DIR/snapshots, players and matches in RUN_DIR/league.db).
defaults:
  - override /league: league
experiment: selfplay
