# @package _global_
# NSRL against pure RL (SPEC section 4; league/experiments/nsrl_vs_rl.py, docs/experiments.md):
# two arms, both NSRL rules on (RUN_DIR/nsrl) and both off (RUN_DIR/rl), trained one after the
# other with the same budget, seed, network and opponents, then measured in evaluation matches
# against bt_easy: winrate.png, coverage.png, bullets.png, results.json and results.md.
# The default stack of quickstart (the small arena, algo=fast, the learning ladder, here up to
# bt_easy) for 30 minutes per arm (scale=hour); the sizes of the measurements are paper.*
# (league.train.config.PaperConfig), and scale shrinks them.
defaults:
  - override /env: quickstart
  - override /league: curriculum_bt_easy
  - override /algo: fast
  - override /collector: sync   # synchronous PPO (algo=fast is laid on algo=ppo), as the arms were measured
  - override /scale: hour
experiment: nsrl_vs_rl
league:
  opponent_nsrl: false   # the rules are the learner's only: the BT plays the same in both arms
