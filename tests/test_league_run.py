"""The league end to end, ``python -m league.run`` in a subprocess:

- ``+experiment=selfplay scale=smoke`` takes snapshots, plays them and the BT levels in several regions
  through the league store's matchmaking, records every match (mirror ones too), writes the league's
  tensorboard scalars, and ``league.report`` lists them;
- ``+experiment=bt_curriculum`` moves up the BT levels on evaluation rounds;
- two runs of one seed play the same matchups;
- a league run killed with SIGKILL at several moments and resumed plays every match once, leaves no
  snapshot of a lost branch, and its counters equal the store;
- a moved run directory with a truncated snapshot resumes, retires the snapshot, finishes and reports.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from league.elo import BT_ANCHORS
from league.report import board, fitted_ratings, plot_ratings, report
from league.store import LeagueStore

ROOT = Path(__file__).resolve().parents[1]
# shorter matches than the smoke scale's 200 steps: more of them, so every kind is drawn
SMOKE = ["scale=smoke", "env.max_steps=50", "logger.progress_bar=false"]


def league_run(*args: str) -> list[str]:
    return [sys.executable, "-m", "league.run", *args]


def finish(command: list[str], timeout: float = 240) -> None:
    result = subprocess.run(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            timeout=timeout)
    assert result.returncode == 0, result.stdout[-3000:]


def scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir / "tensorboard"), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def test_the_selfplay_league_plays_snapshots_and_bt_levels_in_several_regions(tmp_path):
    run_dir = tmp_path / "run"
    finish(league_run("+experiment=selfplay", *SMOKE, f"hydra.run.dir={run_dir}"))
    with LeagueStore(run_dir / "league.db") as store:
        players = {p.name: p for p in store.players()}
        matches = store.matches(purpose="train")
        published = store.published()
    snapshots = [p for p in players.values() if p.kind == "snapshot"]
    assert len(snapshots) >= 2
    assert all(not Path(p.path).is_absolute() and (run_dir / p.path).is_file() and p.parent == "learner"
               and p.frames > 0 for p in snapshots)
    # one anchored level; the others rated from the calibration matches played before training
    assert {p.name: p.anchored_rating for p in players.values() if p.kind == "bt"} == {
        "bt_easy": None, "bt_medium": 1000.0, "bt_hard": None}
    with LeagueStore(run_dir / "league.db") as store:
        calibration = store.matches(purpose="calibration")
        snapshot_rounds = [m for m in store.matches(purpose="eval") if m.player_a.startswith("snap-")]
    assert len(calibration) == 3 * 8 and {m.frames for m in calibration} == {0}
    assert {(m.player_a, m.player_b) for m in snapshot_rounds} == {
        (p.name, bt) for p in snapshots for bt in BT_ANCHORS}  # every snapshot played every level
    assert all(m.player_a == "learner" and m.version is not None for m in matches)
    assert all(_acted_by_recent_weights(m) for m in matches)
    against = {players[m.player_b].kind for m in matches}
    assert against == {"learner", "snapshot", "bt"}  # the learner: mirror matches, recorded and unrated
    assert len({m.region for m in matches}) > 1
    assert published.update == 10 and published.matches == matches[-1].id
    rows = {r.player.name: r for r in report(run_dir, bootstrap=20)}
    assert set(rows) == set(players)
    assert all(rows[name].games > 0 for name in {m.player_b for m in matches if m.rated})
    assert all(rows[p.name].games > 0 for p in snapshots)
    assert rows["learner"].frames == matches[-1].frames  # the newest version, at its own frames
    assert all((run_dir / f).is_file() for f in ("leaderboard.md", "elo.png", "payoff.png"))
    # the report after every match of this short run: never a crash, every interval around its rating
    with LeagueStore(run_dir / "league.db", readonly=True) as store:
        history = store.matches()
    for k in range(1, len(history) + 1):
        young = board(list(players.values()), history[:k], bootstrap=3)
        assert all(r.games == 0 or r.low <= r.rating <= r.high for r in young.rows)
        if k % 25 == 1:
            plot_ratings(young.rows, run_dir / "young.png")
    logged = scalars(run_dir)
    assert [step for step, _ in logged["league/elo_online_learner"]] == [256 * u for u in range(1, 11)]
    assert logged["league/elo_online_learner"][-1][1] == pytest.approx(players["learner"].rating)
    assert [step for step, _ in logged["league/elo_fit_snapshot"]] == sorted(p.frames for p in snapshots)
    assert {"mix/kind_mirror", "mix/kind_snapshot", "mix/kind_bt", "mix/bt_easy"} <= set(logged)
    assert any(tag.startswith("mix/snap-") for tag in logged)
    assert any(tag.startswith("region/win_rate_") for tag in logged)


def test_the_bt_curriculum_moves_up_a_level_after_each_evaluation_round_that_passes(tmp_path):
    run_dir = tmp_path / "run"
    # threshold 0: every round passes, so the smoke run's five rounds (updates 2, 4, ..., 10) climb to the top
    finish(league_run("+experiment=bt_curriculum", *SMOKE, "league.curriculum_threshold=0.0",
                      "league.eval_matches=4", f"hydra.run.dir={run_dir}"))
    with LeagueStore(run_dir / "league.db") as store:
        evals = store.matches(purpose="eval", where="player_a = 'learner'")  # the curriculum's rounds
        train = store.matches(purpose="train")
        assert store.get_state("curriculum_stage") == 2
    rounds = [evals[i:i + 4] for i in range(0, len(evals), 4)]
    assert [{m.player_b for m in r} for r in rounds] == [{"bt_easy"}, {"bt_medium"}] + [{"bt_hard"}] * 3
    assert [r[0].frames for r in rounds] == [512, 1024, 1536, 2048, 2560]
    assert {m.player_b for m in train} <= {"bt_easy", "bt_medium", "bt_hard"}
    medium = [m.id for m in train if m.player_b == "bt_medium"]
    assert not medium or min(medium) > rounds[0][-1].id  # bt_medium only once the first round has passed
    logged = scalars(run_dir)
    assert [v for _, v in logged["curriculum/stage"]] == [0, 1, 1, 2, 2, 2, 2, 2, 2, 2]
    assert [step for step, _ in logged["curriculum/eval_win_rate"]] == [512, 1024, 1536, 2048, 2560]


@pytest.mark.slow
def test_two_league_runs_of_one_seed_play_the_same_matchups(tmp_path):
    histories = []
    for name in ("first", "second"):
        finish(league_run("+experiment=selfplay", *SMOKE, f"hydra.run.dir={tmp_path / name}"))
        with LeagueStore(tmp_path / name / "league.db") as store:
            histories.append([(m.player_b, m.region, m.side_a, m.seed, m.frames) for m in store.matches()])
    assert histories[0] == histories[1] and len({m[0] for m in histories[0]}) > 2


def _league(run_dir: Path) -> tuple[dict, list, dict, dict]:
    """(players without their online rating, matches, online ratings, replayed online ratings)."""
    with LeagueStore(run_dir / "league.db") as store:
        players = store.players()
        return ({p.name: (p.kind, p.frames, p.parent, p.path, p.anchored_rating, p.meta, p.retired) for p in players},
                store.matches(), {p.name: p.rating for p in players}, store.replayed_ratings())


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _checkpointed(run_dir: Path) -> int:
    """The update of the newest checkpoint (0: none yet)."""
    names = sorted((run_dir / "checkpoints").glob("update-*.pt"))
    return int(names[-1].stem.split("-")[1]) if names else 0


def _kill_when(command: list[str], run_dir: Path, log: Path, ready) -> None:
    """Start the run and SIGKILL it (with its workers) once ``ready(store)`` holds."""
    with open(log, "w") as out:
        run = subprocess.Popen(command, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while True:
            assert run.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline, "the moment to kill never came"
            if (run_dir / "league.db").exists():
                with LeagueStore(run_dir / "league.db") as store:
                    if ready(store):
                        break
            time.sleep(0.1)
    finally:
        os.killpg(run.pid, signal.SIGKILL)  # the run and its collector worker, at once
        run.wait()


def _assert_one_history(run_dir: Path, updates: int = 20) -> None:
    """Every match once, no lost branch, the run's counters equal to the store."""
    from league.train.checkpoints import load_latest

    players, matches, ratings, replayed = _league(run_dir)
    assert replayed == ratings  # every match moved the online ratings exactly once
    seeds = [(m.purpose, m.seed) for m in matches]
    assert len(set(seeds)) == len(seeds)  # no match played twice
    taken = {name: rec for name, rec in players.items() if rec[0] == "snapshot"}
    assert sorted(taken) == sorted(f"snap-{u}" for u in range(5, updates + 1, 5))
    assert all(rec[1] == 256 * int(name.split("-")[1]) and rec[5]["version"] == int(name.split("-")[1])
               for name, rec in taken.items())
    assert sorted(p.name for p in (run_dir / "snapshots").iterdir()) == sorted(f"{n}.pt" for n in taken)
    train = [m for m in matches if m.purpose == "train"]
    # no lost branch: the learner only ever played snapshots older than itself
    assert all(m.version >= taken[m.player_b][5]["version"] for m in train if m.player_b in taken)
    state, _ = load_latest(run_dir / "checkpoints")
    assert state["counters"]["updates"] == updates and state["counters"]["matches"] == len(train)
    assert all(_acted_by_recent_weights(m) for m in train)


