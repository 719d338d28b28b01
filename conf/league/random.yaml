# A fixed easy opponent: uniformly random legal actions. Only the learner's seat trains.
source: fixed
opponents:
  - {kind: random, weight: 1.0}
regions: null
