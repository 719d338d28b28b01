"""Collection: the batched match env with TorchRL's transforms, the acting
policy, and the TorchRL collector that runs them (in the learner process or
in worker processes, asynchronously by default, synchronously for
``algo.mode=sync``).

The acting policy is the actor followed by the value head on the same LSTM
features, so every collected step carries its value estimate: GAE then
needs one extra value pass, over the last step of each lane, instead of two
passes over the whole batch.
"""

from __future__ import annotations

import functools
import multiprocessing
import os

from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector
from torchrl.envs import Compose, InitTracker, TransformedEnv
from torchrl.weight_update import SharedMemWeightSyncScheme

from envs import ArenaConfig
from league.train.config import LeagueConfig, TrainConfig
from league.train.match_env import MatchEnv
from league.train.opponents import make_opponent_source
from models.config import ModelConfig
from models.policy import build_policy


def make_match_env(arena: ArenaConfig, lanes: int, league: LeagueConfig, model: ModelConfig,
                   seed: int = 0) -> TransformedEnv:
    """``MatchEnv`` with ``InitTracker`` and the policy's LSTM-state primer (what the acting policy reads)."""
    opponents = make_opponent_source(league, model, arena.decision_hz)
    primer = build_policy(model).make_tensordict_primer()
    env = MatchEnv(arena, lanes, opponents, seed=seed, opponent_nsrl=league.opponent_nsrl)
    return TransformedEnv(env, Compose(InitTracker(), primer))


_NICED = False  # whether this (worker) process has raised its niceness


def _worker_env(nice: int, make_env, **kwargs):
    """``make_env(**kwargs)``, in a worker process after raising its niceness once by ``nice`` (never in
    the learner's own process, should the collector build an env there)."""
    global _NICED
    if nice and not _NICED and multiprocessing.parent_process() is not None:
        os.nice(nice)
        _NICED = True
    return make_env(**kwargs)


def make_collector(config: TrainConfig, actor: TensorDictModule, seed: int):
    """The TorchRL collector of ``config.collector``: endless, ``frames_per_batch`` frames per batch.

    ``actor`` (a ``Policy.acting()``) must live on the CPU. With
    ``workers > 0`` each worker keeps its own copy of the weights, refreshed
    by ``collector.update_policy_weights_(actor)`` after each update, and
    tags every frame with the version of the weights that acted
    (``"policy_version"``: the number of updates pushed since the collector
    started). ``algo.mode=sync`` waits for every worker and learns while they
    wait; ``async`` lets each worker collect its next batch while the learner
    learns from the last one, so a batch arrives from whichever worker is
    done first and may be a few updates old.
    """
    started_before = set(multiprocessing.active_children())
    scheme = SharedMemWeightSyncScheme(atomic=True)
    try:
        return _make_collector(config, actor, seed, scheme)
    except BaseException:
        # A worker that failed to start (an opponent it cannot load) ends the run with its error. Shut the
        # weight scheme down now: left to the garbage collector at exit, its queues deadlock and the run
        # hangs. And no worker may outlive the error.
        scheme.shutdown()
        for process in set(multiprocessing.active_children()) - started_before:
            process.terminate()
            process.join(5.0)
            if process.is_alive():
                process.kill()
        raise


def _make_collector(config: TrainConfig, actor: TensorDictModule, seed: int,
                    scheme: SharedMemWeightSyncScheme):
    c = config.collector
    make_env = functools.partial(make_match_env, config.env, c.lanes, config.league, config.model)
    sync = config.algo.mode == "sync"
    if c.backend == "ray":
        collector = _ray_collector(config, make_env, actor, sync, seed)
    elif c.workers == 0:
        collector = Collector(make_env(seed=seed), actor, frames_per_batch=config.frames_per_batch,
                              total_frames=-1, use_buffers=True)
    else:
        # Each worker's env seeded apart from the start: the collector resets its envs before set_seed.
        make_envs = [functools.partial(_worker_env, c.worker_nice, make_env, seed=seed + 1000 * i)
                     for i in range(c.workers)]
        collector = Collector(make_envs, actor, backend="process", num_collectors=c.workers, sync=sync,
                              frames_per_batch=config.frames_per_batch, total_frames=-1, use_buffers=True,
                              track_policy_version=True,
                              num_threads=1,  # one thread per worker: the workers fill the cores
                              weight_sync_schemes={"policy": scheme},
                              **({"cat_results": 0} if sync else {}))
    collector.set_seed(seed)
    return collector


def _ray_collector(config: TrainConfig, make_env, actor: TensorDictModule, sync: bool, seed: int):
    """TorchRL's ``RayCollector``: one Ray actor per worker, each a ``Collector`` over ``lanes`` matches.

    The env factory and the acting policy travel to the actors pickled; the
    opponents are chosen inside them as in local workers (the league source
    reads ``league.store``, so the run directory must be on a file system
    every node sees); weights go out through Ray's object store; finished
    matches come back inside the batches, so the league store is written by
    the learner alone.
    """
    from torchrl.collectors.distributed import RayCollector

    c = config.collector
    init = {"address": c.ray_address} if c.ray_address else {"num_cpus": c.ray_num_cpus or os.cpu_count()}
    # log_to_driver off: each actor prints its whole collector otherwise; its errors still reach the learner.
    init |= {"include_dashboard": False, "log_to_driver": False,
             "runtime_env": {"env_vars": {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}}}
    make_envs = [functools.partial(make_env, seed=seed + 1000 * i) for i in range(c.workers)]
    return RayCollector(make_envs, actor, sync=sync, frames_per_batch=config.frames_per_batch,
                        # RayCollector counts down from total_frames (-1 would end it at once): endless enough.
                        total_frames=config.frames_per_batch * 10**12,
                        ray_init_config=init, remote_configs={"num_cpus": c.ray_cpus_per_worker},
                        collector_kwargs={"use_buffers": True, "track_policy_version": True})

def batches(collector):
    """The collector's batches as ``[lanes, time]``: a synchronous Ray collector stacks its workers'
    ``[workers, lanes, time]``; their lanes are joined, as the process backend's ``cat_results`` does."""
    for data in collector:
        yield data.flatten(0, 1) if data.batch_dims == 3 else data
