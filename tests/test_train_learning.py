"""Learning (slow, a few minutes on 2 cores each): on the small arena against a
fixed easy opponent (uniformly random legal actions), PPO raises the win rate of
the policy it starts from by a clear, statistically meaningful margin, measured
on evaluation matches apart from training; and the asynchronous mode learns no
worse than the synchronous one in the same wall-clock time."""

from __future__ import annotations

import math
import threading
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from league.train.checkpoints import list_checkpoints, read_checkpoint
from league.evaluate import evaluate_policy
from league.match import MatchResults
from league.train.config import register_schema, to_train_config
from league.train.loop import train
from models.policy import build_policy

CONF = Path(__file__).resolve().parents[1] / "conf"
MATCHES = 200  # evaluation matches before and after


def _z(before: MatchResults, after: MatchResults) -> float:
    """Two-proportion z statistic of the win rates (pooled)."""
    p = (before.wins + after.wins) / (before.matches + after.matches)
    se = math.sqrt(p * (1 - p) * (1 / before.matches + 1 / after.matches))
    return (after.win_rate - before.win_rate) / se


def _config(*overrides: str):
    register_schema()
    OmegaConf.register_new_resolver("resume_or", lambda resume, fresh: resume if resume else fresh, replace=True)
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            "env=small", "model=small", "league=random", "algo=fast", "collector=sync",
            "collector.steps_per_batch=64", "threads=1", "logger.tensorboard=false", "logger.progress_bar=false",
            *overrides])
    return to_train_config(cfg)


def _trained(config, run_dir: Path):
    policy = build_policy(config.model)
    policy.networks.load_state_dict(read_checkpoint(list_checkpoints(run_dir / "checkpoints")[-1])["networks"])
    return policy


@pytest.mark.slow
def test_training_against_a_random_player_raises_the_win_rate_clearly(tmp_path):
    config = _config("collector.workers=0", "collector.total_frames=120000")
    torch.set_num_threads(1)
    torch.manual_seed(config.seed)  # the initialisation train() starts from
    policy = build_policy(config.model)
    opponent = "random"
    before = evaluate_policy(policy, config.env, opponent, MATCHES, lanes=20, seed=1234)

    train(config, tmp_path)
    state = read_checkpoint(list_checkpoints(tmp_path / "checkpoints")[-1])
    policy.networks.load_state_dict(state["networks"])
    after = evaluate_policy(policy, config.env, opponent, MATCHES, lanes=20, seed=1234)

    low, _ = after.wilson_interval()
    _, high = before.wilson_interval()
    assert after.win_rate - before.win_rate >= 0.15, (before, after)
    assert _z(before, after) > 3.3, (before, after)  # one-sided p < 0.0005
    assert low > high, (before.wilson_interval(), after.wilson_interval())


BUDGET_S = 150.0  # wall-clock seconds of training for each mode


@pytest.mark.slow
def test_async_learns_no_worse_than_sync_in_the_same_wall_clock_time(tmp_path):
    """Both with one worker on the 2 cores; sync takes turns collecting and learning, async does
    both at once (V-trace over the lag). Same seeds, hyper-parameters and evaluation matches."""
    opponent = "random"
    results = {}
    for mode in ("sync", "async"):
        config = _config("collector.workers=1", "collector.total_frames=100000000", f"algo.mode={mode}")
        stop = threading.Event()
        timer = threading.Timer(BUDGET_S, stop.set)
        timer.start()
        try:
            counters = train(config, tmp_path / mode, stop=stop)
        finally:
            timer.cancel()
        results[mode] = (counters.frames, evaluate_policy(_trained(config, tmp_path / mode), config.env, opponent, MATCHES,
                                                   lanes=20, seed=1234))
    (sync_frames, sync), (async_frames, asynchronous) = results["sync"], results["async"]
    assert async_frames > sync_frames, results  # the point of the mode: more frames in the same time
    assert asynchronous.win_rate >= 0.3, results  # it learned (the initial policy wins about 1 in 8)
    # No worse: within two standard errors of the difference (about 0.1 at 200 matches each).
    se = math.sqrt(sync.win_rate * (1 - sync.win_rate) / sync.matches
                   + asynchronous.win_rate * (1 - asynchronous.win_rate) / asynchronous.matches)
    assert asynchronous.win_rate >= sync.win_rate - 2 * max(se, 0.02), results


@pytest.mark.slow
def test_five_minutes_of_quickstart_beat_bt_static_at_80_percent(tmp_path):
    """The default first run (+experiment=quickstart: the curriculum from a still, pinged target onward)
    trained for 5 minutes on this machine beats bt_static in 80% of 96 evaluation matches in its own
    arena, without the curriculum's help (benchmarks/learning.py measures the same at any budget)."""
    import os
    import subprocess
    import sys

    from envs.config import make_config
    from league.evaluate import run_config

    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-m", "league.run", "+experiment=quickstart", "time_limit_minutes=5",
                    f"hydra.run.dir={tmp_path}", "logger.progress_bar=false", "logger.tensorboard=false"],
                   cwd=root, check=True, timeout=900, env={**os.environ, "OMP_NUM_THREADS": "1"},
                   stdout=subprocess.DEVNULL)
    config = run_config(tmp_path)
    torch.set_num_threads(1)
    result = evaluate_policy(_trained(config, tmp_path), make_config(config.env), "bt_static",
                      96, lanes=16, seed=10_000, opponent_nsrl=config.league.opponent_nsrl)
    assert result.win_rate >= 0.8, result
