"""Who plays whom, and where: small pure functions of the league's state and a RNG.

Nothing here trains or plays; the training loop asks, and learns from what it
is given (the ghost-trainer split of ML-Agents).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from league.bt import BTLevel, load_level

# Prioritised fictitious self-play weightings of the learner's win rate p
# against an opponent (AlphaStar): "hard" favours opponents it loses to,
# "variance" those it beats about half the time.
PFSP_WEIGHTINGS = {
    "hard": lambda p: (1.0 - p) ** 2,
    "variance": lambda p: p * (1.0 - p),
    "linear": lambda p: 1.0 - p,
    "uniform": lambda p: np.ones_like(p),
}
NUM_REGIONS = 8
# Virtual draws behind every PFSP win rate (and a region's): one match moves a rate from 0.5 to 0.6 or
# 0.4 at most, so a single early result does not decide how often an opponent is played.
PRIOR_GAMES = 4.0


def decayed_tally(tally: tuple[float, float], score: float, decay: float) -> tuple[float, float]:
    """(score, games) of the learner against an opponent after one more match, every earlier match
    weighing ``decay`` times less (AlphaStar's payoff: the rate follows the learner as it is now;
    decay 1 keeps lifetime tallies)."""
    return decay * tally[0] + score, decay * tally[1] + 1.0


def tally_win_rate(tally: tuple[float, float], prior_games: float = PRIOR_GAMES) -> float:
    """The score rate of a tally with ``prior_games`` virtual draws: 0.5 for an unplayed opponent."""
    return (tally[0] + 0.5 * prior_games) / (tally[1] + prior_games)


@dataclass(frozen=True)
class OpponentMix:
    """Shares of the three opponent kinds; experiments set them."""

    latest_self: float = 0.35  # mirror self-play against the current weights
    snapshots: float = 0.45  # past snapshots, drawn by PFSP
    bt: float = 0.2  # behaviour-tree levels, drawn by PFSP too
    pfsp_weighting: str = "hard"

    def __post_init__(self):
        shares = (self.latest_self, self.snapshots, self.bt)
        if min(shares) < 0 or sum(shares) <= 0:
            raise ValueError(f"opponent mix {shares}: shares must be >= 0 and not all 0")
        if self.pfsp_weighting not in PFSP_WEIGHTINGS:
            raise ValueError(f"pfsp_weighting {self.pfsp_weighting!r}, expected one of {sorted(PFSP_WEIGHTINGS)}")


def pfsp_probabilities(win_rates: Sequence[float], weighting: str = "hard") -> np.ndarray:
    """Sampling probabilities of opponents from the learner's win rate against each."""
    p = np.clip(np.asarray(win_rates, dtype=np.float64), 0.0, 1.0)
    w = PFSP_WEIGHTINGS[weighting](p)
    if w.sum() <= 0:  # the learner beats everyone: fall back to uniform
        w = np.ones_like(p)
    return w / w.sum()


LATEST_SELF = "self"


def choose_opponent(snapshots: Sequence[str], bt_levels: Sequence[str], win_rate: Mapping[str, float],
                    mix: OpponentMix, rng: np.random.Generator) -> str:
    """The opponent of the next match: LATEST_SELF, a snapshot or a BT level.

    A kind with no candidate gives its share to the others."""
    kinds = [("self", mix.latest_self, [LATEST_SELF]), ("snapshot", mix.snapshots, list(snapshots)),
             ("bt", mix.bt, list(bt_levels))]
    kinds = [(k, share, pool) for k, share, pool in kinds if pool and share > 0]
    if not kinds:
        return LATEST_SELF
    shares = np.array([share for _, share, _ in kinds])
    _, _, pool = kinds[rng.choice(len(kinds), p=shares / shares.sum())]
    if len(pool) == 1:
        return pool[0]
    probs = pfsp_probabilities([win_rate.get(name, 0.5) for name in pool], mix.pfsp_weighting)
    return pool[rng.choice(len(pool), p=probs)]


@dataclass(frozen=True)
class LeagueView:
    """What matchmaking reads of the league: its state as of one published version."""

    snapshots: tuple[str, ...] = ()  # the learner's past snapshots
    bt_levels: tuple[str, ...] = ()  # the BT levels to play (the current one alone in a curriculum)
    win_rate: Mapping[str, float] = field(default_factory=dict)  # the learner's score rate against each
    region_win_rate: tuple[float, ...] = (0.5,) * NUM_REGIONS  # the learner's score rate in each region


def choose_matchup(view: LeagueView, mix: OpponentMix, region_mode: str, regions: Sequence[int] | None,
                   rng: np.random.Generator) -> tuple[str, int]:
    """(opponent, spawn region) of the next match: ``choose_opponent``, then a region from
    ``region_probabilities`` restricted to ``regions`` (None: all eight)."""
    name = choose_opponent(view.snapshots, view.bt_levels, view.win_rate, mix, rng)
    probs = region_probabilities(view.region_win_rate, region_mode)
    if regions is not None:
        probs = np.where(np.isin(np.arange(NUM_REGIONS), list(regions)), probs, 0.0)
        probs /= probs.sum()
    return name, int(rng.choice(NUM_REGIONS, p=probs))


