"""Collection: the batched match env with TorchRL's transforms, the acting
policy, and the TorchRL collector that runs them (in the learner process or
in worker processes, synchronously for PPO).

The acting policy is the actor followed by the value head on the same LSTM
features, so every collected step carries its value estimate: GAE then
needs one extra value pass, over the last step of each lane, instead of two
passes over the whole batch.
"""

from __future__ import annotations

import functools

import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import Compose, InitTracker, TransformedEnv
from torchrl.weight_update import SharedMemWeightSyncScheme

from envs import ArenaConfig
from league.train.config import LeagueConfig, TrainConfig
from league.train.match_env import MatchEnv
from league.train.opponents import make_opponent_source
from models.config import ModelConfig
from models.policy import Policy, build_policy


def make_match_env(arena: ArenaConfig, lanes: int, league: LeagueConfig, model: ModelConfig,
                   seed: int = 0) -> TransformedEnv:
    """``MatchEnv`` with ``InitTracker`` and the policy's LSTM-state primer (what the acting policy reads)."""
    opponents = make_opponent_source(league, model, arena.decision_hz)
    primer = build_policy(model).make_tensordict_primer()
    return TransformedEnv(MatchEnv(arena, lanes, opponents, seed=seed), Compose(InitTracker(), primer))


def acting_policy(policy: Policy) -> TensorDictSequential:
    """Actor + value head; writes the action, its log-prob, the value and the next LSTM state only."""
    k = policy.keys
    out = [k.agent(k.action), k.agent(k.log_prob), k.agent(k.value),
           ("next", *k.agent(k.hidden)), ("next", *k.agent(k.cell))]
    return TensorDictSequential(policy.sampling_actor(), policy.value_head, selected_out_keys=out)


def make_collector(config: TrainConfig, actor: TensorDictSequential, seed: int):
    """The TorchRL collector of ``config.collector``: endless, ``frames_per_batch`` frames per batch.

    ``actor`` (an :func:`acting_policy`) must live on the CPU. With
    ``workers > 0`` each worker keeps its own copy of the weights, refreshed
    by ``collector.update_policy_weights_(actor)`` after each update.
    """
    c = config.collector
    make_env = functools.partial(make_match_env, config.env, c.lanes, config.league, config.model)
    if c.workers == 0:
        collector = Collector(make_env(seed=seed), actor, frames_per_batch=config.frames_per_batch,
                              total_frames=-1, use_buffers=True)
    else:
        collector = Collector(make_env, actor, num_collectors=c.workers, sync=True,
                              frames_per_batch=config.frames_per_batch, total_frames=-1, cat_results=0,
                              use_buffers=True,
                              num_threads=1,  # one thread per worker: the workers fill the cores
                              weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})
    collector.set_seed(seed)
    return collector