def _acted_by_recent_weights(m) -> bool:
    """A training match recorded after update U (at 256 U frames) was played by the weights of an update
    before U, at most a couple old (a worker may start a batch before the newest weights reach it)."""
    recorded = m.frames // 256
    return recorded - 3 <= m.version <= recorded - 1


@pytest.mark.slow
def test_a_league_run_killed_at_several_moments_and_resumed_plays_every_match_once_with_no_lost_branch(tmp_path):
    run_dir = tmp_path / "run"
    # 20 updates, a snapshot every 5, a checkpoint every few updates: a kill often lands past the last one
    command = league_run("+experiment=selfplay", *SMOKE, "collector.total_frames=5120", "logger.checkpoint_seconds=3",
                         f"hydra.run.dir={run_dir}")
    resume = league_run(f"resume={run_dir}")
    # a kill just after the first snapshot (maybe before its checkpoint), one a few updates on, one right
    # after a resume has started playing
    _kill_when(command, run_dir, tmp_path / "1.log", lambda store: store.players(kind="snapshot"))
    _kill_when(resume, run_dir, tmp_path / "2.log", lambda store: len(store.players(kind="snapshot")) >= 2
               and (store.published().update if store.published() else 0) > _checkpointed(run_dir))
    first = len(_league(run_dir)[1])
    _kill_when(resume, run_dir, tmp_path / "3.log", lambda store: len(store.matches()) > first)
    kept = {n: _digest(run_dir / "snapshots" / f"{n}.pt") for n in _league(run_dir)[0] if n.startswith("snap-")
            if int(n.split("-")[1]) <= _checkpointed(run_dir)}
    finish(resume)
    _assert_one_history(run_dir)
    # the snapshots behind the last checkpoint were kept as they were
    assert {n: _digest(run_dir / "snapshots" / f"{n}.pt") for n in kept} == kept
    rows = {r.player.name: r.rating for r in report(run_dir, bootstrap=0)}
    assert rows == pytest.approx(fitted_ratings(_records(run_dir), _league(run_dir)[1]), nan_ok=True)


