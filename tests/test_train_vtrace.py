"""Asynchronous mode's off-policy correction (league/train/ppo.py): V-trace on a
hand-built batch against values computed by hand, and on a real collected
batch, where with the policy that acted it must equal on-policy returns."""

from __future__ import annotations

import pytest
import torch

from envs import make_config
from league.train.collection import make_collector
from league.train.config import AlgoConfig, CollectorConfig, LeagueConfig, OpponentEntry, TrainConfig
from league.train.ppo import gae_targets, vtrace, vtrace_targets
from models.config import load_model_config
from models.policy import build_policy

torch.set_num_threads(1)
GAMMA = 0.9


def _column(*values: float) -> torch.Tensor:
    """One lane, one seat: ``[1, T, 1, 1]``."""
    return torch.tensor(values).reshape(1, -1, 1, 1)


def test_vtrace_matches_a_hand_computed_batch_with_clipped_weights_and_an_episode_end():
    algo = AlgoConfig(gamma=GAMMA, vtrace_rho_clip=1.0, vtrace_c_clip=0.5, vtrace_lambda=1.0)
    # pi/mu per step: 2 (clipped to rho 1, c 0.5), 0.5, 1 (c 0.5); the episode ends after step 1.
    log_pi = torch.log(_column(0.4, 0.1, 0.3))
    log_mu = torch.log(_column(0.2, 0.2, 0.3))
    value = _column(1.0, 2.0, 3.0)
    next_value = _column(2.0, 0.0, 4.0)  # V(s_t+1); after the end, the next match's first state (ignored)
    reward = _column(1.0, 0.5, -1.0)
    done = _column(0, 1, 0).bool()
    advantage, target = vtrace(algo, log_pi, log_mu, value, next_value, reward, done, done)

    # By hand, from the last step back (docstring of league.train.ppo.vtrace).
    rho, c = [1.0, 0.5, 1.0], [0.5, 0.5, 0.5]
    delta2 = rho[2] * (-1.0 + GAMMA * 4.0 - 3.0)  # -0.4
    vs2 = 3.0 + delta2  # the batch's last step: nothing beyond to trace
    delta1 = rho[1] * (0.5 + 0.0 - 2.0)  # the episode ends: no next value
    vs1 = 2.0 + delta1
    delta0 = rho[0] * (1.0 + GAMMA * 2.0 - 1.0)
    vs0 = 1.0 + delta0 + GAMMA * c[0] * (vs1 - 2.0)
    expected_target = _column(vs0, vs1, vs2)
    expected_advantage = _column(rho[0] * (1.0 + GAMMA * vs1 - 1.0), rho[1] * (0.5 - 2.0),
                                 rho[2] * (-1.0 + GAMMA * 4.0 - 3.0))
    torch.testing.assert_close(target, expected_target)
    torch.testing.assert_close(advantage, expected_advantage)


@pytest.fixture(scope="module")
def collected():
    """A policy and a batch [4 lanes, 30 steps] it acted, mirror and random matches."""
    config = TrainConfig(env=make_config(map_size=(200.0, 160.0), max_steps=20), model=load_model_config("small"),
                         algo=AlgoConfig(mode="sync"),
                         collector=CollectorConfig(workers=0, lanes=4, steps_per_batch=30),
                         league=LeagueConfig(opponents=[OpponentEntry(kind="mirror"), OpponentEntry(kind="random")]))
    torch.manual_seed(0)
    policy = build_policy(config.model)
    collector = make_collector(config, policy.acting(), seed=0)
    data = next(iter(collector))
    collector.shutdown()
    return policy, data


