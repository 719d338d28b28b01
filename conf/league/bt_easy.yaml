# A fixed behaviour-tree opponent (league.bt, level conf/bt/bt_easy.yaml).
source: fixed
opponents:
  - {kind: bt, name: bt_easy, weight: 1.0}
regions: null
