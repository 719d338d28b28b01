"""Behaviour-tree opponents (expert priors) on py_trees, at several levels.

    from league.bt import ExpertTree, load_level
    tree = ExpertTree(load_level("bt_hard"), arena=env.config)  # the arena's scales; None: the default arena
    tree.reset(seed=0)
    action = tree.tick(observation)       # nine int64 heads, legal under the masks

Levels are ``conf/bt/<name>.yaml`` (``LEVEL_NAMES``); the knobs are
``BTLevel``'s fields; the tree is drawn in ``league/bt/tree.py`` and
``docs/behavior_trees.md``.
"""

from league.bt.levels import BRANCHES, LEVEL_NAMES, BTLevel, load_level, make_level
from league.bt.tree import ExpertTree, build_tree

__all__ = ["BRANCHES", "LEVEL_NAMES", "BTLevel", "ExpertTree", "build_tree", "load_level", "make_level"]
