"""The league's memory: one SQLite database in the run directory.

Tables: ``players`` (every learner, snapshot, behaviour tree, baseline and
person, with its online rating), ``matches`` (who played whom, from which
spawn slot, in which region, the result, length, frames trained at the time,
seed, and whether it was a training or an evaluation match),
``unfinished_matches`` (matches cut short, such as a person's browser that
disconnected: kept with the reason, never scored, so never a loss) and
``state`` (small key-value facts such as the curriculum's current level). A match of a player
against itself (mirror self-play: ``player_a == player_b``) is kept in the
history and moves no rating.

The learner process **publishes** the league between batches
(:meth:`LeagueStore.publish`): a numbered version that marks the last player
and the last match written so far. Readers that matter for reproducibility
(the collector workers' matchmaking) read the league as of the published
version, never what has been written since, so what they see does not
depend on when they read.

Each write is one transaction, and the database runs in WAL mode: a run
killed at any moment leaves a database that opens with every committed match,
and a report can read it while the run writes.
"""

from __future__ import annotations

import json
import sqlite3
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable

from league.elo import DEFAULT_RATING, MatchResult, online_update, replay_online

PLAYER_KINDS = ("learner", "snapshot", "bt", "random", "human")  # human: a person (league.play), human:<name>
MATCH_PURPOSES = ("train", "eval")
PUBLISHED = "published"  # state key of the latest published version

_SCHEMA = """
CREATE TABLE IF NOT EXISTS players (
    name TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    frames INTEGER NOT NULL DEFAULT 0,
    parent TEXT,
    path TEXT,
    anchored_rating REAL,
    rating REAL NOT NULL,
    created REAL NOT NULL,
    meta TEXT NOT NULL DEFAULT '{}'
);
CREATE TABLE IF NOT EXISTS matches (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    player_a TEXT NOT NULL REFERENCES players(name),
    player_b TEXT NOT NULL REFERENCES players(name),
    side_a INTEGER NOT NULL,
    region INTEGER NOT NULL,
    score_a REAL NOT NULL,
    length INTEGER NOT NULL,
    frames INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    purpose TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS matches_by_players ON matches(player_a, player_b);
CREATE TABLE IF NOT EXISTS state (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS unfinished_matches (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    player_a TEXT NOT NULL REFERENCES players(name),
    player_b TEXT NOT NULL REFERENCES players(name),
    side_a INTEGER NOT NULL,
    region INTEGER NOT NULL,
    length INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    reason TEXT NOT NULL,
    created REAL NOT NULL
);
"""


@dataclass(frozen=True)
class PlayerRecord:
    name: str
    kind: str
    frames: int
    parent: str | None
    path: str | None
    anchored_rating: float | None
    rating: float
    meta: dict

    @property
    def anchored(self) -> bool:
        return self.anchored_rating is not None


@dataclass(frozen=True)
class MatchRecord:
    id: int
    player_a: str
    player_b: str
    side_a: int
    region: int
    score_a: float
    length: int
    frames: int
    seed: int
    purpose: str

    def as_result(self) -> MatchResult:
        return MatchResult(self.player_a, self.player_b, self.score_a)

    @property
    def rated(self) -> bool:
        """False for a mirror match (a player against itself)."""
        return self.player_a != self.player_b


@dataclass(frozen=True)
class UnfinishedMatch:
    """A match cut short (``LeagueStore.record_unfinished``): who, where, how far it got, and why."""

    id: int
    player_a: str
    player_b: str
    side_a: int
    region: int
    length: int  # decisions played before it stopped
    seed: int
    reason: str


@dataclass(frozen=True)
class Published:
    """One published version of the league: everything up to these marks."""

    version: int  # 1, 2, ... in the order of publishing
    update: int  # the learner's update count when it published
    players: int  # the last player rowid then (players are only ever added)
    matches: int  # the last match id then
    facts: dict  # what else the learner published with it (e.g. the curriculum level)


