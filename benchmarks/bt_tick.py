"""Ticks/s of the behaviour trees, one core, on observations from real matches.

    python benchmarks/bt_tick.py [--levels bt_easy bt_hard] [--steps N] [--map-size W H]

Plays one level against another to record a mix of observations (patrol,
chase, fight, cover, reload), then times each level's tree alone over them:
decoding the observation, the py_trees tick, and writing legal heads.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from envs import AGENTS, parallel_env
from league.bt import LEVEL_NAMES
from league.players import BTPlayer


def record_observations(env, steps: int) -> list[dict]:
    """Observations of both sides of bt_hard vs bt_easy matches."""
    players = (BTPlayer("bt_hard"), BTPlayer("bt_easy"))
    seen: list[dict] = []
    match = 0
    while len(seen) < steps:
        for k, p in enumerate(players):
            p.reset(1000 * match + k)
        obs, _ = env.reset(seed=match, options={"region": match % 8})
        while env.agents and len(seen) < steps:
            seen.extend(obs[a] for a in AGENTS)
            obs, *_ = env.step({a: players[k].act(obs[a]) for k, a in enumerate(AGENTS)})
        match += 1
    return seen


def ticks_per_second(level: str, observations: list[dict], repeats: int) -> float:
    player = BTPlayer(level)
    player.reset(0)
    t0 = time.perf_counter()
    for _ in range(repeats):
        for o in observations:
            player.act(o)
    return repeats * len(observations) / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--levels", nargs="+", default=list(LEVEL_NAMES))
    parser.add_argument("--steps", type=int, default=2000, help="observations to record")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--map-size", type=float, nargs=2, default=(400.0, 200.0))
    args = parser.parse_args()
    env = parallel_env(map_size=tuple(args.map_size), max_steps=1200)
    observations = record_observations(env, args.steps)
    for level in args.levels:
        rate = ticks_per_second(level, observations, args.repeats)
        print(f"{level:10s} {rate:9,.0f} ticks/s  ({1e6 / rate:6.1f} us per tick)")


if __name__ == "__main__":
    main()
