"""The leaderboard (league.report): every match counts for the policy version that played it, the report
of a young run never crashes, the store is only read, and the columns, superiority, payoff and chart."""

from __future__ import annotations

import hashlib
import math
import sqlite3

import numpy as np
import pytest

from league.elo import bootstrap_ratings, expected_score, fit_ratings, interval
from league.report import board, credited, leaderboard, main, markdown, plot_ratings, report
from league.store import LeagueStore, StoredMatch, PlayerRecord

BT = {"bt_easy": 800.0, "bt_medium": 1000.0, "bt_hard": 1200.0}


def rising_league(seed: int, every: int = 10, snapshots: int = 10, per_update: int = 6):
    """A learner whose true strength rises from 700 to 1675 over ``every * snapshots`` updates, a snapshot
    every ``every`` updates, each update's matches against the BT levels and its past snapshots, as a
    league stores them (the learner's side named ``learner``, with the version that played)."""
    rng = np.random.default_rng(seed)
    last = every * snapshots
    true = {name: rating for name, rating in BT.items()}
    players = [PlayerRecord("learner", "learner", 0, None, None, None, 1000.0, {})]
    players += [PlayerRecord(n, "bt", 0, None, None, r, r, {}) for n, r in BT.items()]
    matches, pool = [], []
    for version in range(last):
        if version and version % every == 0:
            name = f"snap-{version}"
            players.append(PlayerRecord(name, "snapshot", 100 * version, "learner", None, None, 1000.0,
                                        {"version": version}))
            pool.append(name)
            true[name] = 700 + 975 * version / last
        for _ in range(per_update):
            opponent = pool[rng.integers(len(pool))] if pool and rng.random() < 0.6 else list(BT)[rng.integers(3)]
            won = rng.random() < expected_score(700 + 975 * version / last, true[opponent])
            matches.append(StoredMatch(len(matches) + 1, "learner", opponent, 0, 0, float(won), 1, 100 * version,
                                       len(matches), "train", version))
    true["snap-100"] = 1675.0  # taken at the end: it plays no match as itself
    players.append(PlayerRecord("snap-100", "snapshot", 100 * last, "learner", None, None, 1000.0,
                                {"version": last}))
    return players, matches, {n: r for n, r in true.items() if n.startswith("snap-")}


def test_snapshot_ratings_recover_rising_true_strengths_when_each_match_counts_for_the_version_that_played():
    covered = trials = 0
    for seed in range(5):
        players, matches, true = rising_league(seed)
        games = [m.as_result() for m in credited(players, matches) if m.rated]
        fit = fit_ratings(games, BT)
        samples = bootstrap_ratings(games, BT, samples=100, seed=seed)
        for name, strength in true.items():
            low, high = interval(samples[name])
            trials += 1
            covered += min(low, fit[name]) <= strength <= max(high, fit[name])
        assert np.corrcoef([fit[n] for n in true], list(true.values()))[0, 1] > 0.9  # the rise is seen
    assert covered / trials >= 0.9


def test_a_learner_match_counts_for_the_nearest_snapshot_and_the_newest_versions_for_the_learner():
    players = [PlayerRecord("learner", "learner", 0, None, None, None, 1000.0, {}),
               PlayerRecord("bt_easy", "bt", 0, None, None, 800.0, 800.0, {})]
    players += [PlayerRecord(f"snap-{v}", "snapshot", v, "learner", None, None, 1000.0, {}) for v in (10, 20)]
    matches = [StoredMatch(v, "learner", "bt_easy", 0, 0, 1.0, 1, v, v, "train", v) for v in (0, 14, 15, 24, 25)]
    matches.append(StoredMatch(99, "learner", "learner", 0, 0, 1.0, 1, 30, 99, "train", 30))  # mirror
    assert [m.player_a for m in credited(players, matches)] == [
        "snap-10", "snap-10", "snap-20", "snap-20", "learner", "learner"]
    assert not credited(players, matches)[-1].rated


def short_run_matches():
    """What a young league stores, match by match: a first loss to bt_hard, then the rest of a short run."""
    yield "learner", "bt_hard", 0.0, 0
    yield "learner", "learner", 1.0, 0  # mirror
    yield "learner", "bt_easy", 0.5, 1
    yield "snap-2", None, None, None  # a snapshot is taken
    for i in range(12):
        opponent = ("snap-2", "bt_medium", "bt_hard", "bt_easy")[i % 4]
        yield "learner", opponent, (1.0, 0.0, 0.5)[i % 3], 2 + i // 4
    for level in ("bt_easy", "bt_medium", "bt_hard"):
        yield "snap-2", level, 1.0, None


