# The fixed-BT curriculum: every training match against the current BT level, bt_easy -> bt_medium
# -> bt_hard, moving up when the learner wins curriculum_threshold of an evaluation round
# (eval_matches matches every eval_every updates, recorded in RUN_DIR/league.db with purpose eval).
# The current level is store state (curriculum_level): a resumed run goes on at its level.
defaults:
  - league
  - _self_

latest_self: 0.0
snapshots: 0.0
bt: 1.0
curriculum: [bt_easy, bt_medium, bt_hard]
curriculum_threshold: 0.7   # wins / matches of one evaluation round
eval_every: 50              # updates between evaluation rounds ...
min_evaluations: 4          # ... fewer in a short run: at least 4 rounds per run (scale=smoke: every 2 of 10)
eval_matches: 32
