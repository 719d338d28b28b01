"""The league's memory: one SQLite database in the run directory.

Tables: ``players`` (every learner, snapshot, behaviour tree, baseline and
person, with its online rating, the rating it started at, and whether it has left the
pool), ``matches`` (who played whom, from which spawn slot, in which region,
the result, length, frames trained at the time, seed, the learner's policy
version that played it, and whether it was a training, evaluation or
calibration match), ``versions`` (every published version's marks),
``unfinished_matches`` (matches cut short, such as a person's browser that
disconnected: kept with the reason, never scored, so never a loss) and
``state`` (small key-value facts such as the curriculum's current stage). A
match of a player against itself (mirror self-play: ``player_a == player_b``)
is kept in the history and moves no rating.

The learner process **publishes** the league between batches
(:meth:`LeagueStore.publish`): a numbered version that marks the last player
and the last match written so far. Readers that matter for reproducibility
(the collector workers' matchmaking) read the league as of the published
version, never what has been written since, so what they see does not
depend on when they read.

Each write is one transaction, and the database runs in WAL mode: a run
killed at any moment leaves a database that opens with every committed match,
and a report can read it while the run writes. A resumed run cuts the store
back to the version published with its checkpoint (:meth:`LeagueStore.cut_back`),
so the killed part of a run leaves neither matches nor snapshots behind.
``LeagueStore(path, readonly=True)`` (the report) never writes; a missing,
empty or corrupt file is a :class:`StoreError` naming it.
"""

from __future__ import annotations

import json
import sqlite3
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable

from league.elo import DEFAULT_RATING, RatedGame, online_update, replay_online

