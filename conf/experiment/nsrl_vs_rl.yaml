# @package _global_
# NSRL against pure RL (SPEC section 4; league/experiments/nsrl_vs_rl.py, docs/experiments.md):
# two arms, both NSRL rules on (RUN_DIR/nsrl) and both off (RUN_DIR/rl), trained one after the
# other with the same budget, seed, network and opponent (the fixed BT level below), then measured
# in evaluation matches: winrate.png, coverage.png, bullets.png, results.json and results.md.
# The sizes of the measurements are paper.* (league.train.config.PaperConfig); scale shrinks them.
defaults:
  - override /league: bt_easy
experiment: nsrl_vs_rl
league:
  opponent_nsrl: false   # the rules are the learner's only: the BT plays the same in both arms
