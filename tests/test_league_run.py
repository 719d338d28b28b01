"""The league end to end: ``python -m league.run +experiment=selfplay scale=smoke`` in a
subprocess takes snapshots, plays them and the BT levels in several regions through the
league store's matchmaking, and ``league.report`` lists them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from league.report import report
from league.store import LeagueStore

ROOT = Path(__file__).resolve().parents[1]


def test_the_selfplay_league_plays_snapshots_and_bt_levels_in_several_regions(tmp_path):
    run_dir = tmp_path / "run"
    # shorter matches than the smoke scale's 200 steps: more of them, so every kind is drawn
    result = subprocess.run([sys.executable, "-m", "league.run", "+experiment=selfplay", "scale=smoke",
                             "env.max_steps=50", f"hydra.run.dir={run_dir}"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:]
    with LeagueStore(run_dir / "league.db") as store:
        players = {p.name: p for p in store.players()}
        matches = store.matches(purpose="train")
    snapshots = [p for p in players.values() if p.kind == "snapshot"]
    assert len(snapshots) >= 2
    assert all(Path(p.path).is_file() and p.parent == "learner" and p.frames > 0 for p in snapshots)
    assert {p.name: p.anchored_rating for p in players.values() if p.kind == "bt"} == {
        "bt_easy": 800.0, "bt_medium": 1000.0, "bt_hard": 1200.0}
    assert all(m.player_a == "learner" for m in matches)
    against = {players[m.player_b].kind for m in matches}
    assert {"snapshot", "bt"} <= against
    assert len({m.region for m in matches}) > 1
    rows = {r.player.name: r for r in report(run_dir, bootstrap=20)}
    assert set(rows) == set(players)
    played = {m.player_b for m in matches}
    assert all(rows[name].games > 0 for name in played)
    assert rows["learner"].games == len(matches)
    assert (run_dir / "leaderboard.md").is_file() and (run_dir / "elo.png").is_file()
