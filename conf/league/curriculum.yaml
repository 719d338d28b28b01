# The learning ladder: every training match against the current stage, which the run climbs by
# itself. First a target that stands still, close by and pinged, then farther and unpinged, then
# bt_easy slowed down and loosened, then bt_easy itself, bt_medium and bt_hard; the human-like
# penalty reward terms are phased in once the learner wins (penalty_scale 0 -> 1). A stage moves
# up when the learner wins curriculum_threshold of an evaluation round of that stage's matches
# (eval_matches every eval_every updates, purpose eval in RUN_DIR/league.db), and back down one
# when it wins less than curriculum_demote_below, never below the last floor stage it reached; one match in
# five past a floor rehearses it (curriculum_review), so that fighting bt_easy does not unlearn the search.
# Schema: league.train.config.CurriculumStage; tensorboard curriculum/stage and
# curriculum/eval_win_rate. The current stage is store state (curriculum_stage): a resumed run
# goes on at its stage.
defaults:
  - league
  - _self_

latest_self: 0.0
snapshots: 0.0
bt: 1.0
curriculum:
  # spawn_distance: [min, max] metres between the spawns (null: the arena's); intel_ping_s: both
  # sides learn where the other stands every this many seconds (0: never); reaction_s and
  # aim_error_deg override the BT level's own (conf/bt/)
  - {opponent: bt_static, spawn_distance: [10.0, 30.0], intel_ping_s: 2.0, penalty_scale: 0.0}
  - {opponent: bt_static, spawn_distance: [10.0, 30.0], intel_ping_s: 0.0, penalty_scale: 0.0}
  - {opponent: bt_static, spawn_distance: [20.0, 60.0], intel_ping_s: 10.0, penalty_scale: 0.0}
  - {opponent: bt_static, spawn_distance: [20.0, 60.0], intel_ping_s: 0.0, penalty_scale: 0.0}
  - {opponent: bt_static, intel_ping_s: 10.0, penalty_scale: 0.0}
  - {opponent: bt_static, penalty_scale: 0.25, floor: true}
  - {opponent: bt_easy, reaction_s: 2.0, aim_error_deg: 4.0, penalty_scale: 0.5}
  - {opponent: bt_easy, reaction_s: 1.2, aim_error_deg: 2.0, penalty_scale: 0.5}
  - {opponent: bt_easy, penalty_scale: 1.0, floor: true}
  - {opponent: bt_medium}
  - {opponent: bt_hard}
curriculum_threshold: 0.8     # wins / matches of one evaluation round that move the stage up
curriculum_demote_below: 0.2  # ... below which it moves down one (not past a floor); 0: never
curriculum_review: 0.2        # a share of the stage's matches rehearses the last floor below it
eval_every: 10                # updates between evaluation rounds (quickstart: ~24 rounds of ~250 updates) ...
min_evaluations: 4            # ... fewer in a short run: at least 4 rounds per run
eval_matches: 32
