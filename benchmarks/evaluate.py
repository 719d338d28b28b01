"""Evaluation speed: match-steps/s of a policy against bt_easy on the default map, one core.

A match-step is one decision of both combatants. Every evaluation (``league.evaluate``, the
curriculum's evaluation rounds, the experiments' measurements) plays through
``league.match.play_matches``; timed here one match at a time (``--lanes 1``) and with
``--lanes`` matches side by side, the policy's network run once per step for every lane.

The goal of issue 15 is 2,000 match-steps/s or more, through lane batching.

    python benchmarks/evaluate.py                       # an untrained default policy, about two minutes
    python benchmarks/evaluate.py --matches 16 --lanes 16 --max-steps 200
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from envs import ArenaConfig  # noqa: E402
from league.match import play_matches  # noqa: E402
from league.players import make_player_factory  # noqa: E402
from models.config import load_model_config  # noqa: E402
from models.policy import build_policy  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(prog="python benchmarks/evaluate.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--matches", type=int, default=32)
    parser.add_argument("--lanes", type=int, default=32)
    parser.add_argument("--max-steps", type=int, default=300, help="match timeout in decisions")
    parser.add_argument("--model", default="default", help="model preset (conf/model)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    policy = build_policy(load_model_config(args.model))
    arena = ArenaConfig(max_steps=args.max_steps)
    with tempfile.TemporaryDirectory() as tmp:
        weights = Path(tmp) / "policy.pt"
        torch.save(policy.networks.state_dict(), weights)
        spec = f"policy:{weights}" + ("" if args.model == "default" else f"@{args.model}")
        player, opponent = make_player_factory(spec), make_player_factory("bt_easy")
        play_matches(player, opponent, seeds=[0], max_steps=5)  # compile and warm up
        speed = {}
        for lanes in (1, args.lanes):
            start = time.perf_counter()
            results = play_matches(player, opponent, seeds=range(args.matches), lanes=lanes, arena=arena)
            speed[lanes] = sum(m.length for m in results.outcomes) / (time.perf_counter() - start)
    print(f"default map, {args.max_steps}-step matches against bt_easy, one core, model {args.model}, "
          f"{args.matches} matches")
    print(f"one match at a time:        {speed[1]:8,.0f} match-steps/s")
    print(f"{args.lanes:>2} lanes side by side:     {speed[args.lanes]:8,.0f} match-steps/s")

if __name__ == "__main__":
    main()
