"""Elo: online updates by hand, anchors, and the batch fit recovering known strengths."""

import numpy as np
import pytest

from league.elo import (
    RatedGame, bootstrap_intervals, bootstrap_ratings, expected_score, fit_ratings, online_update, replay_online,
    superiority,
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
                results.append(RatedGame(a, b, score))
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
    fit = fit_ratings([RatedGame("a", "b", 1.0)] * 20)
    assert np.isfinite(fit["a"]) and fit["a"] > fit["b"]


def test_a_player_against_itself_is_not_rated():
    results = [RatedGame("a", "b", 1.0), RatedGame("a", "b", 0.0), RatedGame("a", "b", 1.0)]
    with_mirror = results + [RatedGame("a", "a", 1.0)] * 10
    assert fit_ratings(with_mirror) == fit_ratings(results)
    assert replay_online(with_mirror) == replay_online(results)


def test_replay_online_chains_the_online_updates_from_the_start_ratings():
    a, b = online_update(1000.0, 800.0, 1.0, 16.0, False, True)
    a, b = online_update(a, b, 0.5, 16.0, False, True)
    ratings = replay_online([RatedGame("a", "bt", 1.0), RatedGame("a", "bt", 0.5)], anchors={"bt": 800.0})
    assert ratings == {"a": a, "bt": 800.0}


def test_the_prior_does_not_pull_a_strong_player_down():
    # the learner and 9 snapshots, all 300 above bt_hard, 10 matches each against bt_hard and earlier
    # versions: the old prior (a virtual draw against 1000 per player) put them about 83 low
    anchors = {"bt_easy": 800.0, "bt_medium": 1000.0, "bt_hard": 1200.0}
    versions = [f"snap-{k}" for k in range(1, 10)] + ["learner"]
    errors, covered, trials = [], 0, 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        results = []
        for k, version in enumerate(versions):
            for i in range(10):
                opponent = "bt_hard" if i % 2 == 0 or k == 0 else versions[rng.integers(k)]
                p = expected_score(1500.0, anchors.get(opponent, 1500.0))
                results.append(RatedGame(version, opponent, float(rng.random() < p)))
        fit = fit_ratings(results, anchors)
        errors.append(np.mean([fit[v] - 1500.0 for v in versions]))
        if seed < 10:
            intervals = bootstrap_intervals(results, anchors, samples=100, seed=seed)
            for v in versions:
                lo, hi = intervals[v]
                trials += 1
                covered += min(lo, fit[v]) <= 1500.0 <= max(hi, fit[v])
    assert abs(np.median(errors)) < 35
    assert covered / trials >= 0.9


def test_the_bt_levels_are_rated_around_one_anchor_from_their_own_matches():
    true = {"bt_easy": 956.0, "bt_medium": 1000.0, "bt_hard": 1089.0}  # gaps of one arena, not 200 apart
    covered = trials = 0
    for seed in range(10):
        results = simulate(true, 32, np.random.default_rng(seed))
        fit = fit_ratings(results, {"bt_medium": 1000.0})
        assert fit["bt_medium"] == 1000.0
        intervals = bootstrap_intervals(results, {"bt_medium": 1000.0}, samples=100, seed=seed)
        for name in ("bt_easy", "bt_hard"):
            lo, hi = intervals[name]
            trials += 1
            covered += min(lo, fit[name]) <= true[name] <= max(hi, fit[name])
    assert covered / trials >= 0.9


def test_a_player_without_a_rated_match_has_no_rating_and_a_group_without_anchor_is_centred():
    fit = fit_ratings([RatedGame("a", "b", 1.0), RatedGame("a", "b", 0.0), RatedGame("x", "x", 1.0)],
                      {"bt": 900.0}, players=["idle", "x"])
    assert np.isnan(fit["idle"]) and np.isnan(fit["x"]) and fit["bt"] == 900.0
    assert fit["a"] + fit["b"] == pytest.approx(2000.0)


def test_superiority_is_the_share_of_joint_resamples_in_which_one_is_above():
    rng = np.random.default_rng(1)
    results = simulate({"old": 1000.0, "new": 1150.0, "bt": 1000.0}, 40, rng)
    samples = bootstrap_ratings(results, {"bt": 1000.0}, samples=100, seed=0)
    assert superiority(samples["new"], samples["old"]) > 0.95
    assert superiority(samples["old"], samples["new"]) == pytest.approx(1 - superiority(samples["new"], samples["old"]))
