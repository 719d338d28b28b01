"""Recurrent PPO over collected matches (league/train/ppo.py, league/train/collection.py):
GAE and bootstrap values, the learner's sequences, the update.

A real TorchRL collector over MatchEnv, the small policy, a small arena."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import set_recurrent_mode

from envs import make_config
from league.train.collection import acting_policy, make_collector
from league.train.config import AlgoConfig, CollectorConfig, LeagueConfig, OpponentEntry, TrainConfig
from league.train.ppo import VALID, PPOLearner, bootstrap_values, learner_sequences, learning_rate
from models.config import load_model_config
from models.policy import build_policy

torch.set_num_threads(1)
ALGO = AlgoConfig(sequence_length=8, minibatch_size=64, epochs=2)


def _config(opponents) -> TrainConfig:
    return TrainConfig(env=make_config(map_size=(200.0, 160.0), max_steps=20), model=load_model_config("small"),
                       algo=ALGO, collector=CollectorConfig(workers=0, lanes=4, steps_per_batch=30),
                       league=LeagueConfig(opponents=[OpponentEntry(**o) for o in opponents]))


@pytest.fixture(scope="module")
def collected():
    """A policy and two consecutive batches [4 lanes, 30 steps] with mirror and random matches."""
    config = _config([{"kind": "mirror"}, {"kind": "random"}])
    torch.manual_seed(0)
    policy = build_policy(config.model)
    with torch.no_grad():  # a memory that matters: the replay test then sees a wrong LSTM state
        policy.networks.core.weight_hh.mul_(4.0)
    collector = make_collector(config, acting_policy(policy), seed=0)
    batches = iter(collector)
    first, second = next(batches), next(batches)
    collector.shutdown()
    return policy, first, second


def test_collected_batches_carry_value_log_prob_and_learner_flags(collected):
    policy, data, _ = collected
    keys = policy.keys
    assert data.batch_size == (4, 30)
    for key in (keys.agent(keys.value), keys.agent(keys.log_prob), ("player", "learner"), ("next", "outcome")):
        assert key in data.keys(True), key
    assert keys.agent(keys.features) not in data.keys(True)  # intermediates are not stored
    learner = data.get(("player", "learner"))[..., 0]
    assert learner[:, :, 0].all() and learner[:, :, 1].any() and not learner[:, :, 1].all()


def test_bootstrap_value_is_the_value_the_next_batch_starts_from(collected):
    policy, first, second = collected
    bootstrap = bootstrap_values(first, policy)
    carried = ~first.get(("next", "done"))[:, -1, 0]  # lanes whose match goes on into the next batch
    assert carried.any()
    torch.testing.assert_close(bootstrap[carried], second.get(policy.keys.agent(policy.keys.value))[carried, 0],
                               rtol=1e-5, atol=1e-5)


def test_sequences_hold_exactly_the_learners_steps(collected):
    policy, data, _ = collected
    sequences = learner_sequences(data, policy, ALGO)
    assert sequences.shape[1] == ALGO.sequence_length
    assert int(sequences.get(VALID).sum()) == int(data.get(("player", "learner")).sum())


def test_opponent_steps_do_not_reach_the_learner(collected):
    policy, data, _ = collected
    tampered = data.clone()
    opponent = ~tampered.get(("player", "learner"))
    reward = tampered.get(("next", "player", "reward"))
    tampered.set(("next", "player", "reward"), torch.where(opponent, reward + 1000.0, reward))
    depth = tampered.get(("player", "observation", "depth"))
    tampered.set(("player", "observation", "depth"), torch.where(opponent[..., None], 1.0 - depth, depth))
    a, b = learner_sequences(data, policy, ALGO), learner_sequences(tampered, policy, ALGO)
    for key in a.keys(True, True):
        torch.testing.assert_close(a.get(key), b.get(key), msg=str(key))


def test_recurrent_replay_of_the_sequences_scores_what_the_collector_sampled(collected):
    policy, _, data = collected  # the second batch: its rows start inside matches that go on
    keys = policy.keys
    assert not data.get("is_init")[:, 0].all()
    sequences = learner_sequences(data, policy, ALGO)
    with torch.no_grad(), set_recurrent_mode(True), set_exploration_type(ExplorationType.RANDOM):
        dist = policy.actor.get_dist(sequences.clone(False))
        log_prob = dist.log_prob(sequences.get(keys.agent(keys.action)))
    valid = sequences.get(VALID)
    torch.testing.assert_close(log_prob[valid], sequences.get(keys.agent(keys.log_prob))[valid], rtol=0.0,
                               atol=1e-4)


def test_value_targets_are_advantages_over_the_collected_values(collected):
    policy, data, _ = collected
    keys = policy.keys
    raw = learner_sequences(data, policy, dataclasses.replace(ALGO, normalize_advantage=False))
    valid = raw.get(VALID)
    torch.testing.assert_close(raw.get(keys.agent("value_target"))[valid],
                               (raw.get(keys.agent("advantage")) + raw.get(keys.agent(keys.value)))[valid])
    normalised = learner_sequences(data, policy, ALGO).get(keys.agent("advantage"))[valid]
    assert abs(float(normalised.mean())) < 1e-5 and abs(float(normalised.std()) - 1.0) < 1e-3


def test_one_update_moves_the_weights_and_reports_finite_statistics(collected):
    policy, data, _ = collected
    torch.manual_seed(0)
    learner_policy = build_policy(policy.config)
    learner_policy.networks.load_state_dict(policy.networks.state_dict())
    learner = PPOLearner(learner_policy, ALGO, torch.Generator().manual_seed(0))
    before = [p.detach().clone() for p in learner_policy.networks.parameters()]
    stats = learner.update(learner_sequences(data, learner_policy, ALGO), progress=0.5)
    assert all(torch.isfinite(torch.tensor(v)) for v in (stats.loss_objective, stats.loss_critic, stats.entropy,
                                                          stats.kl_approx, stats.grad_norm))
    assert set(stats.head_entropy) == {"fire", "gun_yaw", "gun_pitch", "move_type", "path_type", "motion",
                                       "posture", "lean", "special"}
    assert stats.samples == int(data.get(("player", "learner")).sum())
    assert stats.learning_rate == pytest.approx(learning_rate(ALGO, 0.5))
    moved = sum(not torch.equal(a, b) for a, b in zip(before, learner_policy.networks.parameters()))
    assert moved == len(before)


@pytest.mark.parametrize("schedule", ["constant", "linear", "cosine"])
def test_learning_rate_schedules_run_from_lr_to_lr_final(schedule):
    algo = dataclasses.replace(ALGO, lr=1e-3, lr_final=1e-4, lr_schedule=schedule)
    assert learning_rate(algo, 0.0) == pytest.approx(1e-3)
    assert learning_rate(algo, 1.0) == pytest.approx(1e-3 if schedule == "constant" else 1e-4)
    assert learning_rate(algo, 2.0) == learning_rate(algo, 1.0)
