# Mirror self-play: the learner plays both seats of every match and learns from both
# (schema: league.train.config.LeagueConfig).
source: fixed
opponents:
  - {kind: mirror, weight: 1.0}
regions: null             # spawn regions per match: null lets the env config decide (random by default)
