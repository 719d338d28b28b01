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
from league.train.collection import make_collector
from league.train.config import AlgoConfig, CollectorConfig, LeagueConfig, OpponentEntry, TrainConfig
from league.train.loop import TrainingRun
from league.train.ppo import (
    VALID, PPOLearner, ReturnNormalizer, bootstrap_values, learner_sequences, learning_rate, standardize,
)
from models.config import load_model_config
from models.policy import build_policy

torch.set_num_threads(1)
ALGO = AlgoConfig(sequence_length=8, minibatch_size=64, epochs=2, mode="sync")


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
    collector = make_collector(config, policy.acting(), seed=0)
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
    raw = learner_sequences(data, policy, dataclasses.replace(ALGO, advantage_norm="none"))
    valid = raw.get(VALID)
    torch.testing.assert_close(raw.get(keys.agent("value_target"))[valid],
                               (raw.get(keys.agent("advantage")) + raw.get(keys.agent(keys.value)))[valid])
    # advantage_norm=minibatch leaves the batch's advantages raw (PPOLearner.update standardises each minibatch)
    torch.testing.assert_close(learner_sequences(data, policy, ALGO).get(keys.agent("advantage")),
                               raw.get(keys.agent("advantage")))
    batch = dataclasses.replace(ALGO, advantage_norm="batch")
    normalised = learner_sequences(data, policy, batch).get(keys.agent("advantage"))[valid]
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
    assert set(stats.head_entropy_normalized) == set(stats.head_entropy)
    assert stats.entropy == pytest.approx(sum(stats.head_entropy.values()), rel=1e-5)


def test_opponent_steps_do_not_reach_the_learner_through_the_return_normaliser(collected):
    policy, data, _ = collected
    tampered = data.clone()
    opponent = ~tampered.get(("player", "learner"))
    reward = tampered.get(("next", "player", "reward"))
    tampered.set(("next", "player", "reward"), torch.where(opponent, reward + 1000.0, reward))
    a = learner_sequences(data, policy, ALGO, returns=ReturnNormalizer(ALGO.gamma))
    b = learner_sequences(tampered, policy, ALGO, returns=ReturnNormalizer(ALGO.gamma))
    for key in a.keys(True, True):
        torch.testing.assert_close(a.get(key), b.get(key), msg=str(key))


def test_scaled_rewards_give_the_value_targets_over_the_normalisers_std(collected):
    policy, data, _ = collected
    keys = policy.keys
    returns = ReturnNormalizer(ALGO.gamma)
    scaled = learner_sequences(data, policy, dataclasses.replace(ALGO, advantage_norm="none"), returns=returns)
    assert returns.count > 1 and returns.std != pytest.approx(1.0)
    by_hand = data.clone()
    reward = by_hand.get(("next", "player", "reward"))
    by_hand.set(("next", "player", "reward"), reward / returns.std)
    expected = learner_sequences(by_hand, policy, dataclasses.replace(ALGO, advantage_norm="none"))
    torch.testing.assert_close(scaled.get(keys.agent("value_target")), expected.get(keys.agent("value_target")))


def test_minibatch_standardisation_ignores_the_padding():
    advantage = torch.tensor([[1.0, 2.0, 3.0], [4.0, 1000.0, -1000.0]]).unsqueeze(-1)  # [sequences, T, 1]
    valid = torch.tensor([[True, True, True], [True, False, False]])
    out = standardize(advantage, valid)
    kept = out[valid]
    assert abs(float(kept.mean())) < 1e-6 and float(kept.std()) == pytest.approx(1.0, abs=1e-5)
    torch.testing.assert_close(kept, standardize(advantage[valid]))
    assert torch.isfinite(out).all()


def _reward_stream(lanes: int, steps: int, seed: int = 0):
    """Rewards [lanes, steps, 2 seats, 1] of matches 20 to 300 steps long (small shaping terms, +-25 at the
    end), their ``done`` [lanes, steps, 1], learner flags (seat 1 in every other match) and trajectory ids."""
    g = torch.Generator().manual_seed(seed)
    reward = 0.05 * torch.randn(lanes, steps, 2, 1, generator=g)
    done = torch.zeros(lanes, steps, 1, dtype=torch.bool)
    learner = torch.ones(lanes, steps, 2, 1, dtype=torch.bool)
    trajectory = torch.zeros(lanes, steps, dtype=torch.long)
    next_id = 0
    for lane in range(lanes):
        t = 0
        while t < steps:
            length = int(torch.randint(20, 300, (1,), generator=g))
            end = min(t + length, steps)
            trajectory[lane, t:end] = next_id
            learner[lane, t:end, 1] = next_id % 2 == 0
            next_id += 1
            if t + length <= steps:
                outcome = 25.0 * (2 * int(torch.randint(2, (1,), generator=g)) - 1)
                reward[lane, end - 1, :, 0] += torch.tensor([outcome, -outcome])
                done[lane, end - 1] = True
            t = end
    return reward, done, learner, trajectory


