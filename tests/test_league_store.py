"""The league store: players and matches persist, survive a kill, and readers see a live run."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from league.report import leaderboard, report
from league.store import LeagueStore, win_rate


def fill(store, n=30):
    store.add_player("bt_easy", "bt", anchored_rating=800.0)
    store.add_player("learner", "learner")
    for i in range(n):
        store.record_match("learner", "bt_easy", 1.0 if i % 3 else 0.0, side_a=i % 2, region=i % 8, length=100 + i,
                           frames=10 * i, seed=i)


def test_players_matches_and_online_ratings_persist(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        fill(store)
        ratings = {p.name: p.rating for p in store.players()}
        assert ratings["bt_easy"] == 800.0 and ratings["learner"] != 1000.0
    with LeagueStore(tmp_path / "league.db") as again:
        assert {p.name: p.rating for p in again.players()} == ratings
        assert len(again.matches()) == 30
        rate, games = win_rate(again.matches(), "learner", "bt_easy")
        assert games == 30 and rate == pytest.approx(20 / 30)


def test_a_snapshot_is_never_altered_and_unknown_players_are_refused(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        store.add_player("snap_1", "snapshot", frames=100, parent="learner")
        with pytest.raises(ValueError, match="already registered"):
            store.add_player("snap_1", "snapshot", frames=200)
        with pytest.raises(ValueError, match="unknown player 'ghost'"):
            store.record_match("snap_1", "ghost", 1.0, side_a=0, region=0, length=1, frames=0, seed=0)
        with pytest.raises(ValueError, match="kind 'wizard'"):
            store.add_player("x", "wizard")


WRITER = textwrap.dedent("""
    import sys
    from league.store import LeagueStore
    store = LeagueStore(sys.argv[1])
    store.add_player("bt_easy", "bt", anchored_rating=800.0)
    store.add_player("learner", "learner")
    print("ready", flush=True)
    i = 0
    while True:
        store.record_match("learner", "bt_easy", float(i % 2), side_a=0, region=0, length=1, frames=i, seed=i)
        i += 1
""")


def test_a_run_killed_mid_write_leaves_a_database_that_opens(tmp_path):
    db = tmp_path / "league.db"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(db)], stdout=subprocess.PIPE, text=True,
                            cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(1.0)
    # a reader sees the live run
    with LeagueStore(db) as reader:
        assert len(reader.matches()) > 0
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    with LeagueStore(db) as store:
        matches = store.matches()
        assert len(matches) > 0
        # every committed match moved the online ratings: replaying them gives the stored rating
        from league.elo import online_update
        r, b = 1000.0, 800.0
        for m in matches:
            r, b = online_update(r, b, m.score_a, store.k_factor, False, True)
        assert store.player("learner").rating == pytest.approx(r)


def test_report_writes_the_leaderboard_and_the_picture(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        fill(store)
        store.add_player("snap_1", "snapshot", frames=500)
        for i in range(10):
            store.record_match("snap_1", "bt_easy", 1.0, side_a=0, region=i % 8, length=1, frames=500, seed=i)
    rows = report(tmp_path, bootstrap=30)
    assert [r.player.name for r in rows][0] == "snap_1"
    text = (tmp_path / "leaderboard.md").read_text()
    assert "| snap_1 | snapshot |" in text and "vs bt_easy" in text and "100%" in text
    assert (tmp_path / "elo.png").stat().st_size > 1000


def test_leaderboard_counts_wins_draws_and_losses():
    from league.store import StoredMatch, PlayerRecord
    players = [PlayerRecord("a", "learner", 0, None, None, None, 1000, {}),
               PlayerRecord("b", "bt", 0, None, None, 900.0, 900, {})]
    matches = [StoredMatch(i, "a", "b", 0, 0, s, 1, 0, i, "eval") for i, s in enumerate([1.0, 0.5, 0.0, 1.0])]
    row = next(r for r in leaderboard(players, matches, bootstrap=0) if r.player.name == "a")
    assert (row.wins, row.draws, row.losses) == (2, 1, 1) and row.vs_bt["b"] == pytest.approx(0.625)


def test_a_mirror_match_is_kept_in_the_history_and_moves_no_rating(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        fill(store, 6)
        before = store.player("learner").rating
        m = store.record_match("learner", "learner", 1.0, side_a=0, region=3, length=9, frames=70, seed=6)
        assert not m.rated and store.player("learner").rating == before
        assert store.matches(last=1) == [m] and len(store.matches()) == 7
        rows = {r.player.name: r for r in leaderboard(store.players(), store.matches(), bootstrap=0)}
        assert rows["learner"].games == 6


def test_the_stored_online_ratings_are_the_replay_of_the_history(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        fill(store, 20)
        store.add_player("snap-1", "snapshot")
        store.record_match("snap-1", "learner", 0.5, side_a=1, region=0, length=5, frames=1, seed=1)
        store.record_match("learner", "learner", 0.0, side_a=1, region=0, length=5, frames=1, seed=2)
        assert store.replayed_ratings() == {p.name: p.rating for p in store.players()}


def test_a_published_version_marks_the_players_and_matches_written_before_it(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        assert store.published() is None
        fill(store, 5)
        first = store.publish(3, curriculum_level="bt_easy")
        store.add_player("snap-1", "snapshot")
        store.record_match("learner", "snap-1", 1.0, side_a=0, region=0, length=1, frames=0, seed=0)
        assert (first.version, first.update, first.matches, first.facts) == (1, 3, 5, {"curriculum_level": "bt_easy"})
        assert [p.name for p in store.players(through=first.players)] == ["bt_easy", "learner"]
        assert store.published() == first
        second = store.publish(4)
        assert (second.version, second.matches) == (2, 6) and store.published() == second
        assert [p.name for p in store.players(kind="snapshot", through=second.players)] == ["snap-1"]
