"""Evaluation matches of any player against an opponent, with 95% intervals.

    python -m league.evaluate PLAYER [--opponent bt_easy] [--matches 100] [--map-size W H] [--max-steps N]
                              [--replays DIR]

PLAYER is ``random``, a BT level (``bt_medium``), ``policy:<weights file>[@<model preset>][:greedy]``,
``onnx:<exported .onnx>[:greedy]`` (``python -m league.export``),
or a training run's directory: then every checkpoint of the run is played in
turn, giving the win rate over training (a curve; ``--plot`` draws it), in the
arena the run trained in (its map, timeout and NSRL rules; ``--map-size`` and
``--max-steps`` override them). Matches cycle over the eight spawn regions and
alternate spawn slots. ``--replays DIR`` saves every match's replay there
(``docs/replays.md``; ``python -m league.watch`` draws one).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from envs import make_config
from league.figures import plot_winrate, wilson_interval
from league.match import MatchResults, play_matches
from league.players import PlayerFactory, make_player_factory


def evaluate_player(player: PlayerFactory, opponent: PlayerFactory, matches: int, seed: int = 0,
                    replays: str | Path | None = None, **env_overrides) -> MatchResults:
    return play_matches(player, opponent, seeds=range(seed, seed + matches), replays=replays, **env_overrides)


def describe(name: str, results: MatchResults) -> str:
    score = results.wins + 0.5 * results.draws
    lo, hi = wilson_interval(score, results.matches)
    return (f"{name}: {results.wins} W / {results.draws} D / {results.losses} L over {results.matches} matches, "
            f"score {100 * score / max(results.matches, 1):.1f}% (95% interval {100 * lo:.1f}-{100 * hi:.1f}%)")


def run_config(run_dir: Path):
    """The training config a run directory saved (``config.yaml``)."""
    from omegaconf import OmegaConf

    from league.train.config import to_train_config

    if not (run_dir / "config.yaml").is_file():
        raise SystemExit(f"{run_dir} is not a training run: it has no config.yaml")
    return to_train_config(OmegaConf.load(run_dir / "config.yaml"))


def run_checkpoints(run_dir: Path):
    """(frames, player factory) of every checkpoint of a training run, oldest first."""
    import torch

    from league.train.checkpoints import list_checkpoints
    from league.train.opponents import FrozenPolicy, PolicyPlayer
    from models.policy import build_policy
    from models.snapshots import save_policy_weights

    config = run_config(run_dir)
    scratch = Path(tempfile.mkdtemp(prefix="evaluate-"))
    for path in list_checkpoints(run_dir / "checkpoints"):
        state = torch.load(path, map_location="cpu", weights_only=True)
        networks = build_policy(config.model).networks
        networks.load_state_dict(state["networks"])
        snapshot = scratch / path.name
        save_policy_weights(networks, snapshot)
        frames = int(state["counters"]["frames"])
        frozen = FrozenPolicy(config.model, snapshot)
        yield frames, (lambda frozen=frozen: PolicyPlayer(frozen))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("player")
    parser.add_argument("--opponent", default="bt_easy")
    parser.add_argument("--matches", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--map-size", type=float, nargs=2, default=None, metavar=("W", "H"),
                        help="default: a run's own, else 1000 400")
    parser.add_argument("--max-steps", type=int, default=None, help="default: a run's own, else 1500")
    parser.add_argument("--plot", default=None, help="with a run directory: write the win-rate curve here")
    parser.add_argument("--replays", default=None, metavar="DIR",
                        help="save every match's replay here (a run directory: one folder per checkpoint)")
    args = parser.parse_args(argv)
    if args.matches < 1:
        parser.error("--matches must be at least 1")
    overrides = {} if args.map_size is None else {"map_size": tuple(args.map_size)}
    if args.max_steps is not None:
        overrides["max_steps"] = args.max_steps
    opponent = make_player_factory(args.opponent)
    run_dir = Path(args.player)
    if run_dir.is_dir():
        # the game the run was trained in: a pure-RL run is measured without the NSRL rules
        arena = make_config(run_config(run_dir).env, **overrides)
        curve = []
        for frames, player in run_checkpoints(run_dir):
            replays = None if args.replays is None else Path(args.replays) / f"frames_{frames}"
            results = evaluate_player(player, opponent, args.matches, args.seed, config=arena, replays=replays)
            print(describe(f"{run_dir.name} at {frames} frames", results), flush=True)
            curve.append((frames, results.wins + 0.5 * results.draws, results.matches))
        if not curve:
            raise SystemExit(f"{run_dir} has no checkpoints")
        if args.plot:
            plot_winrate({run_dir.name: curve}, Path(args.plot), args.opponent, measure="score (a draw counts half)")
            print(f"wrote {args.plot}")
        return
    arena = make_config(**{"max_steps": 1500, **overrides})
    results = evaluate_player(make_player_factory(args.player), opponent, args.matches, args.seed, config=arena,
                              replays=args.replays)
    print(describe(f"{args.player} vs {args.opponent}", results))
    if args.replays:
        print(f"replays in {Path(args.replays).resolve()}")


if __name__ == "__main__":
    main()