def test_vtrace_with_the_acting_policy_gives_the_on_policy_returns(collected):
    """On policy every weight is 1: V-trace's targets are the lambda = 1 returns, and its values
    (one recurrent pass of the learner over the batch) are those the acting policy wrote step by step."""
    policy, data = collected
    algo = AlgoConfig(gamma=0.99, gae_lambda=1.0, vtrace_lambda=1.0, mode="async")
    advantage, target, value = vtrace_targets(data, policy, algo)
    gae_advantage, gae_target, collected_value = gae_targets(data, policy, algo)
    torch.testing.assert_close(value, collected_value, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(target, gae_target, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(advantage, gae_advantage, rtol=1e-4, atol=1e-4)


def test_vtrace_with_a_lambda_gives_the_td_lambda_returns_of_gae_on_policy(collected):
    """With vtrace_lambda = gae_lambda = 0.9 and the acting policy, V-trace's value targets are GAE's (the
    TD(lambda) returns); with lambda 1 they differ from them (the lambda = 1 returns, above)."""
    policy, data = collected
    algo = AlgoConfig(gamma=0.99, gae_lambda=0.9, vtrace_lambda=0.9, mode="async")
    _, target, _ = vtrace_targets(data, policy, algo)
    _, gae_target, _ = gae_targets(data, policy, algo)
    torch.testing.assert_close(target, gae_target, rtol=1e-4, atol=1e-4)
    plain = AlgoConfig(gamma=0.99, gae_lambda=0.9, vtrace_lambda=1.0, mode="async")
    _, plain_target, _ = vtrace_targets(data, policy, plain)
    assert (plain_target - gae_target).abs().max() > 1e-2


def test_vtrace_lambda_scales_the_trace_of_clipped_weights_by_hand():
    """lambda multiplies each clipped trace weight: c_t = lambda min(c bar, pi/mu), rho untouched."""
    algo = AlgoConfig(gamma=GAMMA, vtrace_rho_clip=1.0, vtrace_c_clip=0.5, vtrace_lambda=0.5)
    log_pi, log_mu = torch.log(_column(0.4, 0.3)), torch.log(_column(0.2, 0.3))  # pi/mu 2 and 1
    value, next_value, reward = _column(1.0, 2.0), _column(2.0, 3.0), _column(1.0, 0.5)
    done = _column(0, 0).bool()
    advantage, target = vtrace(algo, log_pi, log_mu, value, next_value, reward, done, done)
    vs1 = 2.0 + (0.5 + GAMMA * 3.0 - 2.0)
    vs0 = 1.0 + (1.0 + GAMMA * 2.0 - 1.0) + GAMMA * (0.5 * 0.5) * (vs1 - 2.0)  # c_0 = 0.5 * min(0.5, 2)
    torch.testing.assert_close(target, _column(vs0, vs1))
    torch.testing.assert_close(advantage, _column(1.0 + GAMMA * vs1 - 1.0, 0.5 + GAMMA * 3.0 - 2.0))


def test_vtrace_weights_each_td_error_by_the_clipped_ratio_of_target_to_behaviour(collected):
    """Behaviour log-probs raised by log 4: pi/mu = 1/4 at every step. Where nothing is traced
    beyond a step (a match's last step, the batch's last), the advantage is rho_t times the
    TD error, so exactly a quarter of the on-policy one; the value targets move too."""
    policy, data = collected
    algo = AlgoConfig(gamma=0.99, gae_lambda=1.0, vtrace_lambda=1.0, mode="async")
    stale = data.clone()
    key = policy.keys.agent(policy.keys.log_prob)
    stale.set(key, stale.get(key) + torch.log(torch.tensor(4.0)))
    on_advantage, on_target, _ = vtrace_targets(data, policy, algo)
    off_advantage, off_target, _ = vtrace_targets(stale, policy, algo)
    untraced = data.get(("next", "done")).clone()
    untraced[:, -1] = True
    untraced = untraced.unsqueeze(2).expand_as(on_advantage)
    torch.testing.assert_close(off_advantage[untraced], 0.25 * on_advantage[untraced], rtol=1e-4, atol=1e-5)
    assert not torch.allclose(off_target, on_target)
