"""The expert-prior behaviour tree, assembled from a level.

    Selector <level>                              first branch that does not fail
    |-- Sequence "Take cover when hurt"           [take_cover]
    |     Hurt? -> CoverFound? -> TakeCover
    |-- Sequence "Reload in cover"                [reload]
    |     NeedsReload? -> StartReload -> HoldCoverWhileReloading
    |-- Sequence "Engage"                         [engage]
    |     EnemyInFight? -> Parallel "Fight" (AimAtPart, FireInBursts, FightingStance)
    |-- Sequence "Chase"                          [chase]
    |     TrailFresh? -> ChaseKnownPosition
    |-- Sequence "Search"                         [search]
    |     TrailWarm? -> SearchArea
    |-- Patrol                                    [patrol]
    `-- Hold                                      always last: stand still

A level keeps a subset of the branches (``bt_static`` keeps none: Hold only).
"""

from __future__ import annotations

import numpy as np
import py_trees
from py_trees.common import ParallelPolicy, Status
from py_trees.composites import Parallel, Selector, Sequence

from envs import spaces as sp
from envs.config import ArenaConfig
from league.bt.behaviours import (AimAtPart, ChaseKnownPosition, CoverFound, EnemyInFight, FightingStance,
                                  FireInBursts, Hold, HoldCoverWhileReloading, Hurt, NeedsReload, Patrol,
                                  SearchArea, StartReload, TakeCover, TrailFresh, TrailWarm, TreeContext)
from league.bt.levels import BRANCHES, BTLevel


def _branch(name: str, ctx: TreeContext) -> py_trees.behaviour.Behaviour:
    if name == "take_cover":
        return Sequence("Take cover when hurt", memory=False,
                        children=[Hurt("Hurt?", ctx), CoverFound("Cover found?", ctx), TakeCover("Take cover", ctx)])
    if name == "reload":
        return Sequence("Reload in cover", memory=False,
                        children=[NeedsReload("Needs reload?", ctx), StartReload("Start reload", ctx),
                                  HoldCoverWhileReloading("Hold cover while reloading", ctx)])
    if name == "engage":
        fight = Parallel("Fight", policy=ParallelPolicy.SuccessOnAll(synchronise=False),
                         children=[AimAtPart("Aim at visible part", ctx), FireInBursts("Fire in bursts", ctx),
                                   FightingStance("Fighting stance", ctx)])
        return Sequence("Engage", memory=False, children=[EnemyInFight("Enemy in fight?", ctx), fight])
    if name == "chase":
        return Sequence("Chase", memory=False,
                        children=[TrailFresh("Trail fresh?", ctx), ChaseKnownPosition("Chase known position", ctx)])
    if name == "search":
        return Sequence("Search", memory=False,
                        children=[TrailWarm("Trail warm?", ctx), SearchArea("Search area", ctx)])
    if name == "patrol":
        return Patrol("Patrol", ctx)
    raise ValueError(f"unknown branch {name!r}; known: {list(BRANCHES)}")


def build_tree(ctx: TreeContext) -> Selector:
    children = [_branch(b, ctx) for b in BRANCHES if b in ctx.level.branches]
    children.append(Hold("Hold", ctx))
    return Selector(ctx.level.name, memory=False, children=children)


class ExpertTree:
    """One behaviour tree of a level: observation in, nine heads out.

    ``arena``: the config of the arena whose observations it reads (their scales depend on it, e.g. the
    lidar range and the pitch limit); the default arena when None."""

    def __init__(self, level: BTLevel, decision_hz: float = 10.0, arena: ArenaConfig | None = None):
        self.level = level
        self.ctx = TreeContext(level, decision_hz, arena)
        self.root = build_tree(self.ctx)
        self._action = np.empty(sp.NUM_HEADS, dtype=np.int64)

    def reset(self, seed: int | None) -> None:
        """Forget everything and draw all randomness from a generator seeded with seed."""
        self.ctx.reset(seed)
        self.root.stop(Status.INVALID)

    def tick(self, observation: dict) -> np.ndarray:
        self.ctx.sense(observation)
        self.root.tick_once()
        return self.ctx.finish(self._action).copy()

    @property
    def active_branch(self) -> str:
        """Name of the top-level branch that acted on the last tick."""
        child = self.root.current_child
        return child.name if child is not None else ""
