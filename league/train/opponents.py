"""Who plays the other seat: the opponent seam of the training loop.

Seat 0 of every training match is the learner; seat 1 is its opponent. At the
start of each match the env asks its :class:`OpponentSource` for a
:class:`Matchup`: the opponent's kind and id, the :class:`Player` that acts
for seat 1 (``None`` in mirror self-play, where the learner's own policy plays
both seats and both seats' transitions train it), the spawn region and any
other reset options of the arena (a curriculum stage's conditions: spawn
distance, intel pings, penalty scale; :func:`stage_options`).

The source runs inside each collector worker, built there from the config by
:func:`make_opponent_source`; its choice needs nothing from the learner
process, so a worker plays match after match without a round trip.
``league.source`` selects the class in ``SOURCES``: :class:`FixedMixture`
(fixed opponents and weights) or :class:`LeagueSource` (matchmaking over the
league store of the run directory).

A player follows the protocol of ``league.players.Player``: ``reset(seed)``
starts a match, ``act(observation)`` gives the nine heads (int64) for one
agent's observation dict; random and behaviour-tree opponents are that
module's players, frozen policies too (``league.players.PolicyPlayer``: a
snapshot file, reloaded when the file changes, so opponent weights are swapped
between matches without restarting a worker).
"""

from __future__ import annotations

import collections
import logging
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np

from league.bt import load_level
from league.matchmaking import (BT, LATEST_SELF, LEARNER_NAME, MIRROR, NUM_REGIONS, OPPONENT_KINDS,
                                RANDOM, RANDOM_OPPONENT, SNAPSHOT, STAGE_KEY, LeagueView, OpponentMix,
                                choose_matchup, decayed_tally, review_stage, stage_level, stage_options, stage_player,
                                tally_win_rate)
from league.store import LeagueStore, PlayerRecord, Published
from league.players import BTPlayer, FrozenPolicy, Player, PolicyPlayer, RandomPlayer
from models.config import ModelConfig
from models.snapshots import SnapshotError, unreadable_reason

log = logging.getLogger(__name__)
FROZEN_CACHE = 8  # snapshot networks a worker keeps loaded (least recently drawn ones are dropped)

@dataclass(frozen=True)
class Matchup:
    """The opponent of one match and where it is played."""

    kind: int  # index into OPPONENT_KINDS
    opponent_id: int  # stable id of the opponent (the league's player id), reported with the result
    player: Player | None  # acts for seat 1; None: mirror self-play, the learner plays both seats
    region: int | None = None  # spawn region 0-7; None: the arena config's (random when it has none)
    options: dict = field(default_factory=dict)  # more reset options of the arena (a curriculum stage's)


class OpponentSource(Protocol):
    """Chooses the matchup of the next match in lane ``lane`` of a worker.

    ``rng`` is the env's generator, seeded per worker by the collector; a
    source draws from it or derives streams of its own from its seed."""

    def __call__(self, lane: int, rng: np.random.Generator) -> Matchup:
        ...


class FixedMixture:
    """Opponents drawn per match from a fixed list with fixed weights (``league.opponents``).

    Each entry's id is its index in the list. Spawn regions are drawn
    uniformly from ``league.regions`` (null: the arena config decides).
    """

    def __init__(self, opponents: Sequence, regions: Sequence[int] | None, model: ModelConfig,
                 decision_hz: float):
        self.kinds = [OPPONENT_KINDS.index(entry.kind) for entry in opponents]
        weights = np.array([entry.weight for entry in opponents], dtype=np.float64)
        self.probabilities = weights / weights.sum()
        self.regions = None if regions is None else [int(r) for r in regions]
        self._factories: list[Callable[[], Player | None]] = []
        frozen: dict[str, FrozenPolicy] = {}
        for entry, kind in zip(opponents, self.kinds):
            if kind == MIRROR:
                self._factories.append(lambda: None)
            elif kind == RANDOM:
                self._factories.append(RandomPlayer)
            elif kind == BT:
                level = load_level(entry.name)
                self._factories.append(lambda level=level: BTPlayer(level, decision_hz))
            else:
                net = frozen.setdefault(entry.name, FrozenPolicy(model, entry.name))
                self._factories.append(lambda net=net: (net.refresh(), PolicyPlayer(net))[1])

    def __call__(self, lane: int, rng: np.random.Generator) -> Matchup:
        index = int(rng.choice(len(self.kinds), p=self.probabilities))
        region = None if self.regions is None else int(rng.choice(self.regions))
        return Matchup(kind=self.kinds[index], opponent_id=index, player=self._factories[index](), region=region)


