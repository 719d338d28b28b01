# Mirror self-play half the time, the rest against random and BT opponents.
source: fixed
opponents:
  - {kind: mirror, weight: 0.5}
  - {kind: random, weight: 0.1}
  - {kind: bt, name: bt_easy, weight: 0.2}
  - {kind: bt, name: bt_medium, weight: 0.2}
regions: null
