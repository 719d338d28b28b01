# The league (league.train.opponents.LeagueSource): every match's opponent and spawn region come
# from matchmaking over RUN_DIR/league.db: mirror self-play, past snapshots and the BT levels
# (bt_easy, bt_medium, bt_hard: bt_medium anchored at 1000, the others rated from BT-vs-BT calibration
# matches), the latter two drawn by PFSP.
source: league
opponents:
  - {kind: mirror, weight: 1.0}   # unused by the league source
regions: null          # null: all eight regions; a list restricts the curriculum to those
latest_self: 0.35
snapshots: 0.45
bt: 0.2
pfsp_weighting: hard   # (1 - p)^2 on the learner's win rate p
region_mode: hard      # regions where the learner wins least more often; or uniform
snapshot_every: 100    # updates between snapshots ...
min_snapshots: 4       # ... fewer in a short run: at least 4 per run (scale=smoke: every 2 of 10)
pfsp_decay: 0.99       # PFSP's win rates: every older match against an opponent weighs this much less
snapshot_eval_matches: 16  # every new snapshot against each BT level, as itself (its own rating)
calibration_matches: 32    # per pair of BT levels before training: their ratings around bt_medium; 0: fixed anchors
calibration_cache: ~/.cache/arena-league/calibration  # shared by runs of one arena; null: none
