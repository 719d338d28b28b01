"""Learning (slow, a few minutes on 2 cores): on the small arena against a fixed
easy opponent (uniformly random legal actions), PPO raises the win rate of the
policy it starts from by a clear, statistically meaningful margin, measured on
evaluation matches apart from training."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from league.train.checkpoints import list_checkpoints, read_checkpoint
from league.train.config import OpponentEntry, register_schema, to_train_config
from league.train.evaluate import Evaluation, evaluate
from league.train.loop import train
from models.policy import build_policy

CONF = Path(__file__).resolve().parents[1] / "conf"
MATCHES = 200  # evaluation matches before and after


def _z(before: Evaluation, after: Evaluation) -> float:
    """Two-proportion z statistic of the win rates (pooled)."""
    p = (before.wins + after.wins) / (before.matches + after.matches)
    se = math.sqrt(p * (1 - p) * (1 / before.matches + 1 / after.matches))
    return (after.win_rate - before.win_rate) / se


@pytest.mark.slow
def test_training_against_a_random_player_raises_the_win_rate_clearly(tmp_path):
    register_schema()
    OmegaConf.register_new_resolver("resume_or", lambda resume, fresh: resume if resume else fresh, replace=True)
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            "env=small", "model=small", "league=random", "algo=fast", "collector.workers=0", "collector.lanes=16",
            "collector.steps_per_batch=64", "collector.total_frames=120000", "threads=1",
            "logger.tensorboard=false", "logger.progress_bar=false"])
    config = to_train_config(cfg)
    torch.set_num_threads(1)
    torch.manual_seed(config.seed)  # the initialisation train() starts from
    policy = build_policy(config.model)
    opponent = OpponentEntry(kind="random")
    before = evaluate(policy, config.env, opponent, MATCHES, lanes=20, seed=1234)

    train(config, tmp_path)
    state = read_checkpoint(list_checkpoints(tmp_path / "checkpoints")[-1])
    policy.networks.load_state_dict(state["networks"])
    after = evaluate(policy, config.env, opponent, MATCHES, lanes=20, seed=1234)

    low, _ = after.wilson_interval()
    _, high = before.wilson_interval()
    assert after.win_rate - before.win_rate >= 0.15, (before, after)
    assert _z(before, after) > 3.3, (before, after)  # one-sided p < 0.0005
    assert low > high, (before.wilson_interval(), after.wilson_interval())
