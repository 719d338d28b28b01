"""Elo ratings: an online update per match, and a batch fit over the whole history.

The online rating moves after every match (K-factor update), with anchored
players held at fixed ratings so that the scale means the same across runs.
Online ratings depend on the order of play, and chained self-play ratings
inflate; the batch rating is therefore the one the leaderboard shows: a
Bradley-Terry maximum-likelihood fit over every match (a draw counts half a
win for each side), anchored the same way, with bootstrap 95% intervals from
resampled match histories.

**Anchors.** One behaviour-tree level (``ANCHOR``: ``bt_medium`` at 1000) is
anchored; the other levels are rated by the fit, from BT-vs-BT matches played
in the run's own arena (``league.manager.calibrate``), so the gaps between
levels are those of this arena, not a fixed 200. A store without such
matches keeps the older fixed anchors (``BT_ANCHORS``).

**Prior.** An unbeaten player has no finite maximum-likelihood rating, so
every player gets ``PRIOR_DRAWS`` virtual draws, spread over the opponents it
really played in proportion to its games (as BayesElo spreads its prior).
The prior pulls a player toward the level of its own opponents, never toward
a fixed 1000, so a strong player is not pulled down by the ratings of
players it never met. A player above every BT level is reported with a lower
bound (``league.report``).

A match of a player against itself (mirror self-play) says nothing about its
strength: it is kept in the history but never rated. A player with no rated
match has no rating (NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

ELO_SCALE = 400.0 / math.log(10.0)  # rating points per unit of log-strength
DEFAULT_RATING = 1000.0
# The one anchored behaviour-tree level when the levels are calibrated by BT-vs-BT matches.
ANCHOR = ("bt_medium", 1000.0)
# The older fixed ratings of the BT levels: the start of the calibrated levels' online ratings, and the
# anchors of a store without calibration matches.
BT_ANCHORS = {"bt_easy": 800.0, "bt_medium": 1000.0, "bt_hard": 1200.0}
# Virtual draws per player, spread over its own opponents: keeps the fit finite for unbeaten players.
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
class RatedGame:
    """One match for rating purposes: a's score against b."""

    a: str
    b: str
    score_a: float

    @property
    def rated(self) -> bool:
        """False for a player against itself: such a match moves no rating."""
        return self.a != self.b


def replay_online(results: Iterable[RatedGame], anchors: Mapping[str, float] | None = None,
                  k: float = 16.0, initial: Mapping[str, float] | None = None) -> dict[str, float]:
    """The online ratings after ``results`` in order, every player starting at its ``initial`` rating
    (DEFAULT_RATING when not given; an anchored one at its anchor): what a store that applied
    :func:`online_update` after each match holds."""
    anchors, initial = dict(anchors or {}), dict(initial or {})
    ratings: dict[str, float] = {}
    for r in results:
        for name in (r.a, r.b):
            ratings.setdefault(name, anchors.get(name, initial.get(name, DEFAULT_RATING)))
        if r.rated:
            ratings[r.a], ratings[r.b] = online_update(ratings[r.a], ratings[r.b], r.score_a, k,
                                                       r.a in anchors, r.b in anchors)
    return ratings


