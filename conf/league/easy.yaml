# Easy fixed opponents: random legal actions and the easy behaviour tree, half and half.
source: fixed
opponents:
  - {kind: random, weight: 1.0}
  - {kind: bt, name: bt_easy, weight: 1.0}
regions: null
