"""Evaluation matches: a policy against one fixed opponent, apart from training.

Win rates that decide anything (a curriculum step, a test) come from here,
not from training episodes: the weights are frozen, the opponent and the
number of matches are fixed, and every lane plays an assigned share of the
matches, so short matches (quick wins or quick losses) are not favoured by
stopping at the first matches to finish.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from envs import ArenaConfig
from league.train.collection import make_match_env
from league.figures import wilson_interval
from league.train.config import LeagueConfig, OpponentEntry
from models.policy import Policy


@dataclass(frozen=True)
class Evaluation:
    """Outcomes of the learner's seat over ``matches`` matches."""

    wins: int
    draws: int
    losses: int

    @property
    def matches(self) -> int:
        return self.wins + self.draws + self.losses

    @property
    def win_rate(self) -> float:
        return self.wins / max(self.matches, 1)

    def wilson_interval(self, z: float = 1.959964) -> tuple[float, float]:
        """The Wilson score interval of the win rate (95% by default)."""
        return wilson_interval(self.wins, self.matches, z)


@torch.no_grad()
def evaluate(policy: Policy, arena: ArenaConfig, opponent: OpponentEntry, matches: int, lanes: int = 16,
             seed: int = 0, greedy: bool = False, opponent_nsrl: bool = True) -> Evaluation:
    """Play ``matches`` matches of ``policy`` (seat 0, both spawn slots in turn) against ``opponent``;
    ``opponent_nsrl`` as ``league.opponent_nsrl`` (false: the arena's NSRL rules are the policy's only)."""
    league = LeagueConfig(opponents=[opponent], opponent_nsrl=opponent_nsrl)
    lanes = min(lanes, matches)
    env = make_match_env(arena, lanes, league, policy.config, seed=seed)
    quota = np.full(lanes, matches // lanes) + (np.arange(lanes) < matches % lanes)
    outcomes: list[int] = []
    played = np.zeros(lanes, dtype=np.int64)
    exploration = ExplorationType.DETERMINISTIC if greedy else ExplorationType.RANDOM
    td = env.reset()
    with set_exploration_type(exploration):
        while (played < quota).any():
            td = policy.actor(td)
            result, td = env.step_and_maybe_reset(td)
            ended = result.get(("next", "done")).squeeze(-1).numpy()
            outcome = result.get(("next", "outcome")).squeeze(-1).numpy()
            for lane in np.flatnonzero(ended):
                if played[lane] < quota[lane]:
                    outcomes.append(int(outcome[lane]))
                played[lane] += 1
    env.close()
    outcomes_array = np.array(outcomes)
    return Evaluation(wins=int((outcomes_array == 1).sum()), draws=int((outcomes_array == 0).sum()),
                      losses=int((outcomes_array == -1).sum()))
