"""Elo: online updates by hand, anchors, and the batch fit recovering known strengths."""

import numpy as np
import pytest

from league.elo import (
    MatchResult, bootstrap_intervals, expected_score, fit_ratings, online_update, replay_online,
)


def test_expected_score_is_the_logistic_of_the_rating_gap():
    assert expected_score(1000, 1000) == 0.5
    assert expected_score(1200, 1000) == pytest.approx(1 / (1 + 10 ** (-200 / 400)))


def test_online_update_matches_hand_computed_values():
    e = 1 / (1 + 10 ** (-(1100 - 1000) / 400))  # 0.6401
    a, b = online_update(1100, 1000, 1.0, k=16)
    assert a == pytest.approx(1100 + 16 * (1 - e)) and b == pytest.approx(1000 - 16 * (1 - e))
    a, b = online_update(1100, 1000, 0.0, k=16)
    assert a == pytest.approx(1100 - 16 * e)


def test_a_draw_moves_both_toward_each_other():
    a, b = online_update(1200, 1000, 0.5)
    assert 1000 < b < a < 1200


def test_anchored_players_keep_their_rating():
    a, b = online_update(1000, 1500, 1.0, a_anchored=False, b_anchored=True)
    assert b == 1500 and a > 1000


def test_bad_score_is_rejected():
    with pytest.raises(ValueError, match="score_a=2"):
        online_update(1000, 1000, 2)


def simulate(true, games_per_pair, rng):
    names = list(true)
    results = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            p = expected_score(true[a], true[b])
            draw = 0.2 * min(p, 1 - p)  # draws, keeping the expected score at p
            for _ in range(games_per_pair):
                u = rng.random()
                score = 1.0 if u < p - draw / 2 else (0.5 if u < p + draw / 2 else 0.0)
                results.append(MatchResult(a, b, score))
    rng.shuffle(results)
    return results


def test_batch_fit_recovers_known_strengths_within_its_intervals():
    true = {"bt_easy": 800.0, "a": 950.0, "b": 1100.0, "c": 1250.0}
    anchors = {"bt_easy": 800.0}
    covered = trials = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        results = simulate(true, 60, rng)
        fit = fit_ratings(results, anchors)
        assert fit["bt_easy"] == 800.0
        intervals = bootstrap_intervals(results, anchors, samples=200, seed=seed)
        for name in ("a", "b", "c"):
            lo, hi = intervals[name]
            trials += 1
            covered += lo <= true[name] <= hi
    assert covered / trials >= 0.9


def test_batch_fit_does_not_depend_on_the_order_of_play():
    rng = np.random.default_rng(0)
    results = simulate({"x": 1000.0, "y": 1200.0, "z": 1100.0}, 40, rng)
    forward = fit_ratings(results)
    backward = fit_ratings(results[::-1])
    assert all(forward[k] == pytest.approx(backward[k], abs=1e-6) for k in forward)


def test_an_unbeaten_player_gets_a_finite_rating():
    fit = fit_ratings([MatchResult("a", "b", 1.0)] * 20)
    assert np.isfinite(fit["a"]) and fit["a"] > fit["b"]


def test_a_player_against_itself_is_not_rated():
    results = [MatchResult("a", "b", 1.0), MatchResult("a", "b", 0.0), MatchResult("a", "b", 1.0)]
    with_mirror = results + [MatchResult("a", "a", 1.0)] * 10
    assert fit_ratings(with_mirror) == fit_ratings(results)
    assert replay_online(with_mirror) == replay_online(results)


def test_replay_online_chains_the_online_updates_from_the_start_ratings():
    a, b = online_update(1000.0, 800.0, 1.0, 16.0, False, True)
    a, b = online_update(a, b, 0.5, 16.0, False, True)
    ratings = replay_online([MatchResult("a", "bt", 1.0), MatchResult("a", "bt", 0.5)], anchors={"bt": 800.0})
    assert ratings == {"a": a, "bt": 800.0}