def _discounted(reward: torch.Tensor, done: torch.Tensor, gamma: float) -> torch.Tensor:
    """Discounted returns along time of one uncut stream, restarting after each end: [lanes, steps, seats]."""
    g = torch.zeros(reward.shape[0], reward.shape[2], dtype=torch.float64)
    out = torch.empty(reward.shape[:3], dtype=torch.float64)
    for t in range(reward.shape[1]):
        g = reward[:, t, :, 0].double() + gamma * g
        out[:, t] = g
        g = torch.where(done[:, t], 0.0, g)
    return out


@pytest.mark.parametrize("scale", [1.0, 10.0])
def test_the_return_normaliser_brings_the_std_of_scaled_returns_near_one(scale):
    gamma, lanes, steps, batch = 0.995, 8, 12_800, 128
    reward, done, learner, trajectory = _reward_stream(lanes, steps)
    reward = reward * scale
    # The running (backward) discounted return, as Gymnasium and SB3 keep it: its std is that of the match
    # ends over the steps, about 25 / sqrt(160) = 2 here, 20 for rewards ten times larger.
    assert float(_discounted(reward, done, gamma)[learner[..., 0]].std()) > 1.5 * scale
    normalizer = ReturnNormalizer(gamma)
    scaled = torch.cat([normalizer(reward[:, t:t + batch], done[:, t:t + batch], learner[:, t:t + batch],
                                   trajectory[:, t:t + batch]) for t in range(0, steps, batch)], dim=1)
    late = learner[..., 0].clone()
    late[:, :steps // 4] = False  # once the statistics have settled
    assert float(_discounted(scaled, done, gamma)[late].std()) == pytest.approx(1.0, abs=0.15)


def test_the_running_return_carries_across_batches_in_any_order_of_their_workers():
    gamma = 0.99
    reward, done, learner, trajectory = _reward_stream(4, 640, seed=1)
    whole = ReturnNormalizer(gamma).discounted_returns(reward[..., 0], done[..., 0], trajectory)
    torch.testing.assert_close(whole, _discounted(reward, done, gamma))
    # Two workers whose lanes share their numbers, their batches interleaved (async mode).
    other_reward, other_done, _, other_trajectory = _reward_stream(4, 640, seed=2)
    other_trajectory = other_trajectory + 10_000  # the collector's trajectory ids are unique across workers
    normalizer = ReturnNormalizer(gamma)
    pieces, other_pieces = [], []
    for t in range(0, 640, 64):
        pieces.append(normalizer.discounted_returns(reward[:, t:t + 64, :, 0], done[:, t:t + 64, 0],
                                                    trajectory[:, t:t + 64]))
        other_pieces.append(normalizer.discounted_returns(other_reward[:, t:t + 64, :, 0], other_done[:, t:t + 64, 0],
                                                          other_trajectory[:, t:t + 64]))
    torch.testing.assert_close(torch.cat(pieces, 1), whole)
    torch.testing.assert_close(torch.cat(other_pieces, 1), _discounted(other_reward, other_done, gamma))
    assert len(normalizer.open) <= 8  # only the matches still going on


def _learner_state(tmp_path, learner: PPOLearner) -> dict:
    path = tmp_path / "learner.pt"
    torch.save(learner.state_dict(), path)
    return torch.load(path, weights_only=True)


def test_the_return_statistics_survive_a_checkpoint_round_trip(tmp_path):
    config = _config([{"kind": "random"}])
    run = TrainingRun(config)
    reward, done, learner, trajectory = _reward_stream(4, 256)
    run.learner.returns(reward, done, learner, trajectory)
    state = run.state_dict()
    path = tmp_path / "checkpoint.pt"
    torch.save(state, path)
    restored = TrainingRun(config)
    assert restored.learner.returns.std == pytest.approx(1.0)
    restored.load_state_dict(torch.load(path, weights_only=True))
    assert restored.learner.returns.state_dict() == run.learner.returns.state_dict()
    assert restored.learner.returns.std == run.learner.returns.std != pytest.approx(1.0)


def test_a_checkpoint_from_before_return_normalisation_loads_with_fresh_statistics(tmp_path):
    config = _config([{"kind": "random"}])
    run = TrainingRun(config)
    state = run.state_dict()
    del state["learner"]["returns"]  # what a learner wrote before normalize_returns
    restored = TrainingRun(config)
    restored.load_state_dict(state)
    assert restored.learner.returns.state_dict() == ReturnNormalizer(config.algo.gamma).state_dict()
    off = PPOLearner(run.policy, dataclasses.replace(ALGO, normalize_returns=False), torch.Generator())
    assert off.returns is None and "returns" not in off.state_dict()
    off.load_state_dict(_learner_state(tmp_path, run.learner))  # a checkpoint with statistics, normaliser off


@pytest.mark.parametrize("schedule", ["constant", "linear", "cosine"])
def test_learning_rate_schedules_run_from_lr_to_lr_final(schedule):
    algo = dataclasses.replace(ALGO, lr=1e-3, lr_final=1e-4, lr_schedule=schedule)
    assert learning_rate(algo, 0.0) == pytest.approx(1e-3)
    assert learning_rate(algo, 1.0) == pytest.approx(1e-3 if schedule == "constant" else 1e-4)
    assert learning_rate(algo, 2.0) == learning_rate(algo, 1.0)
