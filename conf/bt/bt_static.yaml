# bt_static: stands still and holds fire. A target for tests and the shooting range.
# Every knob is documented in league/bt/levels.py (BTLevel) and docs/behavior_trees.md.
branches: []  # no branch: the tree is Hold only
