"""Evaluation matches of any player against an opponent, with 95% intervals.

    python -m league.evaluate PLAYER [--opponent bt_easy] [--matches 100] [--map-size W H] [--max-steps N]
                              [--replays DIR]

PLAYER is ``random``, a BT level (``bt_medium``),
``policy:<run dir|checkpoint|snapshot>[@<model preset>][:greedy]`` (a run directory: its newest
checkpoint), ``onnx:<exported .onnx>[:greedy]`` (``python -m league.export``),
or a training run's directory: then every checkpoint of the run is played in
turn, giving the win rate over training (a curve; ``--plot`` draws it). A run's
weights play in the arena the run trained in (its map, timeout and NSRL rules;
``--map-size`` and ``--max-steps`` override them); other players on the paper's
map with 1500-step matches. Matches cycle over the eight spawn regions and
alternate spawn slots. ``--replays DIR`` saves every match's replay there
(``docs/replays.md``; ``python -m league.watch`` draws one).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from envs import make_config
from league.cli import ArgumentParser, prog
from league.figures import figures_to_tensorboard, plot_winrate, wilson_interval
from league.match import MatchResults, play_matches
from league.players import PLAYER_CHOICES, PlayerFactory, make_player_factory, player_run
from league.runs import RunError, run_config


# Matches side by side: a policy player's inference batched across them, the arena's steps and the BT's ticks
# one after another. On 2 cores, a default policy against bt_easy: 8 lanes about 420 match-steps/s, 32 lanes
# 730-960 (benchmarks/evaluate.py).
EVAL_LANES = 32


def evaluate_player(player: PlayerFactory, opponent: PlayerFactory, matches: int, seed: int = 0,
                    replays: str | Path | None = None, opponent_nsrl: bool = True, lanes: int = EVAL_LANES,
                    **env_overrides) -> MatchResults:
    """``matches`` matches (the regions in turn, sides swapped) of ``player`` (player A) against ``opponent``;
    ``opponent_nsrl`` as the player's run trained (``league.opponent_nsrl``: whether a BT opponent gets the
    arena's NSRL rules too)."""
    return play_matches(player, opponent, seeds=range(seed, seed + matches), lanes=lanes, replays=replays,
                        opponent_nsrl=opponent_nsrl, **env_overrides)


def evaluate_policy(policy, arena, opponent: str, matches: int, seed: int = 0, lanes: int = 16,
                    greedy: bool = False, opponent_nsrl: bool = True) -> MatchResults:
    """A policy in memory (``models.policy.Policy``, e.g. a checkpoint's networks) against the player
    ``opponent`` (a BT level's name, ``random``, ...): ``evaluate_player`` with its current weights frozen."""
    from league.players import FrozenPolicy, PolicyPlayer

    frozen = FrozenPolicy(policy.config, None, greedy=greedy, weights=policy.networks.state_dict())
    return evaluate_player(lambda: PolicyPlayer(frozen), make_player_factory(opponent), matches, seed,
                           opponent_nsrl=opponent_nsrl, lanes=lanes, arena=arena)


def describe(name: str, results: MatchResults) -> str:
    score = results.wins + 0.5 * results.draws
    lo, hi = wilson_interval(score, results.matches)
    return (f"{name}: {results.wins} W / {results.draws} D / {results.losses} L over {results.matches} matches, "
            f"score {100 * score / max(results.matches, 1):.1f}% (95% interval {100 * lo:.1f}-{100 * hi:.1f}%)")


def run_checkpoints(run_dir: Path):
    """(frames, player factory) of every checkpoint of a training run, oldest first."""
    import torch

    from league.train.checkpoints import list_checkpoints
    from league.players import FrozenPolicy, PolicyPlayer

    config = run_config(run_dir)
    for path in list_checkpoints(run_dir / "checkpoints"):
        frames = int(torch.load(path, map_location="cpu", weights_only=True)["counters"]["frames"])
        frozen = FrozenPolicy(config.model, path)
        yield frames, (lambda frozen=frozen: PolicyPlayer(frozen))


