"""The league's memory: one SQLite database in the run directory.

Tables: ``players`` (every learner, snapshot, behaviour tree and baseline,
with its online rating), ``matches`` (who played whom, from which spawn slot,
in which region, the result, length, frames trained at the time, seed, and
whether it was a training or an evaluation match) and ``state`` (small
key-value facts such as the curriculum's current level).

Each write is one transaction, and the database runs in WAL mode: a run
killed at any moment leaves a database that opens with every committed match,
and a report can read it while the run writes.
"""

from __future__ import annotations

import json
import sqlite3
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from league.elo import DEFAULT_RATING, MatchResult, online_update

PLAYER_KINDS = ("learner", "snapshot", "bt", "random")
MATCH_PURPOSES = ("train", "eval")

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


class LeagueStore:
    """Players, matches and league state in ``path`` (created when missing)."""

    def __init__(self, path: str | Path, k_factor: float = 16.0):
        self.path = Path(path)
        self.k_factor = k_factor
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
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

    def players(self, kind: str | None = None) -> list[PlayerRecord]:
        query = "SELECT name, kind, frames, parent, path, anchored_rating, rating, meta FROM players"
        rows = self._db.execute(query + (" WHERE kind = ?" if kind else "") + " ORDER BY created, name",
                                (kind,) if kind else ()).fetchall()
        return [_player(r) for r in rows]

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
        """Store a match and move both online ratings, in one transaction."""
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
            ra, rb = online_update(a.rating, b.rating, score_a, self.k_factor, a.anchored, b.anchored)
            cur = self._db.execute(
                "INSERT INTO matches (player_a, player_b, side_a, region, score_a, length, frames, seed, purpose, "
                "created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (player_a, player_b, int(side_a), int(region), float(score_a), int(length), int(frames), int(seed),
                 purpose, time.time()))
            self._db.execute("UPDATE players SET rating = ? WHERE name = ?", (ra, player_a))
            self._db.execute("UPDATE players SET rating = ? WHERE name = ?", (rb, player_b))
        return self.matches(where="id = ?", args=(cur.lastrowid,))[0]

    def matches(self, purpose: str | None = None, where: str | None = None, args: Iterable[Any] = ()) -> list[MatchRecord]:
        clauses, params = [], list(args)
        if where:
            clauses.append(where)
        if purpose:
            clauses.append("purpose = ?")
            params.append(purpose)
        query = ("SELECT id, player_a, player_b, side_a, region, score_a, length, frames, seed, purpose FROM matches"
                 + (" WHERE " + " AND ".join(clauses) if clauses else "") + " ORDER BY id")
        return [MatchRecord(*row) for row in self._db.execute(query, params).fetchall()]

    # -- state ---------------------------------------------------------------------

    def get_state(self, key: str, default: Any = None) -> Any:
        row = self._db.execute("SELECT value FROM state WHERE key = ?", (key,)).fetchone()
        return default if row is None else json.loads(row[0])

    def set_state(self, key: str, value: Any) -> None:
        with self._transaction():
            self._db.execute("INSERT INTO state (key, value) VALUES (?, ?) "
                             "ON CONFLICT(key) DO UPDATE SET value = excluded.value", (key, json.dumps(value)))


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
