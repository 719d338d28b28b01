"""Learning benchmark: how far the default stack gets in a wall-clock budget on this machine.

    python benchmarks/learning.py [--minutes 10] [--opponents bt_static bt_easy] [--matches 96]
                                  [--experiment quickstart] [--run-dir DIR] [-- OVERRIDE ...]

Trains ``python -m league.run +experiment=EXPERIMENT time_limit_minutes=MINUTES`` (a checkpoint
every ``--checkpoint-s`` seconds), then plays the final weights against each opponent in the
arena the run trained in, without any curriculum help (no intel pings, the arena's spawn
distances, every region, both spawn slots), and prints the win rate with its 95% Wilson interval,
the minutes and the frames it took. Every checkpoint is played against each opponent
(``--curve-matches``) for the learning curves, drawn in ``RUN_DIR/learning.png`` (numbers in
``learning.json``).

Overrides after ``--`` go to the training command (e.g. ``-- seed=1 algo.lr=5e-4``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def train(experiment: str, minutes: float, run_dir: Path, checkpoint_s: float, overrides: list[str]) -> float:
    """Run the training program; its wall-clock seconds, start-up (and kernel compilation) included."""
    # the budget is the wall clock: the frame budget is lifted so that the time limit ends the run
    command = [sys.executable, "-m", "league.run", f"+experiment={experiment}", f"time_limit_minutes={minutes}",
               "collector.total_frames=1000000000",
               f"hydra.run.dir={run_dir}", f"logger.checkpoint_seconds={checkpoint_s}", "logger.keep_checkpoints=1000",
               "logger.progress_bar=false", *overrides]
    print("$", " ".join(command), flush=True)
    start = time.monotonic()
    subprocess.run(command, cwd=ROOT, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    return time.monotonic() - start


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0, help="training budget (the loop's wall clock)")
    parser.add_argument("--experiment", default="quickstart")
    parser.add_argument("--opponents", nargs="+", default=["bt_static", "bt_easy"])
    parser.add_argument("--matches", type=int, default=96, help="final evaluation matches per opponent")
    parser.add_argument("--curve-matches", type=int, default=48, help="matches per checkpoint of the curve")
    parser.add_argument("--checkpoint-s", type=float, default=60.0)
    parser.add_argument("--run-dir", type=Path, default=None, help="default: outputs/learning/<date_time>")
    parser.add_argument("--evaluate-only", action="store_true", help="evaluate an existing --run-dir")
    parser.add_argument("--seed", type=int, default=10_000, help="of the evaluation matches")
    args, overrides = parser.parse_known_args(argv)
    overrides = [o for o in overrides if o != "--"]
    run_dir = args.run_dir or ROOT / "outputs" / "learning" / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")

    import torch

    torch.set_num_threads(1)
    from envs.config import make_config
    from league.evaluate import evaluate_policy, run_config
    from league.figures import plot_winrate, wilson_interval
    from league.train.checkpoints import list_checkpoints, read_checkpoint
    from models.policy import build_policy

    wall_s = None
    if not args.evaluate_only:
        wall_s = train(args.experiment, args.minutes, run_dir, args.checkpoint_s, overrides)
    config = run_config(run_dir)
    arena = make_config(config.env)  # the run's arena as configured: the curriculum's help is per match only
    policy = build_policy(config.model)
    checkpoints = list_checkpoints(run_dir / "checkpoints")
    if not checkpoints:
        raise SystemExit(f"{run_dir} has no checkpoints")

    def play(path: Path, opponent: str, matches: int):
        state = read_checkpoint(path)
        policy.networks.load_state_dict(state["networks"])
        result = evaluate_policy(policy, arena, opponent, matches, lanes=16, seed=args.seed,
                                 opponent_nsrl=config.league.opponent_nsrl)  # the opponent plays as in training
        return state["counters"], result

    curves = {opponent: [] for opponent in args.opponents}
    for path in checkpoints:
        for opponent, points in curves.items():
            counters, result = play(path, opponent, args.curve_matches)
            points.append((counters["frames"], result.wins, result.matches))
            print(f"  {counters['frames']:>9,} frames, {counters['seconds'] / 60:5.1f} min: "
                  f"{100 * result.win_rate:5.1f}% won vs {opponent} ({result.matches} matches)", flush=True)
    plot_winrate({f"vs {opponent}": points for opponent, points in curves.items()}, run_dir / "learning.png",
                 "BT levels", title=f"{args.experiment}: win rate over training (2 cores, 95% Wilson intervals)")

    summary = {"run_dir": str(run_dir), "experiment": args.experiment, "overrides": overrides,
               "wall_minutes": None if wall_s is None else wall_s / 60, "curves": curves, "final": {}}
    counters = read_checkpoint(checkpoints[-1])["counters"]
    print(f"\n{args.experiment}: {counters['frames']:,} frames in {counters['seconds'] / 60:.1f} min of training"
          + ("" if wall_s is None else f" ({wall_s / 60:.1f} min wall clock with start-up)"))
    for opponent in args.opponents:
        _, result = play(checkpoints[-1], opponent, args.matches)
        lo, hi = wilson_interval(result.wins, result.matches)
        summary["final"][opponent] = {"wins": result.wins, "draws": result.draws, "losses": result.losses,
                                      "win_rate": result.win_rate, "interval": [lo, hi]}
        print(f"  vs {opponent:<10} {100 * result.win_rate:5.1f}% won (95% interval {100 * lo:.1f}-{100 * hi:.1f}%), "
              f"{result.wins} W / {result.draws} D / {result.losses} L over {result.matches} matches", flush=True)
    summary["frames"], summary["training_minutes"] = counters["frames"], counters["seconds"] / 60
    (run_dir / "learning.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {run_dir / 'learning.png'} and {run_dir / 'learning.json'}")


if __name__ == "__main__":
    main()
