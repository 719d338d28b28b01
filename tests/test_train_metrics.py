"""What a run tells its console (league/train/metrics.py): the summary line every few updates, and
log lines printed above the live bar on a terminal, never glued onto it."""

from __future__ import annotations

import logging
import os
import pty
import re
import subprocess
import sys
import time
from pathlib import Path

from envs.sim import REWARD_TERMS
from league.train.metrics import ELO_TAG, TrainingMatch, Speed, TrainingLog
from league.matchmaking import BT, MIRROR
from league.train.ppo import UpdateStats

ROOT = Path(__file__).resolve().parents[1]


def _match(kind: int, outcome: int, episode_return: float) -> TrainingMatch:
    return TrainingMatch(opponent_kind=kind, opponent_id=0, region=0, learner_slot=0, seed=0, steps=100, outcome=outcome,
                       episode_return=episode_return, reward_terms=(0.0,) * len(REWARD_TERMS), shots=0, hits=0, navmesh_steps=0)


def _stats() -> UpdateStats:
    return UpdateStats(loss_objective=0.0, loss_critic=0.0, loss_entropy=0.0, entropy=7.5, kl_approx=0.01,
                       clip_fraction=0.0, grad_norm=0.0, explained_variance=0.0, head_entropy={}, learning_rate=1e-3,
                       samples=10)


def test_every_console_every_updates_a_line_gives_the_rolling_return_win_rates_by_kind_and_elo(tmp_path, caplog):
    log = TrainingLog(tmp_path, 10_000, tensorboard=False, progress_bar=False, console_every=2)
    speed = Speed(collect=1000.0, learn=500.0, total=300.0)
    with caplog.at_level(logging.INFO, logger="league.train.metrics"):
        log.update(256, 1, _stats(), speed, [])
        log.update(512, 2, _stats(), speed, [])
        log.scalar(ELO_TAG, 1034.4, 512)  # the league's scalar, after the update's matches
        log.update(768, 3, _stats(), speed, [_match(BT, 1, 10.0), _match(BT, -1, -20.0), _match(MIRROR, 0, 4.0)])
        log.update(1024, 4, _stats(), speed, [_match(BT, 1, 2.0)])
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2  # updates 2 and 4
    assert lines[0].startswith("update 2, 512 frames, 300 frames/s, no match finished yet")
    assert lines[1].startswith("update 4, 1,024 frames, 300 frames/s, return -1.00 (last 4 matches), "
                               "wins: mirror 0% bt 67%, Elo 1034")
    log.close()


def test_on_a_terminal_log_lines_print_above_the_live_bar(tmp_path):
    leader, follower = pty.openpty()
    run = subprocess.Popen([sys.executable, "-m", "league.run", "+experiment=smoke", "model=small",
                            "collector.total_frames=768", f"hydra.run.dir={tmp_path / 'run'}"], cwd=ROOT,
                           stdin=follower, stdout=follower, stderr=follower, env={**os.environ, "COLUMNS": "160"})
    os.close(follower)
    chunks, deadline = [], time.monotonic() + 180
    while time.monotonic() < deadline:
        try:
            chunk = os.read(leader, 65536)
        except OSError:  # the run has closed the terminal
            break
        if not chunk:
            break
        chunks.append(chunk)
    assert run.wait(timeout=60) == 0
    os.close(leader)
    screen = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", b"".join(chunks).decode(errors="replace"))
    lines = re.split(r"[\r\n]+", screen)
    bar = [line for line in lines if "/768 frames" in line]
    assert bar and any("update 3, 768 frames" in line for line in lines)  # the bar and the summary line
    assert not [line for line in bar if "INFO" in line]  # no log line glued onto the bar
    assert "run directory:" in screen
