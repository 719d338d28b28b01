"""Full-observation agent-steps/s of the arena on one core, random legal actions.

    python benchmarks/env_throughput.py [--steps N] [--map-size W H] [--terrain generated|settled]

Prints the figure for the simulation core alone (arrays in, arrays out) and
for the PettingZoo ParallelEnv over it (dicts, copies, validation, infos),
plus perception rays/s (depth pixels + lidar rays).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from envs import spaces as sp
from envs.actions import random_legal_actions
from envs.parallel_env import parallel_env

RAYS_PER_AGENT_STEP = sp.DEPTH_SHAPE[0] * sp.DEPTH_SHAPE[1] + sp.LIDAR_RAYS


def bench_core(env, steps: int, rng) -> float:
    core = env.core
    core.reset(rng, None)
    n = 0
    t0 = time.perf_counter()
    while n < steps:
        core.step(random_legal_actions(rng, core.masks))
        n += 1
        if core.terminated or core.truncated:
            core.reset(rng, None)
    return 2 * n / (time.perf_counter() - t0)


def bench_parallel_env(env, steps: int, rng) -> float:
    obs, _ = env.reset(seed=1)
    n = 0
    t0 = time.perf_counter()
    while n < steps:
        masks = np.stack([obs[a]["head_masks"] for a in env.agents])
        acts = random_legal_actions(rng, masks)
        obs, *_ = env.step({a: acts[i] for i, a in enumerate(env.agents)})
        n += 1
        if not env.agents:
            obs, _ = env.reset()
    return 2 * n / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000, help="env steps per measurement (2 agent-steps each)")
    parser.add_argument("--map-size", type=float, nargs=2, default=(1000.0, 400.0))
    parser.add_argument("--terrain", default="generated", choices=("generated", "settled"))
    args = parser.parse_args()
    env = parallel_env(map_size=tuple(args.map_size), max_steps=600, terrain=args.terrain)
    rng = np.random.default_rng(0)
    bench_core(env, 50, rng)  # compile and warm up
    core_rate = bench_core(env, args.steps, rng)
    env_rate = bench_parallel_env(env, args.steps, rng)
    print(f"map {args.map_size[0]:g} x {args.map_size[1]:g} m ({args.terrain}), {args.steps} steps, one core")
    print(f"core:         {core_rate:10,.0f} agent-steps/s  ({core_rate * RAYS_PER_AGENT_STEP / 1e6:.1f} M rays/s)")
    print(f"ParallelEnv:  {env_rate:10,.0f} agent-steps/s")


if __name__ == "__main__":
    main()
