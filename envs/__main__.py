"""Play matches between two random-legal players and report what happened; or describe the map.

    python -m envs [--matches N] [--map-size W H] [--max-steps N] [--seed S] [--picture PATH]
                   [--terrain generated|settled] [--map-seed S]
    python -m envs --stats [--terrain settled] [--map-picture PATH]

The picture goes to outputs/arena.png unless --picture says otherwise.

A smoke test of the arena a person can watch: per-match result, length,
shots and hits, the env's speed, and a top-down picture of the last match.
``--stats`` prints the map's figures instead (relief, slopes, cover, buildings, what can be reached, per
spawn region); ``--map-picture`` draws the map with a legend (roads and the ravine on a settled map).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from envs.actions import random_legal_actions
from envs.parallel_env import parallel_env


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m envs", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--matches", type=int, default=3)
    parser.add_argument("--map-size", type=float, nargs=2, default=(1000.0, 400.0), metavar=("W", "H"))
    parser.add_argument("--max-steps", type=int, default=1500, help="decisions per match (10 per second)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--picture", default="outputs/arena.png", help="top-down picture of the last match's end")
    parser.add_argument("--terrain", default="generated", choices=("generated", "settled"))
    parser.add_argument("--map-seed", type=int, default=0)
    parser.add_argument("--stats", action="store_true", help="print the map's figures and play no matches")
    parser.add_argument("--map-picture", default=None, metavar="PATH", help="draw the map, with a legend")
    args = parser.parse_args(argv)

    if args.stats or args.map_picture:
        describe_map(args)
        if args.stats:
            return
    env = parallel_env(map_size=tuple(args.map_size), max_steps=args.max_steps, render_mode="rgb_array",
                       terrain=args.terrain, map_seed=args.map_seed)
    rng = np.random.default_rng(args.seed)
    steps_total, t0 = 0, time.perf_counter()
    for match in range(args.matches):
        obs, infos = env.reset(seed=args.seed + match)
        region = infos["player_0"]["region"]
        shots = np.zeros(2, int)
        hits = np.zeros(2, int)
        while env.agents:
            acts = random_legal_actions(rng, np.stack([obs[a]["head_masks"] for a in env.agents]))
            obs, rewards, _, _, infos = env.step({a: acts[i] for i, a in enumerate(env.agents)})
            shots += [infos[a]["num_shots"] for a in ("player_0", "player_1")]
            hits += [infos[a]["hits"].sum() for a in ("player_0", "player_1")]
            steps_total += 1
        winner = infos["player_0"]["winner"]
        result = "draw (timeout)" if winner == -1 else f"player_{winner} wins"
        print(f"match {match}: region {region}, {env.core.step_count} steps, {result}; "
              f"shots {shots.tolist()}, hits {hits.tolist()}", flush=True)
    elapsed = time.perf_counter() - t0
    print(f"{2 * steps_total / elapsed:,.0f} agent-steps/s including reset and picture-free play")
    if args.picture:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from pathlib import Path
        Path(args.picture).parent.mkdir(parents=True, exist_ok=True)
        plt.imsave(args.picture, env.render())
        print(f"wrote {Path(args.picture).resolve()}")


def describe_map(args) -> None:
    from pathlib import Path

    from envs.arena_map import generate_map
    from envs.map_stats import draw_map, format_stats, map_stats
    from envs.settled import plan_settled_map

    w, h = args.map_size
    if args.terrain == "settled":
        arena_map, plan = plan_settled_map(w, h, seed=args.map_seed)
    else:
        arena_map, plan = generate_map(w, h, seed=args.map_seed), None
    print(f"terrain {args.terrain}, map_seed {args.map_seed}")
    print(format_stats(map_stats(arena_map)))
    if args.map_picture:
        Path(args.map_picture).parent.mkdir(parents=True, exist_ok=True)
        draw_map(arena_map, args.map_picture, plan, f"terrain {args.terrain}, map_seed {args.map_seed}, "
                                                    f"{w:g} x {h:g} m")
        print(f"wrote {Path(args.map_picture).resolve()}")


if __name__ == "__main__":
    main()