class LeagueStore:
    """Players, matches and league state in ``path`` (created when missing)."""

    def __init__(self, path: str | Path, k_factor: float = 16.0):
        self.path = Path(path)
        self.k_factor = k_factor
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # check_same_thread off: a Ray actor (collector=ray) runs its calls on threads of its own, one at a time.
        self._db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None, check_same_thread=False)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.executescript(_SCHEMA)

    def close(self) -> None:
        self._db.close()

    @contextmanager
    def _transaction(self):
        """One atomic write. The connection is in autocommit mode (so reads
        never hold a lock), hence the explicit BEGIN."""
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        self._db.execute("COMMIT")

    def __enter__(self) -> "LeagueStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- players -------------------------------------------------------------------

    def add_player(self, name: str, kind: str, frames: int = 0, parent: str | None = None, path: str | None = None,
                   anchored_rating: float | None = None, meta: dict | None = None) -> PlayerRecord:
        """Register a player; registering an existing name again is an error
        (a snapshot is never altered), except for an identical behaviour tree."""
        if kind not in PLAYER_KINDS:
            raise ValueError(f"player {name!r}: kind {kind!r}, expected one of {PLAYER_KINDS}")
        rating = anchored_rating if anchored_rating is not None else DEFAULT_RATING
        existing = self.player(name)
        if existing is not None:
            if existing.kind == kind and existing.anchored_rating == anchored_rating and kind in ("bt", "random"):
                return existing
            raise ValueError(f"player {name!r} is already registered (as {existing.kind}); players are never altered")
        with self._transaction():
            self._db.execute(
                "INSERT INTO players (name, kind, frames, parent, path, anchored_rating, rating, created, meta) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (name, kind, int(frames), parent, path, anchored_rating, rating, time.time(),
                 json.dumps(meta or {}, sort_keys=True)))
        return self.player(name)

    def player(self, name: str) -> PlayerRecord | None:
        row = self._db.execute("SELECT name, kind, frames, parent, path, anchored_rating, rating, meta "
                               "FROM players WHERE name = ?", (name,)).fetchone()
        return None if row is None else _player(row)

    def players(self, kind: str | None = None, through: int | None = None) -> list[PlayerRecord]:
        """Every player (of ``kind``) in the order registered; with ``through``, those of rowid <= it."""
        clauses, params = [], []
        if kind:
            clauses.append("kind = ?")
            params.append(kind)
        if through is not None:
            clauses.append("rowid <= ?")
            params.append(int(through))
        query = ("SELECT name, kind, frames, parent, path, anchored_rating, rating, meta FROM players"
                 + (" WHERE " + " AND ".join(clauses) if clauses else "") + " ORDER BY rowid")
        return [_player(r) for r in self._db.execute(query, params).fetchall()]

    def player_id(self, name: str) -> int | None:
        """The player's SQLite rowid: a stable integer id (a match's opponent_id in training)."""
        row = self._db.execute("SELECT rowid FROM players WHERE name = ?", (name,)).fetchone()
        return None if row is None else int(row[0])

    def player_name(self, player_id: int) -> str | None:
        row = self._db.execute("SELECT name FROM players WHERE rowid = ?", (int(player_id),)).fetchone()
        return None if row is None else row[0]

    # -- matches -------------------------------------------------------------------

    def record_match(self, player_a: str, player_b: str, score_a: float, *, side_a: int, region: int, length: int,
                     frames: int, seed: int, purpose: str = "train") -> MatchRecord:
        """Store a match and move both online ratings (none for a player against itself), in one transaction."""
        if purpose not in MATCH_PURPOSES:
            raise ValueError(f"match purpose {purpose!r}, expected one of {MATCH_PURPOSES}")
        if score_a not in (0.0, 0.5, 1.0):
            raise ValueError(f"match {player_a} vs {player_b}: score {score_a!r}, expected 1, 0.5 or 0")
        a, b = self.player(player_a), self.player(player_b)
        for name, rec in ((player_a, a), (player_b, b)):
            if rec is None:
                raise ValueError(f"match names unknown player {name!r}; register it with add_player first")
        with self._transaction():
            # ratings read inside the write lock: no other writer moves them in between
            a, b = self.player(player_a), self.player(player_b)
            cur = self._db.execute(
                "INSERT INTO matches (player_a, player_b, side_a, region, score_a, length, frames, seed, purpose, "
                "created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (player_a, player_b, int(side_a), int(region), float(score_a), int(length), int(frames), int(seed),
                 purpose, time.time()))
            if player_a != player_b:
                ra, rb = online_update(a.rating, b.rating, score_a, self.k_factor, a.anchored, b.anchored)
                self._db.execute("UPDATE players SET rating = ? WHERE name = ?", (ra, player_a))
                self._db.execute("UPDATE players SET rating = ? WHERE name = ?", (rb, player_b))
        return self.matches(where="id = ?", args=(cur.lastrowid,))[0]

    def matches(self, purpose: str | None = None, where: str | None = None, args: Iterable[Any] = (),
                last: int | None = None) -> list[MatchRecord]:
        """Matches in the order played (of ``purpose``, filtered by the SQL ``where`` with ``args``);
        with ``last``, only the latest that many."""
        clauses, params = [], list(args)
        if where:
            clauses.append(where)
        if purpose:
            clauses.append("purpose = ?")
            params.append(purpose)
        query = ("SELECT id, player_a, player_b, side_a, region, score_a, length, frames, seed, purpose FROM matches"
                 + (" WHERE " + " AND ".join(clauses) if clauses else ""))
        if last is not None:
            query = f"SELECT * FROM ({query} ORDER BY id DESC LIMIT {int(last)})"
        return [MatchRecord(*row) for row in self._db.execute(query + " ORDER BY id", params).fetchall()]

    def record_unfinished(self, player_a: str, player_b: str, *, side_a: int, region: int, length: int, seed: int,
                          reason: str) -> UnfinishedMatch:
        """Keep a match that was cut short: no score, no rating moved, not among ``matches()``."""
        for name in (player_a, player_b):
            if self.player(name) is None:
                raise ValueError(f"match names unknown player {name!r}; register it with add_player first")
        with self._transaction():
            cur = self._db.execute(
                "INSERT INTO unfinished_matches (player_a, player_b, side_a, region, length, seed, reason, created) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (player_a, player_b, int(side_a), int(region), int(length), int(seed), str(reason), time.time()))
        return self.unfinished_matches(last_id=cur.lastrowid)[-1]

    def unfinished_matches(self, last_id: int | None = None) -> list[UnfinishedMatch]:
        """The matches cut short, in the order kept (with ``last_id``, those of id <= it)."""
        query = "SELECT id, player_a, player_b, side_a, region, length, seed, reason FROM unfinished_matches"
        params = []
        if last_id is not None:
            query += " WHERE id <= ?"
            params.append(int(last_id))
        return [UnfinishedMatch(*row) for row in self._db.execute(query + " ORDER BY id", params).fetchall()]

    def replayed_ratings(self) -> dict[str, float]:
        """Every player's online rating recomputed from the match history in order: equal to the stored
        ratings when each match moved them exactly once."""
        players = self.players()
        replayed = replay_online([m.as_result() for m in self.matches()],
                                 {p.name: p.anchored_rating for p in players if p.anchored}, self.k_factor)
        return {p.name: replayed.get(p.name, p.anchored_rating if p.anchored else DEFAULT_RATING) for p in players}

    # -- state ---------------------------------------------------------------------

    def get_state(self, key: str, default: Any = None) -> Any:
        row = self._db.execute("SELECT value FROM state WHERE key = ?", (key,)).fetchone()
        return default if row is None else json.loads(row[0])

    def set_state(self, key: str, value: Any) -> None:
        with self._transaction():
            self._set_state(key, value)

    def _set_state(self, key: str, value: Any) -> None:
        self._db.execute("INSERT INTO state (key, value) VALUES (?, ?) "
                         "ON CONFLICT(key) DO UPDATE SET value = excluded.value", (key, json.dumps(value)))

    # -- published versions ----------------------------------------------------------

    def publish(self, update: int, **facts: Any) -> Published:
        """Mark everything written so far as the league's next version (with ``facts``, JSON values)."""
        with self._transaction():
            last = self.published()
            players = self._db.execute("SELECT COALESCE(MAX(rowid), 0) FROM players").fetchone()[0]
            matches = self._db.execute("SELECT COALESCE(MAX(id), 0) FROM matches").fetchone()[0]
            published = Published(version=(last.version if last else 0) + 1, update=int(update),
                                  players=int(players), matches=int(matches), facts=dict(facts))
            self._set_state(PUBLISHED, asdict(published))
        return published

    def published(self) -> Published | None:
        """The latest published version; None before the first."""
        value = self.get_state(PUBLISHED)
        return None if value is None else Published(**value)


def _player(row) -> PlayerRecord:
    name, kind, frames, parent, path, anchored, rating, meta = row
    return PlayerRecord(name, kind, frames, parent, path, anchored, rating, json.loads(meta))


def win_rate(matches: Iterable[MatchRecord], player: str, opponent: str | None = None,
             prior_games: float = 0.0) -> tuple[float, int]:
    """(score rate of player, games) over its matches, against one opponent or
    all; draws count half; ``prior_games`` adds that many virtual games at 0.5."""
    score, games = 0.5 * prior_games, 0
    for m in matches:
        if m.player_a == player and (opponent is None or m.player_b == opponent):
            score += m.score_a
            games += 1
        elif m.player_b == player and (opponent is None or m.player_a == opponent):
            score += 1.0 - m.score_a
            games += 1
    total = games + prior_games
    return (score / total if total else 0.5), games