class LeagueSource:
    """Matchmaking over the league store (``league.source: league``).

    The worker reads ``league.store`` (RUN_DIR/league.db, which the learner
    process writes) as of the latest **published** version
    (``LeagueStore.publish``, between batches, while the synchronous workers
    wait): the snapshots and BT levels registered by then and the learner's
    training results against each opponent and in each region (mirror
    matches left out); before the first version, an empty league (mirror
    self-play only; ``league.manager.open_league`` publishes one before
    training starts). Whatever the learner writes after publishing waits for
    the next version, so a worker's league does not depend on when it reads
    (with ``algo.mode=async`` the workers collect while the learner
    publishes: which version a match sees then depends on timing).
    In a curriculum (``league.curriculum``) the BT share plays the published
    current stage's opponent alone (its level with the stage's knob overrides,
    or random), and every matchup carries the stage's reset options
    (:func:`stage_options`); a share ``league.curriculum_review`` of those
    matches rehearses the last floor stage below the current one instead.

    Each match's choice (``league.matchmaking.choose_matchup``) draws from a
    generator of its own, keyed by the worker env's seed, the lane and the
    lane's match count: the matchups are a function of the published league
    and the seed, not of the order in which lanes finish their matches.
    ``opponent_id`` is the opponent's player id in the store (the learner's
    own in mirror matches). A snapshot's network is loaded when it is drawn
    and kept while it is among the ``FROZEN_CACHE`` most recently drawn
    (snapshots are never altered); its path is relative to the run directory. A snapshot that is
    retired in the store, or whose file fails to load here (a warning), is
    left out of the pool. PFSP's win rates (and the regions') are decayed:
    every older match against an opponent weighs ``league.pfsp_decay`` less
    (AlphaStar's payoff), with ``matchmaking.PRIOR_GAMES`` virtual draws, so
    they follow the learner as it is now.
    """

    def __init__(self, league, model: ModelConfig, decision_hz: float):
        if not league.store:
            raise ValueError("league.source=league needs league.store (league/run.py sets RUN_DIR/league.db)")
        self.store_path = league.store
        self.mix = OpponentMix(league.latest_self, league.snapshots, league.bt, league.pfsp_weighting)
        self.region_mode = league.region_mode
        self.regions = None if league.regions is None else [int(r) for r in league.regions]
        self.decay = league.pfsp_decay
        self.stages = list(league.curriculum)
        self.stage: int | None = None  # the published current stage (a curriculum's)
        self.review = league.curriculum_review
        self._floors = [s.floor for s in self.stages]
        self.model, self.decision_hz = model, decision_hz
        self._store = None  # opened in the worker, at the first match
        self.version: Published | None = None  # the published version the view is of
        self.view = LeagueView()
        self._ids: dict[str, int] = {}  # player name -> player id, as of the view
        self._records: dict[str, PlayerRecord] = {}
        self._last_match = 0
        self._vs: dict[str, tuple[float, float]] = {}  # opponent -> (score, games) of the learner, decayed
        self._by_region = [(0.0, 0.0)] * NUM_REGIONS  # region -> (score, games) of the learner, decayed
        self._started: dict[int, int] = {}  # lane -> matches started in it
        self._frozen: collections.OrderedDict[str, FrozenPolicy] = collections.OrderedDict()
        self._unloadable: set[str] = set()  # snapshots whose file failed to load in this worker
        self._checked: set[str] = set()  # snapshots whose file was checked
        # BT levels by player name; a stage with knob overrides has a player (and a level) of its own
        self._levels: dict = {stage_player(s)[0]: stage_level(s) for s in self.stages if s.opponent != RANDOM_OPPONENT}

    def _refresh(self) -> None:
        """Move the view to the latest published version, if there is a newer one."""
        if self._store is None:
            self._store = LeagueStore(self.store_path)
        published = self._store.published()
        if published is None or published == self.version:
            return
        for m in self._store.matches(purpose="train", where="id > ? AND id <= ? AND player_a = ? AND player_b != ?",
                                     args=(self._last_match, published.matches, LEARNER_NAME, LEARNER_NAME)):
            self._vs[m.player_b] = decayed_tally(self._vs.get(m.player_b, (0.0, 0.0)), m.score_a, self.decay)
            self._by_region[m.region] = decayed_tally(self._by_region[m.region], m.score_a, self.decay)
        self._last_match = max(self._last_match, published.matches)
        self.version = published
        self._view(self._store.players(through=published.players))

    def _view(self, players: list[PlayerRecord]) -> None:
        """The view of the published players: snapshots in the pool, the BT levels to play, the win rates."""
        self._records = {p.name: p for p in players}
        self._ids = {p.name: self._store.player_id(p.name) for p in players}
        if self.stages:
            self.stage = int(self.version.facts[STAGE_KEY])
            bts = (stage_player(self.stages[self.stage])[0],)
        else:
            bts = tuple(p.name for p in players if p.kind == "bt")
        for p in players:  # a snapshot's file is checked once, when the worker first sees it
            if p.kind == "snapshot" and p.name not in self._checked:
                self._checked.add(p.name)
                reason = unreadable_reason(self._store.file(p.path)) if p.path else "no file"
                if reason is not None:
                    log.warning("snapshot %s left out of this worker's pool: %s", p.name, reason)
                    self._unloadable.add(p.name)
        pool = tuple(p.name for p in players
                     if p.kind == "snapshot" and not p.retired and p.name not in self._unloadable)
        # score rates with virtual draws, so an unplayed opponent or region counts as even
        self.view = LeagueView(
            snapshots=pool, bt_levels=bts,
            win_rate={name: tally_win_rate(tally) for name, tally in self._vs.items()},
            region_win_rate=tuple(tally_win_rate(tally) for tally in self._by_region))

    def match_rng(self, lane: int, rng: np.random.Generator) -> np.random.Generator:
        """The generator of the next match in ``lane``: from the seed of the env's ``rng`` (its
        SeedSequence, not its state), the lane and the number of matches the lane started before."""
        count = self._started.get(lane, 0)
        self._started[lane] = count + 1
        seed = rng.bit_generator.seed_seq
        return np.random.default_rng(np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, lane, count)))

    def __call__(self, lane: int, rng: np.random.Generator) -> Matchup:
        self._refresh()
        match_rng = self.match_rng(lane, rng)
        name, region = choose_matchup(self.view, self.mix, self.region_mode, self.regions, match_rng)
        stage = self.stage
        if self.stages and name in self.view.bt_levels:  # the current stage's match, unless it rehearses an earlier one
            review = review_stage(self._floors, stage)
            if review is not None and match_rng.random() < self.review:
                stage = review
                name = stage_player(self.stages[stage])[0]
        options = stage_options(self.stages[stage]) if self.stages else {}
        if name == LATEST_SELF:
            return Matchup(MIRROR, self._store.player_id(LEARNER_NAME), None, region, options)
        record = self._records[name]
        if record.kind == "bt":
            level = self._levels.get(name) or self._levels.setdefault(name, load_level(name))
            player = BTPlayer(level, self.decision_hz)
            kind = BT
        elif record.kind == "random":
            player, kind = RandomPlayer(), RANDOM
        else:
            try:
                frozen = self._frozen_policy(record)
            except (SnapshotError, OSError) as err:  # e.g. a truncated file: the run goes on without it
                log.warning("snapshot %s left out of this worker's pool: %s", name, err)
                self._unloadable.add(name)
                self._view(list(self._records.values()))
                return self(lane, rng)
            player, kind = PolicyPlayer(frozen), SNAPSHOT
        return Matchup(kind, self._ids[name], player, region, options)

    def _frozen_policy(self, record: PlayerRecord) -> FrozenPolicy:
        """The snapshot's network, loaded once and kept among the FROZEN_CACHE most recently drawn."""
        if record.name in self._frozen:
            self._frozen.move_to_end(record.name)
        else:
            self._frozen[record.name] = FrozenPolicy(self.model, self._store.file(record.path))
            while len(self._frozen) > FROZEN_CACHE:
                self._frozen.popitem(last=False)
        return self._frozen[record.name]


# league.source -> the class that chooses opponents.
SOURCES = {"fixed": FixedMixture, "league": LeagueSource}


def make_opponent_source(league, model: ModelConfig, decision_hz: float) -> OpponentSource:
    """The source named by ``league.source``, built from the league config (``LeagueConfig``)."""
    if league.source == "league":
        return LeagueSource(league, model, decision_hz)
    return SOURCES[league.source](league.opponents, league.regions, model, decision_hz)