def region_probabilities(win_rate_by_region: Sequence[float], mode: str = "hard") -> np.ndarray:
    """Where to play next: "hard" draws regions where the learner wins least
    more often ((1 - p)^2 with a floor so no region is starved); "uniform" all alike."""
    p = np.asarray(win_rate_by_region, dtype=np.float64)
    if p.shape != (NUM_REGIONS,):
        raise ValueError(f"win rates for {p.shape} regions, expected {NUM_REGIONS}")
    if mode == "uniform":
        return np.full(NUM_REGIONS, 1.0 / NUM_REGIONS)
    if mode != "hard":
        raise ValueError(f"region curriculum {mode!r}, expected 'hard' or 'uniform'")
    w = (1.0 - np.clip(p, 0.0, 1.0)) ** 2 + 0.05
    return w / w.sum()


def curriculum_floor(floors: Sequence[bool], current: int) -> int:
    """The lowest stage the curriculum may go back to from stage ``current``: the highest stage at or
    below it marked ``floor`` (stage 0 when none is). The curriculum never goes below the highest floor it
    has reached, so that floor is the highest one at or below where it is."""
    return max([i for i in range(min(current, len(floors) - 1) + 1) if floors[i]], default=0)


def review_stage(floors: Sequence[bool], current: int) -> int | None:
    """The stage a curriculum at stage ``current`` rehearses (``league.curriculum_review``): the highest
    stage below it marked ``floor``, what the learner mastered last; None when there is none."""
    return max([i for i in range(min(current, len(floors))) if floors[i]], default=None)


def next_curriculum_stage(current: int, stages: int, eval_win_rate: float, eval_games: int, threshold: float,
                          min_games: int, demote_below: float = 0.0, floor: int = 0) -> int:
    """The curriculum stage to train at next, from the win rate of an evaluation round (never training
    episodes) of at least ``min_games`` matches: one stage up once it reaches ``threshold``, one down when it
    is below ``demote_below`` (0: never), never past the last stage or below ``floor``."""
    if not 0 <= current < stages:
        raise ValueError(f"curriculum stage {current} is not one of the {stages} stages")
    if eval_games < min_games:
        return current
    if eval_win_rate >= threshold and current + 1 < stages:
        return current + 1
    if eval_win_rate < demote_below and current - 1 >= max(floor, 0):
        return current - 1
    return current


def next_curriculum_level(levels: Sequence[str], current: str, eval_win_rate: float, eval_games: int,
                          threshold: float, min_games: int) -> str:
    """``next_curriculum_stage`` over a list of level names, moving up only."""
    if current not in levels:
        raise ValueError(f"curriculum level {current!r} is not one of {list(levels)}")
    i = list(levels).index(current)
    return levels[next_curriculum_stage(i, len(levels), eval_win_rate, eval_games, threshold, min_games)]


# -- who the learner is, the kinds of opponent, a curriculum stage's opponent --------------------------

LEARNER_NAME = "learner"  # the learner's player name in the league store
# Every kind of opponent; a match's kind is logged as its index here.
OPPONENT_KINDS = ("mirror", "random", "bt", "snapshot")
MIRROR, RANDOM, BT, SNAPSHOT = range(len(OPPONENT_KINDS))


STAGE_KEY = "curriculum_stage"  # store state and published fact: the index of the curriculum's current stage
RANDOM_OPPONENT = "random"  # a curriculum stage's opponent playing random legal actions (not a BT level)
STAGE_KNOBS = ("reaction_s", "aim_error_deg")  # the BTLevel knobs a curriculum stage may override


def stage_overrides(stage) -> dict[str, float]:
    """The BT knobs a curriculum stage (``league.train.config.CurriculumStage``) sets, in STAGE_KNOBS order."""
    return {k: float(getattr(stage, k)) for k in STAGE_KNOBS if getattr(stage, k) is not None}


def stage_player(stage) -> tuple[str, str]:
    """(name, kind) of a stage's opponent in the league store: the level itself (``bt_easy``, anchored
    for the BT_ANCHORS levels), or an unanchored player of its own when the stage overrides knobs
    (``bt_easy[reaction_s=2,aim_error_deg=4]``), so a weakened level never counts as the real one."""
    if stage.opponent == RANDOM_OPPONENT:
        return RANDOM_OPPONENT, "random"
    knobs = ",".join(f"{k}={v:g}" for k, v in stage_overrides(stage).items())
    return (f"{stage.opponent}[{knobs}]" if knobs else stage.opponent), "bt"


def stage_level(stage) -> BTLevel | None:
    """A stage's BT level with its knob overrides (validated; ValueError names the knob), None for random."""
    if stage.opponent == RANDOM_OPPONENT:
        return None
    level = load_level(stage.opponent)
    overrides = stage_overrides(stage)
    if not overrides:
        return level
    return dataclasses.replace(level, name=stage_player(stage)[0], **overrides).validate()


def stage_options(stage) -> dict:
    """The arena's reset options of a stage's matches (``envs.parallel_env(...).reset(options=...)``):
    ``intel_ping_s`` and ``penalty_scale``, and ``spawn_distance`` (min, max) unless the stage keeps the arena's."""
    options = {"intel_ping_s": float(stage.intel_ping_s), "penalty_scale": float(stage.penalty_scale)}
    if stage.spawn_distance is not None:
        options["spawn_distance"] = tuple(float(d) for d in stage.spawn_distance)
    return options