def _records(run_dir: Path):
    with LeagueStore(run_dir / "league.db") as store:
        return store.players()


@pytest.mark.slow
def test_a_moved_run_with_a_truncated_snapshot_resumes_retires_it_finishes_and_reports(tmp_path):
    run_dir = tmp_path / "run"
    command = league_run("+experiment=selfplay", *SMOKE, "collector.total_frames=5120", "logger.checkpoint_seconds=1",
                         f"hydra.run.dir={run_dir}")
    _kill_when(command, run_dir, tmp_path / "1.log", lambda store: _checkpointed(run_dir) >= 6)
    moved = tmp_path / "elsewhere" / "moved"
    moved.parent.mkdir()
    shutil.move(run_dir, moved)
    snap = moved / "snapshots" / "snap-5.pt"
    snap.write_bytes(snap.read_bytes()[:2048])  # a truncated write
    with open(tmp_path / "2.log", "w") as out:
        done = subprocess.run(league_run(f"resume={moved}"), cwd=ROOT, stdout=out, stderr=subprocess.STDOUT,
                              timeout=300)
    printed = (tmp_path / "2.log").read_text()
    assert done.returncode == 0, printed[-3000:]
    assert "snapshot snap-5 retired from the pool" in printed
    players, matches, _, _ = _league(moved)
    assert "unreadable" in players["snap-5"][6] and all(rec[6] is None for n, rec in players.items()
                                                        if n != "snap-5")
    resumed_at = max(m.id for m in matches if m.version is not None and m.version < 6)
    assert not [m for m in matches if m.id > resumed_at and m.player_b == "snap-5"]  # out of the pool
    assert all(not Path(rec[3]).is_absolute() for rec in players.values() if rec[3])
    assert not run_dir.exists()  # nothing was read from, or written to, the old place
    rows = {r.player.name: r for r in report(moved, bootstrap=10)}
    assert rows["snap-5"].player.retired and (moved / "leaderboard.md").is_file()
