"""Perception's cost per agent, one core, over the same recorded states of random play: the arena's
perception kernel (``envs.perception.sense_kernel``: the depth image, the lidar ring, the cover search) timed
with every depth image on and with none, the best of ``--repeats`` passes.

    python benchmarks/perception.py                      # default map, one arena
    python benchmarks/perception.py --lanes 32           # 32 arenas' states in turn, as evaluation steps them
    python benchmarks/perception.py --terrain settled

``env_throughput.py`` gives what a user gets; this one says where the rays' time goes, steadily enough to
compare two versions of a walk: run it on each in turn, in one sitting (the machine's speed drifts by the
hour). The states are the same for a seed, so two versions time the same rays. The kernel is called once
per state from Python, as the arena calls it; its call costs a few microseconds of the figures.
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
from envs.perception import sense_kernel


def record(terrain: str, lanes: int, n: int, seed: int) -> tuple:
    """``n`` states of random play from ``lanes`` arenas stepped in turn; returns them and the first core."""
    arenas = [parallel_env(max_steps=600, terrain=terrain) for _ in range(lanes)]
    rngs = [np.random.default_rng(seed + lane) for lane in range(lanes)]
    for arena, rng in zip(arenas, rngs):
        arena.core.reset(rng, None)
    states = np.empty((n,) + arenas[0].core.state.shape)
    for i in range(n):
        core, rng = arenas[i % lanes].core, rngs[i % lanes]
        core.step(random_legal_actions(rng, core.masks))
        if core.terminated or core.truncated:
            core.reset(rng, None)
        states[i] = core.state
    return states, arenas[0].core


def us_per_agent(core, states: np.ndarray, depth_on: bool, repeats: int) -> float:
    """The best pass's sense time per agent over ``states`` (the core's own state is left as it was)."""
    m = core.map
    on = np.full(2, depth_on)
    state = np.empty_like(states[0])
    best = np.inf
    for _ in range(repeats + 1):  # the first pass compiles, or loads from the cache, and warms up
        elapsed = 0.0
        for recorded in states:
            state[:] = recorded  # (cover writes its finding into the state)
            start = time.perf_counter()
            sense_kernel(state, core.params, core.tops, core.levels, core.ceiling, m.kind, m.top, m.ground,
                         m.blocked, core.cell_size, core.depth, on, core.lidar, core.lidar_kind,
                         core.lidar_dist_height, core.column_dirs, core.indoor_spots)
            elapsed += time.perf_counter() - start
        best = min(best, elapsed)
    return best / (2 * len(states)) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(prog="python benchmarks/perception.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--states", type=int, default=600, help="recorded states (two agents each)")
    parser.add_argument("--lanes", type=int, default=1, help="arenas whose states take turns")
    parser.add_argument("--terrain", default="generated", choices=("generated", "settled"))
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.states < 1 or args.lanes < 1 or args.repeats < 1:
        parser.error("--states, --lanes and --repeats must be at least 1")
    states, core = record(args.terrain, args.lanes, args.states, args.seed)
    everything = us_per_agent(core, states, True, args.repeats)
    no_depth = us_per_agent(core, states, False, args.repeats)
    depth = everything - no_depth
    pixels = sp.DEPTH_SHAPE[0] * sp.DEPTH_SHAPE[1]
    print(f"{args.terrain} map, {args.states} states of random play from {args.lanes} arena(s) in turn, one core, "
          f"best of {args.repeats}")
    print(f"perception, all of it:       {everything:7.1f} us per agent")
    print(f"  the depth image:           {depth:7.1f} us  ({pixels / depth:5.1f} M pixels/s)")
    print(f"  lidar ring and cover:      {no_depth:7.1f} us  ({sp.LIDAR_RAYS} rays)")


if __name__ == "__main__":
    main()
