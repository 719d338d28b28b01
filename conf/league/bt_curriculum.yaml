# The fixed-BT curriculum: every training match against the current stage's BT level, bt_easy ->
# bt_medium -> bt_hard in the arena's own conditions, moving up when the learner wins
# curriculum_threshold of an evaluation round (eval_matches matches every eval_every updates,
# recorded in RUN_DIR/league.db with purpose eval). A stage's other keys (spawn distance, intel
# pings, penalty scale, BT knob overrides, floor) are league.train.config.CurriculumStage; see
# conf/league/curriculum.yaml. The current stage is store state (curriculum_stage): a resumed run
# goes on at its stage.
defaults:
  - league
  - _self_

latest_self: 0.0
snapshots: 0.0
bt: 1.0
curriculum:
  - {opponent: bt_easy}
  - {opponent: bt_medium}
  - {opponent: bt_hard}
curriculum_threshold: 0.7   # wins / matches of one evaluation round
curriculum_demote_below: 0.0  # 0: never moves down
eval_every: 50              # updates between evaluation rounds ...
min_evaluations: 4          # ... fewer in a short run: at least 4 rounds per run (scale=smoke: every 2 of 10)
eval_matches: 32
