"""Elo ratings: an online update per match, and a batch fit over the whole history.

The online rating moves after every match (K-factor update), with anchored
players (the behaviour-tree levels) held at fixed ratings so that the scale
means the same across runs. Online ratings depend on the order of play, and
chained self-play ratings inflate; the batch rating is therefore the one the
leaderboard shows: a Bradley-Terry maximum-likelihood fit over every match
(a draw counts half a win for each side), anchored the same way, with
bootstrap 95% intervals from resampled match histories.

A match of a player against itself (mirror self-play) says nothing about its
strength: it is kept in the history but never rated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

ELO_SCALE = 400.0 / math.log(10.0)  # rating points per unit of log-strength
DEFAULT_RATING = 1000.0
# The behaviour-tree levels' fixed ratings: the scale's reference points in every run.
BT_ANCHORS = {"bt_easy": 800.0, "bt_medium": 1000.0, "bt_hard": 1200.0}
# A virtual draw of every player against a player of DEFAULT_RATING keeps the
# fit finite for players that never lost (or never won).
PRIOR_DRAWS = 1.0


def expected_score(rating_a: float, rating_b: float) -> float:
    """Probability-weighted score of a against b: 1 / (1 + 10^(-(Ra - Rb) / 400))."""
    return 1.0 / (1.0 + 10.0 ** (-(rating_a - rating_b) / 400.0))


def online_update(rating_a: float, rating_b: float, score_a: float, k: float = 16.0,
                  a_anchored: bool = False, b_anchored: bool = False) -> tuple[float, float]:
    """Ratings after one match; score_a is 1 (a won), 0.5 (draw) or 0 (a lost).
    An anchored player keeps its rating."""
    if not 0.0 <= score_a <= 1.0:
        raise ValueError(f"score_a={score_a!r}, expected 1 (win), 0.5 (draw) or 0 (loss)")
    delta = k * (score_a - expected_score(rating_a, rating_b))
    return (rating_a if a_anchored else rating_a + delta,
            rating_b if b_anchored else rating_b - delta)


@dataclass(frozen=True)
class MatchResult:
    """One match for rating purposes: a's score against b."""

    a: str
    b: str
    score_a: float

    @property
    def rated(self) -> bool:
        """False for a player against itself: such a match moves no rating."""
        return self.a != self.b


def replay_online(results: Iterable[MatchResult], anchors: Mapping[str, float] | None = None,
                  k: float = 16.0) -> dict[str, float]:
    """The online ratings after ``results`` in order, every player starting at
    DEFAULT_RATING (an anchored one at its anchor): what a store that applied
    :func:`online_update` after each match holds."""
    anchors = dict(anchors or {})
    ratings: dict[str, float] = {}
    for r in results:
        for name in (r.a, r.b):
            ratings.setdefault(name, anchors.get(name, DEFAULT_RATING))
        if r.rated:
            ratings[r.a], ratings[r.b] = online_update(ratings[r.a], ratings[r.b], r.score_a, k,
                                                       r.a in anchors, r.b in anchors)
    return ratings


def fit_ratings(results: Sequence[MatchResult], anchors: Mapping[str, float] | None = None,
                players: Iterable[str] = (), iterations: int = 2000, tol: float = 1e-9) -> dict[str, float]:
    """Bradley-Terry maximum-likelihood Elo ratings of every player in results
    (and of ``players`` with no matches), anchored players fixed.

    Minorise-maximise iterations (Hunter 2004) on strengths gamma = e^(R / scale).
    Matches of a player against itself are left out."""
    anchors = dict(anchors or {})
    results = [r for r in results if r.rated]
    names = sorted(set(players) | {r.a for r in results} | {r.b for r in results} | set(anchors))
    if not names:
        return {}
    index = {n: i for i, n in enumerate(names)}
    n = len(names)
    wins = np.zeros((n, n))  # wins[i, j]: i's score against j, summed
    for r in results:
        if not 0.0 <= r.score_a <= 1.0:
            raise ValueError(f"match {r.a} vs {r.b}: score {r.score_a!r}, expected 1, 0.5 or 0")
        i, j = index[r.a], index[r.b]
        wins[i, j] += r.score_a
        wins[j, i] += 1.0 - r.score_a
    games = wins + wins.T
    fixed = np.array([name in anchors for name in names])
    log_gamma = np.array([(anchors.get(name, DEFAULT_RATING) - DEFAULT_RATING) / ELO_SCALE for name in names])
    prior = PRIOR_DRAWS if PRIOR_DRAWS > 0 else 0.0
    total_wins = wins.sum(axis=1) + 0.5 * prior
    for _ in range(iterations):
        gamma = np.exp(log_gamma)
        denom = (games / (gamma[:, None] + gamma[None, :])).sum(axis=1) + prior / (gamma + 1.0)
        new = np.log(np.maximum(total_wins, 1e-12) / denom)
        new = np.where(fixed, log_gamma, new)
        if not fixed.any():
            new -= new.mean()
        if np.max(np.abs(new - log_gamma)) < tol:
            log_gamma = new
            break
        log_gamma = new
    return {name: float(DEFAULT_RATING + ELO_SCALE * lg) for name, lg in zip(names, log_gamma)}


def bootstrap_intervals(results: Sequence[MatchResult], anchors: Mapping[str, float] | None = None,
                        samples: int = 200, seed: int = 0, level: float = 0.95) -> dict[str, tuple[float, float]]:
    """Per player the (low, high) interval of the batch rating over match
    histories resampled with replacement."""
    results = [r for r in results if r.rated]
    if not results:
        return {}
    rng = np.random.default_rng(seed)
    players = {r.a for r in results} | {r.b for r in results}
    draws: dict[str, list[float]] = {p: [] for p in players}
    for _ in range(samples):
        pick = rng.integers(len(results), size=len(results))
        fit = fit_ratings([results[i] for i in pick], anchors, players=players, iterations=400, tol=1e-6)
        for p in players:
            draws[p].append(fit[p])
    lo, hi = (1.0 - level) / 2.0 * 100.0, (1.0 + level) / 2.0 * 100.0
    return {p: (float(np.percentile(v, lo)), float(np.percentile(v, hi))) for p, v in draws.items()}