def _tables(results: Sequence[RatedGame], names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(wins, games): wins[i, j] is i's score against j summed, games the matches between them."""
    index = {n: i for i, n in enumerate(names)}
    n = len(names)
    wins = np.zeros((n, n))
    for r in results:
        if not 0.0 <= r.score_a <= 1.0:
            raise ValueError(f"match {r.a} vs {r.b}: score {r.score_a!r}, expected 1, 0.5 or 0")
        i, j = index[r.a], index[r.b]
        wins[i, j] += r.score_a
        wins[j, i] += 1.0 - r.score_a
    return wins, wins + wins.T


def _components(games: np.ndarray) -> np.ndarray:
    """The connected component of every player in the graph of who played whom."""
    n = len(games)
    label = np.full(n, -1)
    for start in range(n):
        if label[start] >= 0:
            continue
        label[start], stack = start, [start]
        while stack:
            i = stack.pop()
            for j in np.flatnonzero((games[i] > 0) & (label < 0)):
                label[j] = start
                stack.append(j)
    return label


def fit_ratings(results: Sequence[RatedGame], anchors: Mapping[str, float] | None = None,
                players: Iterable[str] = (), prior: float = PRIOR_DRAWS, tol: float = 1e-9,
                iterations: int = 100) -> dict[str, float]:
    """Bradley-Terry maximum-likelihood Elo ratings of every player in results (and of ``players``
    with no matches: NaN, as of every unanchored player without a rated match), anchored players fixed.

    Newton's method on the log-likelihood of log-strengths, with ``prior`` virtual draws per player
    spread over its opponents (see the module doc). A group of players that never met an anchored
    one, directly or through others, is centred on DEFAULT_RATING. Matches of a player against
    itself are left out."""
    anchors = dict(anchors or {})
    results = [r for r in results if r.rated]
    names = sorted(set(players) | {r.a for r in results} | {r.b for r in results} | set(anchors))
    if not names:
        return {}
    wins, games = _tables(results, names)
    played = games.sum(axis=1)
    if prior > 0:  # virtual draws with each opponent, in proportion to the games with it (symmetric)
        share = np.divide(games, played[:, None], out=np.zeros_like(games), where=played[:, None] > 0)
        virtual = 0.5 * prior * (share + share.T)
        wins, games = wins + 0.5 * virtual, games + virtual
    fixed = np.array([name in anchors for name in names])
    theta = np.array([(anchors.get(name, DEFAULT_RATING) - DEFAULT_RATING) / ELO_SCALE for name in names])
    rated = fixed | (played > 0)
    component = _components(games)
    free = rated & ~fixed
    anchorless = [c for c in np.unique(component[free]) if not fixed[component == c].any()]
    for c in anchorless:  # gauge: pin one member, centre the group afterwards
        free[np.flatnonzero((component == c) & free)[0]] = False
    score = wins.sum(axis=1)

    def loglik(t: np.ndarray) -> float:
        diff = t[:, None] - t[None, :]
        return float((wins * -np.logaddexp(0.0, -diff)).sum())

    f = np.flatnonzero(free)
    for _ in range(iterations if len(f) else 0):
        p = 0.5 * (1.0 + np.tanh(0.5 * (theta[:, None] - theta[None, :])))  # p[i, j]: i beats j
        grad = score - (games * p).sum(axis=1)
        curvature = games * p * p.T
        hessian = np.diag(curvature.sum(axis=1)) - curvature  # minus the log-likelihood's Hessian
        step = np.linalg.solve(hessian[np.ix_(f, f)], grad[f])
        before, scale = loglik(theta), 1.0
        while True:  # backtracking: the log-likelihood is concave, a short enough step always gains
            trial = theta.copy()
            trial[f] += scale * step
            if loglik(trial) >= before - 1e-12 or scale < 1e-6:
                break
            scale *= 0.5
        theta = trial
        if np.max(np.abs(scale * step)) < tol:
            break
    for c in anchorless:
        members = (component == c) & rated
        theta[members] -= theta[members].mean()
    ratings = DEFAULT_RATING + ELO_SCALE * theta
    return {name: float(ratings[i]) if rated[i] else math.nan for i, name in enumerate(names)}


def bootstrap_ratings(results: Sequence[RatedGame], anchors: Mapping[str, float] | None = None,
                      samples: int = 200, seed: int = 0, prior: float = PRIOR_DRAWS) -> dict[str, np.ndarray]:
    """Per player its batch rating in each of ``samples`` match histories resampled with replacement
    (the same fit as the point estimate; NaN in a resample without the player's matches). The samples
    are joint: rating differences between players, and how often one is above another, come from them."""
    results = [r for r in results if r.rated]
    players = sorted({r.a for r in results} | {r.b for r in results})
    if not results or samples <= 0:
        return {}
    rng = np.random.default_rng(seed)
    draws = np.empty((samples, len(players)))
    for s in range(samples):
        pick = rng.integers(len(results), size=len(results))
        fit = fit_ratings([results[i] for i in pick], anchors, players=players, prior=prior)
        draws[s] = [fit[p] for p in players]
    return {p: draws[:, i] for i, p in enumerate(players)}


def interval(samples: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """The central ``level`` interval of a player's bootstrap ratings (NaN-free part)."""
    kept = samples[np.isfinite(samples)]
    if not len(kept):
        return math.nan, math.nan
    return (float(np.percentile(kept, 100 * (1 - level) / 2)), float(np.percentile(kept, 100 * (1 + level) / 2)))


def bootstrap_intervals(results: Sequence[RatedGame], anchors: Mapping[str, float] | None = None,
                        samples: int = 200, seed: int = 0, level: float = 0.95) -> dict[str, tuple[float, float]]:
    """Per player the (low, high) interval of the batch rating over resampled match histories."""
    return {p: interval(v, level) for p, v in bootstrap_ratings(results, anchors, samples, seed).items()}


def superiority(samples_a: np.ndarray, samples_b: np.ndarray) -> float:
    """Likelihood of superiority of a over b: the share of joint bootstrap resamples in which a is
    rated above b (a tie counts half). Unlike two intervals, it keeps what the two players share."""
    both = np.isfinite(samples_a) & np.isfinite(samples_b)
    if not both.any():
        return math.nan
    a, b = samples_a[both], samples_b[both]
    return float(np.mean((a > b) + 0.5 * (a == b)))
