"""Speed of the training loop: end to end, and collection against the raw env.

    python benchmarks/train_throughput.py [--updates N] [--lanes N] [--model default|small] [--skip-train]
                                          [--modes sync async async2 ray] [KEY=VALUE ...]
    # KEY=VALUE: overrides of every end-to-end run's config, e.g. algo.epochs=1

Prints three figures, in agent-steps/s (a frame is one step of one match, two agents acting):

* raw env + policy: the arenas (``envs.parallel_env``) stepped by a plain Python loop that stacks
  the observations, runs the acting policy (actor + value, LSTM state carried by hand) and
  sends the actions back; one process, one thread;
* TorchRL collection: the same policy and lanes through ``MatchEnv`` and a TorchRL ``Collector``
  in the same single process and thread; its ratio to the raw figure is the cost of the
  TorchRL path;
* end to end: ``league.train.loop.train`` with the default config (mirror self-play on the
  paper's map, the default network) for ``--updates`` updates, wall time of the loop, in each
  mode of ``MODES``: asynchronous PPO with two workers collecting at a lower priority than the
  learner while it learns (``async2``, the default config: V-trace corrects the lag), the same
  with one worker (``async``), synchronous PPO over 2 worker processes (``sync``: ``algo=ppo
  collector=sync``) and the Ray backend (``collector=ray``: the default setup with its 2 workers as
  actors of a local 2-CPU Ray instance). The first update of each run (starting the workers) is
  not timed.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType, set_exploration_type

from envs import AGENTS, parallel_env
from league.train.collection import make_match_env
from league.train.config import LeagueConfig, register_schema, to_train_config
from models.config import load_model_config
from models.policy import ENCODED_PARTS, MASKS_PART, build_policy

CONF = Path(__file__).resolve().parents[1] / "conf"
PARTS = (*ENCODED_PARTS, MASKS_PART)


@torch.no_grad()
def raw_rate(policy, arena, lanes: int, steps: int) -> float:
    """Agent-steps/s of a hand-written loop over ``lanes`` arenas with the acting policy."""
    keys, actor = policy.keys, policy.acting()
    envs = [parallel_env(config=arena) for _ in range(lanes)]
    obs = [env.reset(seed=i)[0] for i, env in enumerate(envs)]
    hidden = torch.zeros(lanes, len(AGENTS), policy.config.lstm_size)
    cell = torch.zeros_like(hidden)
    is_init = torch.ones(lanes, 1, dtype=torch.bool)

    def one_step():
        nonlocal hidden, cell
        td = TensorDict({keys.observation_part(p): torch.from_numpy(np.stack([[o[a][p] for a in AGENTS] for o in obs]))
                         for p in PARTS}, batch_size=[lanes])
        td.set(keys.agent(keys.hidden), hidden)
        td.set(keys.agent(keys.cell), cell)
        td.set(keys.is_init, is_init.clone())
        actor(td)
        actions = td.get(keys.agent(keys.action)).numpy()
        hidden, cell = td.get(("next", *keys.agent(keys.hidden))), td.get(("next", *keys.agent(keys.cell)))
        for i, env in enumerate(envs):
            o, *_ = env.step({a: actions[i, j] for j, a in enumerate(AGENTS)})
            is_init[i] = not env.agents
            obs[i] = env.reset()[0] if not env.agents else o

    with set_exploration_type(ExplorationType.RANDOM):
        for _ in range(10):
            one_step()
        start = time.perf_counter()
        for _ in range(steps):
            one_step()
    return len(AGENTS) * lanes * steps / (time.perf_counter() - start)


def collector_rate(policy, arena, lanes: int, steps: int) -> float:
    """Agent-steps/s of a TorchRL Collector over MatchEnv (mirror matches), same process and policy."""
    env = make_match_env(arena, lanes, LeagueConfig(), policy.config)
    collector = Collector(env, policy.acting(), frames_per_batch=lanes * steps, total_frames=-1)
    batches = iter(collector)
    next(batches)
    start = time.perf_counter()
    frames = sum(next(batches).numel() for _ in range(2))
    elapsed = time.perf_counter() - start
    collector.shutdown()
    return len(AGENTS) * frames / elapsed


def train_rate(updates: int, overrides: list[str]) -> dict[str, float]:
    """End-to-end agent-steps/s of the training loop with the default config and ``overrides``."""
    from league.train.loop import train

    register_schema()
    OmegaConf.register_new_resolver("resume_or", lambda resume, fresh: resume if resume else fresh, replace=True)
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["logger.progress_bar=false", *overrides])
    config = to_train_config(cfg)
    config.collector.total_frames = (updates + 1) * config.frames_per_batch
    ends: list[float] = []  # when each update ended; the first (starting the workers) is not timed
    with tempfile.TemporaryDirectory() as run_dir:
        train(config, Path(run_dir), on_matches=lambda _: ends.append(time.perf_counter()))
        events = EventAccumulator(str(Path(run_dir) / "tensorboard"))
        events.Reload()
        phases = {phase: float(np.median([e.value for e in events.Scalars(f"speed/frames_per_s_{phase}")][1:]))
                  for phase in ("collect", "learn")}
    frames = (len(ends) - 1) * config.frames_per_batch
    return {"agent_steps_per_s": len(AGENTS) * frames / (ends[-1] - ends[0]),
            "collect": len(AGENTS) * phases["collect"], "learn": len(AGENTS) * phases["learn"],
            "frames_per_batch": config.frames_per_batch}


# mode -> config overrides of its end-to-end run.
MODES = {
    # the default: two workers of 32 lanes, niced, so the learner runs first and they take every cycle it leaves
    "async2": [],
    # conf/collector/async.yaml: one such worker, not niced, as quickstart collects: the same 4,096-frame batches
    "async": ["collector=async"],
    # synchronous PPO: 2 workers x 16 lanes, then learning, in turn
    "sync": ["algo=ppo", "collector=sync"],
    "ray": ["collector=ray", "collector.ray_num_cpus=2"],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--lanes", type=int, default=16, help="matches side by side for the collection figures")
    parser.add_argument("--steps", type=int, default=64, help="steps per lane per measured batch")
    parser.add_argument("--model", default="default", help="conf/model preset for the collection figures")
    parser.add_argument("--map-size", type=float, nargs=2, default=(1000.0, 400.0))
    parser.add_argument("--updates", type=int, default=6, help="timed updates of the end-to-end run")
    parser.add_argument("--rounds", type=int, default=3, help="raw and TorchRL measured in turn, median of each")
    parser.add_argument("--skip-train", action="store_true", help="only the collection figures")
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES),
                        help="end-to-end runs to time (ray: skipped when Ray is not installed)")
    parser.add_argument("overrides", nargs="*", help="KEY=VALUE overrides of the end-to-end run's config")
    args = parser.parse_args()

    torch.set_num_threads(1)
    torch.manual_seed(0)
    policy = build_policy(load_model_config(args.model))
    arena = parallel_env(map_size=tuple(args.map_size), max_steps=3000).config
    # In turn, so that a neighbour's load on the shared cores falls on both alike.
    rates = [(raw_rate(policy, arena, args.lanes, args.steps), collector_rate(policy, arena, args.lanes, args.steps))
             for _ in range(args.rounds)]
    raw, collected = (float(np.median(column)) for column in zip(*rates))
    print(f"model {args.model}, map {args.map_size[0]:g} x {args.map_size[1]:g} m, {args.lanes} lanes, one process "
          f"and thread")
    print(f"raw env + policy:     {raw:8,.0f} agent-steps/s")
    print(f"TorchRL collection:   {collected:8,.0f} agent-steps/s  ({100 * collected / raw:.0f}% of raw)")
    if args.skip_train:
        return
    rates = {}
    for mode in args.modes:
        if mode == "ray" and importlib.util.find_spec("ray") is None:
            print("ray: skipped, Ray is not installed (pip install -e '.[ray]')")
            continue
        result = train_rate(args.updates, [*MODES[mode], *args.overrides])
        rates[mode] = result["agent_steps_per_s"]
        print(f"end to end, {mode:6s} ({' '.join(MODES[mode] + args.overrides) or 'default config'}; {os.cpu_count()} "
              f"cores, {args.updates} updates of {result['frames_per_batch']} frames): "
              f"{result['agent_steps_per_s']:8,.0f} agent-steps/s")
        print(f"  waiting for collection {result['collect']:,.0f}, learning {result['learn']:,.0f} agent-steps/s "
              f"(medians of each phase's own rate)")
    if "sync" in rates:
        for mode in ("async2", "async", "ray"):
            if mode in rates:
                print(f"{mode} / sync: {rates[mode] / rates['sync']:.2f}")

if __name__ == "__main__":
    main()