def test_a_report_after_every_match_of_a_short_run_never_crashes(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        store.add_player("learner", "learner")
        for name, rating in BT.items():
            store.add_player(name, "bt", anchored_rating=rating)
        for i, (a, b, score, version) in enumerate(short_run_matches()):
            if b is None:
                store.add_player(a, "snapshot", frames=512, parent="learner", meta={"version": 2})
                continue
            store.record_match(a, b, score, side_a=i % 2, region=i % 8, length=9, frames=256 * i, seed=i,
                               version=version)
            rows = report(tmp_path, bootstrap=10, min_games=1)
            for r in rows:
                assert r.games == 0 or r.low <= r.rating <= r.high, r
    assert (tmp_path / "elo.png").is_file() and (tmp_path / "payoff.png").is_file()


def test_a_young_run_with_one_loss_to_bt_hard_gets_an_interval_around_its_rating(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        store.add_player("learner", "learner")
        store.add_player("bt_hard", "bt", anchored_rating=1200.0)
        store.record_match("learner", "bt_hard", 0.0, side_a=0, region=0, length=9, frames=256, seed=0, version=0)
    row = next(r for r in report(tmp_path, bootstrap=50, min_games=1) if r.player.name == "learner")
    assert row.low <= row.rating <= row.high and row.rating < 1200.0


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("content, says", [
    (None, "no such league store"),
    (b"", "is empty (0 bytes)"),
    (b"this is not a database, just some bytes " * 100, "is not a league store"),
])
def test_a_missing_empty_or_corrupt_store_is_one_line_naming_the_file_and_exit_status_2(tmp_path, capsys,
                                                                                          content, says):
    db = tmp_path / "league.db"
    if content is not None:
        db.write_bytes(content)
    with pytest.raises(SystemExit) as exit_:
        main([str(tmp_path)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(db) in err and says in err
    assert (content is None and not db.exists()) or db.read_bytes() == content  # nothing written into it
    assert not (tmp_path / "league.db-wal").exists()


def test_a_store_of_another_program_is_refused(tmp_path, capsys):
    with sqlite3.connect(tmp_path / "league.db") as other:
        other.execute("CREATE TABLE notes (text TEXT)")
    with pytest.raises(SystemExit):
        main([str(tmp_path)])
    assert "no table matches, players, state" in capsys.readouterr().err


def test_the_report_reads_the_store_without_writing_it(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        store.add_player("learner", "learner")
        store.add_player("bt_easy", "bt", anchored_rating=800.0)
        for i in range(5):
            store.record_match("learner", "bt_easy", 1.0, side_a=0, region=0, length=1, frames=i, seed=i, version=0)
    before = _digest(tmp_path / "league.db")
    (tmp_path / "league.db").chmod(0o444)
    try:
        report(tmp_path, bootstrap=5)
    finally:
        (tmp_path / "league.db").chmod(0o644)
    assert _digest(tmp_path / "league.db") == before


def test_an_older_store_without_versions_reads_read_only_and_gains_the_columns_when_written(tmp_path):
    db = tmp_path / "league.db"
    with sqlite3.connect(db) as old:  # the first schema: no version, initial_rating, retired, versions table
        old.executescript("""
            CREATE TABLE players (name TEXT PRIMARY KEY, kind TEXT NOT NULL, frames INTEGER NOT NULL DEFAULT 0,
                parent TEXT, path TEXT, anchored_rating REAL, rating REAL NOT NULL, created REAL NOT NULL,
                meta TEXT NOT NULL DEFAULT '{}');
            CREATE TABLE matches (id INTEGER PRIMARY KEY AUTOINCREMENT, player_a TEXT NOT NULL, player_b TEXT NOT NULL,
                side_a INTEGER NOT NULL, region INTEGER NOT NULL, score_a REAL NOT NULL, length INTEGER NOT NULL,
                frames INTEGER NOT NULL, seed INTEGER NOT NULL, purpose TEXT NOT NULL, created REAL NOT NULL);
            CREATE TABLE state (key TEXT PRIMARY KEY, value TEXT NOT NULL);
            INSERT INTO players VALUES ('learner', 'learner', 0, NULL, NULL, NULL, 1010, 0, '{}');
            INSERT INTO players VALUES ('bt_easy', 'bt', 0, NULL, NULL, 800, 800, 0, '{}');
            INSERT INTO matches VALUES (1, 'learner', 'bt_easy', 0, 0, 1.0, 5, 10, 1, 'train', 0);
        """)
    with LeagueStore(db, readonly=True) as store:
        assert store.matches()[0].version is None and store.player("learner").start_rating == 1000.0
    assert {r.player.name: r.games for r in report(tmp_path, bootstrap=0)} == {"learner": 1, "bt_easy": 1}
    with LeagueStore(db) as store:
        store.record_match("learner", "bt_easy", 0.0, side_a=0, region=0, length=5, frames=20, seed=2, version=3)
        assert [m.version for m in store.matches()] == [None, 3]


def long_league(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        store.add_player("learner", "learner")
        for name, rating in BT.items():
            store.add_player(name, "bt", anchored_rating=rating)
        name = "snap-40-a-long-name-that-a-narrow-table-would-cut"
        store.add_player("snap-20", "snapshot", frames=20_000, meta={"version": 20})
        store.add_player(name, "snapshot", frames=40_000, meta={"version": 40})
        rng = np.random.default_rng(0)
        for i in range(360):
            version = i // 6
            opponent = ("bt_easy", "bt_medium", "bt_hard", "snap-20")[i % 4]
            strength = 900 + 10 * version
            p = expected_score(strength, {**BT, "snap-20": 1100.0}[opponent])
            u = rng.random()
            store.record_match("learner", opponent, 1.0 if u < p - 0.05 else (0.5 if u < p + 0.05 else 0.0),
                               side_a=i % 2, region=i % 8, length=9, frames=1000 * version, seed=i, version=version)
            if i % 10 == 0:
                store.record_match("learner", "learner", 0.5, side_a=0, region=0, length=9, frames=1000 * version,
                                   seed=10_000 + i, version=version)
        store.add_player("snap-never-played", "snapshot", frames=50_000)  # no version: no match credited to it
    return name


def test_the_leaderboard_has_the_rating_lists_columns_superiority_payoff_and_legend(tmp_path, capsys):
    long_name = long_league(tmp_path)
    main([str(tmp_path), "--bootstrap", "40", "--min-games", "20"])
    printed = capsys.readouterr().out
    text = (tmp_path / "leaderboard.md").read_text()
    first = text.splitlines()[0]
    assert "59,000 frames" in first and "396 matches (9% mirror" in first and "last match 20" in first
    for column in ("Elo", "95% interval", "games", "score", "draws", "avg opp", "vs bt_easy W/D/L",
                   "vs bt_hard W/D/L", "frames"):
        assert f" {column} |" in text
    row = next(line for line in text.splitlines() if line.startswith("| snap-20 |"))
    assert "20,000" in row and "+" in row and "/ -" in row
    assert "| snap-never-played | snapshot | unrated |" in text
    assert "## Likelihood of superiority" in text and f"| snap-20 | {long_name} |" in text
    assert "## Payoff" in text and "a draw 0.5" in text and "-25" in text
    assert long_name in printed and "…" not in printed  # names are never cut


def test_superiority_and_payoff_follow_the_matches(tmp_path):
    long_league(tmp_path)
    with LeagueStore(tmp_path / "league.db", readonly=True) as store:
        b = board(store.players(), store.matches(), bootstrap=60)
    (older, newer, los), *_ = b.superiority()
    assert older == "snap-20" and los > 0.9  # 200 Elo of progress between them
    assert ("bt_hard", "bt_easy") not in b.payoff  # the levels never met here
    assert all(0.0 <= s <= 1.0 and n > 0 for s, n in b.payoff.values())
    assert all(math.isclose(s + b.payoff[o, p][0], 1.0) and n == b.payoff[o, p][1]
               for (p, o), (s, n) in b.payoff.items())
    games_vs_hard = sum(n for (p, o), (_, n) in b.payoff.items() if o == "bt_hard")
    assert games_vs_hard == 90  # every fourth of the 360 rated matches


def test_the_chart_draws_snapshots_at_their_frames_the_learner_apart_and_no_unplayed_player(tmp_path):
    long_league(tmp_path)
    with LeagueStore(tmp_path / "league.db", readonly=True) as store:
        rows = leaderboard(store.players(), store.matches(), bootstrap=20)
    drawn = plot_ratings(rows, tmp_path / "elo.png")
    assert "snap-never-played" not in drawn["snapshots"] and drawn["snapshots"][0] == "snap-20"
    assert drawn["bands"] == sorted(drawn["bands"], key=lambda n: -BT[n]) and set(drawn["bands"]) == set(BT)
    learner = next(r for r in rows if r.player.name == "learner")
    assert drawn["learner"] == ["learner"] and learner.frames == 59_000  # at its real frames, not 0


def test_a_player_above_every_bt_level_is_reported_by_its_lower_bound():
    players = [PlayerRecord("learner", "learner", 0, None, None, None, 1000.0, {})]
    players += [PlayerRecord(n, "bt", 0, None, None, r, r, {}) for n, r in BT.items()]
    matches = [StoredMatch(i, "learner", "bt_hard", 0, 0, 1.0 if i % 10 else 0.0, 1, 0, i, "eval", 0)
               for i in range(60)]
    b = board(players, matches, bootstrap=50)
    learner = next(r for r in b.rows if r.player.name == "learner")
    assert learner.lower_bound and learner.rating > 1200.0 and learner.low < learner.rating
    assert f"| learner | learner | >= {learner.low:.0f} |" in markdown(b)