def _player(parser: argparse.ArgumentParser, flag: str, spec: str) -> PlayerFactory:
    try:
        return make_player_factory(spec)
    except ValueError as err:  # an unknown name, a missing file, weights that fit no network
        parser.error(f"{flag}: {err}")


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser("league.evaluate", __doc__)
    parser.add_argument("player", help="the player to measure, or a run directory (every checkpoint)")
    parser.add_argument("--opponent", default="bt_easy", metavar="OPPONENT",
                        help=f"default bt_easy; one of {PLAYER_CHOICES}")
    parser.add_argument("--matches", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--map-size", type=float, nargs=2, default=None, metavar=("W", "H"),
                        help="default: a run's own, else 1000 400")
    parser.add_argument("--max-steps", type=int, default=None, help="default: a run's own, else 1500")
    parser.add_argument("--plot", default=None, help="with a run directory: write the win-rate curve here "
                        "(and into the run's tensorboard)")
    parser.add_argument("--lanes", type=int, default=EVAL_LANES,
                        help="matches played side by side, a policy's inference batched across them (results "
                             "of a sampling policy depend on it: one random stream per network)")
    parser.add_argument("--replays", default=None, metavar="DIR",
                        help="save every match's replay here (a run directory: one folder per checkpoint)")
    args = parser.parse_args(argv)
    if args.matches < 1:
        parser.error("--matches must be at least 1")
    if args.lanes < 1:
        parser.error("--lanes must be at least 1")
    import torch

    # one thread per process, as training's workers: with torch's default threads a policy's small
    # per-step inference ran evaluation at 13-26 match-steps/s on 2 cores, against 161 with one
    torch.set_num_threads(1)
    overrides = {} if args.map_size is None else {"map_size": tuple(args.map_size)}
    if args.max_steps is not None:
        overrides["max_steps"] = args.max_steps
    opponent = _player(parser, "--opponent", args.opponent)
    run_dir = Path(args.player)
    if run_dir.is_dir():
        # the game the run was trained in: a pure-RL run is measured without the NSRL rules, and a BT
        # opponent gets them only if it had them in training
        try:
            trained = run_config(run_dir)
            arena = make_config(trained.env, **overrides)
        except RunError as err:
            raise SystemExit(f"{prog('league.evaluate')}: {err}; expected a run directory or a player "
                             f"({PLAYER_CHOICES})") from None
        curve = []
        for frames, player in run_checkpoints(run_dir):
            replays = None if args.replays is None else Path(args.replays) / f"frames_{frames}"
            results = evaluate_player(player, opponent, args.matches, args.seed, arena=arena, replays=replays,
                                      opponent_nsrl=trained.league.opponent_nsrl, lanes=args.lanes)
            print(describe(f"{run_dir.name} at {frames} frames", results), flush=True)
            curve.append((frames, results.wins + 0.5 * results.draws, results.matches))
        if not curve:
            raise SystemExit(f"{run_dir} has no checkpoints")
        if args.plot:
            plot_winrate({run_dir.name: curve}, Path(args.plot), args.opponent, measure="score (a draw counts half)")
            figures_to_tensorboard(run_dir / "tensorboard", {f"eval/score_vs_{args.opponent}": Path(args.plot)},
                                   curve[-1][0])
            print(f"wrote {args.plot}, and the figure into {run_dir / 'tensorboard'}")
        print(f"next: python -m league.evaluate policy:{args.player} --opponent {args.opponent} --matches 100"
              "   # the newest weights, more matches")
        return
    player = _player(parser, "player", args.player)
    trained = player_run(args.player) or player_run(args.opponent)
    trained_in = None if trained is None else trained.env
    arena = make_config(trained_in, **overrides) if trained_in is not None else \
        make_config(**{"max_steps": 1500, **overrides})
    results = evaluate_player(player, opponent, args.matches, args.seed, arena=arena, replays=args.replays,
                              opponent_nsrl=True if trained is None else trained.league.opponent_nsrl,
                              lanes=args.lanes)
    where = "its run's arena: " if trained_in is not None else ""
    print(describe(f"{args.player} vs {args.opponent}", results) + f", in {where}{arena.map_size[0]:.0f} x "
          f"{arena.map_size[1]:.0f} m, {arena.max_steps}-step matches")
    if args.replays:
        print(f"replays in {Path(args.replays).resolve()}")


if __name__ == "__main__":
    main()