PLAYER_KINDS = ("learner", "snapshot", "bt", "random", "human")  # human: a person (league.play), human:<name>
# train: the learner's training matches; eval: evaluation rounds; calibration: BT level against BT level
MATCH_PURPOSES = ("train", "eval", "calibration")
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
    meta TEXT NOT NULL DEFAULT '{}',
    initial_rating REAL,
    retired TEXT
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
    created REAL NOT NULL,
    version INTEGER
);
CREATE INDEX IF NOT EXISTS matches_by_players ON matches(player_a, player_b);
CREATE TABLE IF NOT EXISTS state (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS versions (
    version INTEGER PRIMARY KEY,
    updates INTEGER NOT NULL,
    players INTEGER NOT NULL,
    matches INTEGER NOT NULL,
    facts TEXT NOT NULL
);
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
# Columns added since the first stores: (table, column, declaration); an older store gains them when
# opened for writing, and reads as NULL there when opened read-only.
_ADDED = (("players", "initial_rating", "REAL"), ("players", "retired", "TEXT"), ("matches", "version", "INTEGER"))
_PLAYER_COLUMNS = "name, kind, frames, parent, path, anchored_rating, rating, meta, initial_rating, retired"
_MATCH_COLUMNS = "id, player_a, player_b, side_a, region, score_a, length, frames, seed, purpose, version"


class StoreError(ValueError):
    """A league store that cannot be read: missing, empty, or not a league database; the message names it."""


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
    initial_rating: float | None = None  # the online rating it started at (None: its anchor, or DEFAULT_RATING)
    retired: str | None = None  # why it left the pool (a snapshot that cannot be loaded); None: in it

    @property
    def anchored(self) -> bool:
        return self.anchored_rating is not None

    @property
    def start_rating(self) -> float:
        if self.anchored:
            return self.anchored_rating
        return DEFAULT_RATING if self.initial_rating is None else self.initial_rating


@dataclass(frozen=True)
class StoredMatch:
    """One match as the league store keeps it (a row of its table), player A's score 1, 0.5 or 0."""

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
    version: int | None = None  # the learner's policy version (updates) whose weights played; None: not the learner

    def as_result(self) -> RatedGame:
        return RatedGame(self.player_a, self.player_b, self.score_a)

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
    """Players, matches and league state in ``path`` (created when missing); with ``readonly``, an
    existing store read without writing anything (:class:`StoreError` when it is missing, empty or
    not a league store)."""

    def __init__(self, path: str | Path, k_factor: float = 16.0, readonly: bool = False):
        self.path = Path(path)
        self.k_factor = k_factor
        self.readonly = readonly
        if readonly:
            self._db = _open_readonly(self.path)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # check_same_thread off: a Ray actor (collector=ray) runs its calls on threads of its own, one at a time.
            self._db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None, check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.executescript(_SCHEMA)
            for table, column, declaration in _ADDED:
                if column not in self._table_columns(table):
                    self._db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {declaration}")
        present = {t: self._table_columns(t) for t in ("players", "matches")}
        added = {column for table, column, _ in _ADDED if column not in present[table]}
        self._player_columns = ", ".join(c if c not in added else f"NULL AS {c}" for c in _PLAYER_COLUMNS.split(", "))
        self._match_columns = ", ".join(c if c not in added else f"NULL AS {c}" for c in _MATCH_COLUMNS.split(", "))

    def _table_columns(self, table: str) -> set[str]:
        return {row[1] for row in self._db.execute(f"PRAGMA table_info({table})").fetchall()}

    def close(self) -> None:
        self._db.close()

    def file(self, path: str) -> Path:
        """A player's file (a snapshot's weights) from its stored path: relative to the run directory (the
        store's). An older store's absolute path is read as the file of that name in this run's
        ``snapshots/`` where there is one, so a moved or copied run reads its own files."""
        stored = Path(path)
        if stored.is_absolute():
            own = self.path.parent / "snapshots" / stored.name
            return own if own.is_file() else stored
        return self.path.parent / stored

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
                   anchored_rating: float | None = None, meta: dict | None = None,
                   rating: float | None = None) -> PlayerRecord:
        """Register a player; registering an existing name again is an error
        (a snapshot is never altered), except for an identical behaviour tree.
        ``rating``: the online rating it starts at (a new snapshot: the learner's); default
        its anchor, else DEFAULT_RATING."""
        if kind not in PLAYER_KINDS:
            raise ValueError(f"player {name!r}: kind {kind!r}, expected one of {PLAYER_KINDS}")
        if anchored_rating is not None and rating is not None:
            raise ValueError(f"player {name!r}: an anchored player starts at its anchor; give no rating")
        start = anchored_rating if anchored_rating is not None else (DEFAULT_RATING if rating is None else rating)
        existing = self.player(name)
        if existing is not None:
            if existing.kind == kind and existing.anchored_rating == anchored_rating and kind in ("bt", "random"):
                return existing
            raise ValueError(f"player {name!r} is already registered (as {existing.kind}); players are never altered")
        with self._transaction():
            self._db.execute(
                "INSERT INTO players (name, kind, frames, parent, path, anchored_rating, rating, created, meta, "
                "initial_rating) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (name, kind, int(frames), parent, path, anchored_rating, start, time.time(),
                 json.dumps(meta or {}, sort_keys=True), None if anchored_rating is not None else start))
        return self.player(name)

    def retire(self, name: str, reason: str) -> None:
        """Take a player out of the pool (matchmaking skips it); its matches stay in the history."""
        with self._transaction():
            self._db.execute("UPDATE players SET retired = ? WHERE name = ?", (reason, name))

    def player(self, name: str) -> PlayerRecord | None:
        row = self._db.execute(f"SELECT {self._player_columns} FROM players WHERE name = ?", (name,)).fetchone()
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
        query = (f"SELECT {self._player_columns} FROM players"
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
                     frames: int, seed: int, purpose: str = "train", version: int | None = None) -> StoredMatch:
        """Store a match and move both online ratings (none for a player against itself), in one transaction.
        ``version``: the learner's policy version (its update count) whose weights played it."""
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
                "created, version) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (player_a, player_b, int(side_a), int(region), float(score_a), int(length), int(frames), int(seed),
                 purpose, time.time(), None if version is None else int(version)))
            if player_a != player_b:
                ra, rb = online_update(a.rating, b.rating, score_a, self.k_factor, a.anchored, b.anchored)
                self._db.execute("UPDATE players SET rating = ? WHERE name = ?", (ra, player_a))
                self._db.execute("UPDATE players SET rating = ? WHERE name = ?", (rb, player_b))
        return self.matches(where="id = ?", args=(cur.lastrowid,))[0]

    def matches(self, purpose: str | None = None, where: str | None = None, args: Iterable[Any] = (),
                last: int | None = None) -> list[StoredMatch]:
        """Matches in the order played (of ``purpose``, filtered by the SQL ``where`` with ``args``);
        with ``last``, only the latest that many."""
        clauses, params = [], list(args)
        if where:
            clauses.append(where)
        if purpose:
            clauses.append("purpose = ?")
            params.append(purpose)
        query = (f"SELECT {self._match_columns} FROM matches"
                 + (" WHERE " + " AND ".join(clauses) if clauses else ""))
        if last is not None:
            query = f"SELECT * FROM ({query} ORDER BY id DESC LIMIT {int(last)})"
        return [StoredMatch(*row) for row in self._db.execute(query + " ORDER BY id", params).fetchall()]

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
                                 {p.name: p.anchored_rating for p in players if p.anchored}, self.k_factor,
                                 initial={p.name: p.start_rating for p in players})
        return {p.name: replayed.get(p.name, p.start_rating) for p in players}

    def last_played(self) -> float | None:
        """When the latest match was stored (seconds since the epoch); None before the first."""
        return self._db.execute("SELECT MAX(created) FROM matches").fetchone()[0]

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
            self._db.execute("INSERT OR REPLACE INTO versions (version, updates, players, matches, facts) "
                             "VALUES (?, ?, ?, ?, ?)", (published.version, published.update, published.players,
                                                        published.matches, json.dumps(published.facts)))
        return published

    def mark(self, update: int) -> Published | None:
        """The first version published at ``update``: what the league held when the run's checkpoint of
        that update was written (the training loop publishes before it checkpoints); None if none was."""
        row = self._db.execute("SELECT version, updates, players, matches, facts FROM versions WHERE updates = ? "
                               "ORDER BY version LIMIT 1", (int(update),)).fetchone()
        return None if row is None else Published(row[0], row[1], row[2], row[3], json.loads(row[4]))

    def cut_back(self, mark: Published) -> tuple[list[StoredMatch], list[PlayerRecord]]:
        """Back to ``mark``, in one transaction: the matches, players and published versions written after
        it are deleted, it is the latest version again, the state it published (the curriculum's stage) is
        restored and the online ratings are the replay of the history left. Returns the (matches, players)
        deleted, for the caller to log and to remove the deleted snapshots' files."""
        matches = self.matches(where="id > ?", args=(mark.matches,))
        players = [p for p in self.players() if self.player_id(p.name) > mark.players]
        with self._transaction():
            self._db.execute("DELETE FROM matches WHERE id > ?", (mark.matches,))
            self._db.execute("DELETE FROM players WHERE rowid > ?", (mark.players,))
            # the versions of the dropped part go too: a later resume must find this branch's marks
            self._db.execute("DELETE FROM versions WHERE version > ?", (mark.version,))
            if mark.version > 0:
                self._set_state(PUBLISHED, asdict(mark))
            else:
                self._db.execute("DELETE FROM state WHERE key = ?", (PUBLISHED,))
            for key, value in mark.facts.items():
                self._set_state(key, value)
            for name, rating in self.replayed_ratings().items():
                self._db.execute("UPDATE players SET rating = ? WHERE name = ?", (rating, name))
        return matches, players

    def published(self) -> Published | None:
        """The latest published version; None before the first."""
        value = self.get_state(PUBLISHED)
        return None if value is None else Published(**value)


def _player(row) -> PlayerRecord:
    name, kind, frames, parent, path, anchored, rating, meta, initial, retired = row
    return PlayerRecord(name, kind, frames, parent, path, anchored, rating, json.loads(meta), initial, retired)


def _open_readonly(path: Path) -> sqlite3.Connection:
    """A read-only connection to an existing league store; StoreError, in one line naming the file, if it
    is missing, empty or not a league database."""
    if not path.is_file():
        raise StoreError(f"{path}: no such league store (a league run writes RUN_DIR/league.db)")
    if path.stat().st_size == 0:
        raise StoreError(f"{path} is empty (0 bytes), not a league store")
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0, isolation_level=None,
                             check_same_thread=False)
        tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    except sqlite3.DatabaseError as err:
        raise StoreError(f"{path} is not a league store ({err})") from None
    missing = sorted({"players", "matches", "state"} - tables)
    if missing:
        db.close()
        raise StoreError(f"{path} is not a league store (no table {', '.join(missing)})")
    return db


def win_rate(matches: Iterable[StoredMatch], player: str, opponent: str | None = None,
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
