"""Matchmaking: PFSP frequencies follow the weighting, regions follow the curriculum, BT levels move up on evaluation."""

import numpy as np
import pytest

from league.matchmaking import (
    LATEST_SELF, LeagueView, OpponentMix, choose_matchup, choose_opponent, next_curriculum_level, pfsp_probabilities,
    region_probabilities,
)


def test_pfsp_hard_weighting_is_one_minus_p_squared():
    probs = pfsp_probabilities([0.2, 0.5, 0.9], "hard")
    w = np.array([0.8 ** 2, 0.5 ** 2, 0.1 ** 2])
    assert probs == pytest.approx(w / w.sum())
    assert pfsp_probabilities([0.5, 0.9], "variance") == pytest.approx(np.array([0.25, 0.09]) / 0.34)


def test_sampling_frequencies_follow_the_weighting():
    rng = np.random.default_rng(0)
    snaps = ["s1", "s2", "s3"]
    rates = {"s1": 0.1, "s2": 0.5, "s3": 0.8}
    mix = OpponentMix(latest_self=0.0, snapshots=1.0, bt=0.0, pfsp_weighting="hard")
    draws = [choose_opponent(snaps, [], rates, mix, rng) for _ in range(20000)]
    freq = np.array([draws.count(s) for s in snaps]) / len(draws)
    assert freq == pytest.approx(pfsp_probabilities([0.1, 0.5, 0.8], "hard"), abs=0.01)


def test_the_mix_shares_kinds_and_an_empty_kind_gives_its_share_away():
    rng = np.random.default_rng(1)
    mix = OpponentMix(latest_self=0.5, snapshots=0.3, bt=0.2)
    draws = [choose_opponent(["s1"], ["bt_easy"], {}, mix, rng) for _ in range(10000)]
    assert draws.count(LATEST_SELF) / 1e4 == pytest.approx(0.5, abs=0.02)
    assert draws.count("bt_easy") / 1e4 == pytest.approx(0.2, abs=0.02)
    only_bt = [choose_opponent([], ["bt_easy"], {}, OpponentMix(0.0, 0.5, 0.5), rng) for _ in range(100)]
    assert set(only_bt) == {"bt_easy"}


def test_region_curriculum_favours_regions_the_learner_loses():
    rates = [0.9] * 7 + [0.1]
    probs = region_probabilities(rates, "hard")
    assert probs.argmax() == 7 and probs.min() > 0
    assert region_probabilities(rates, "uniform") == pytest.approx(np.full(8, 1 / 8))


def test_curriculum_moves_up_only_past_the_evaluation_threshold():
    levels = ["bt_static", "bt_easy", "bt_medium", "bt_hard"]
    assert next_curriculum_level(levels, "bt_easy", 0.69, 50, threshold=0.7, min_games=20) == "bt_easy"
    assert next_curriculum_level(levels, "bt_easy", 0.9, 10, threshold=0.7, min_games=20) == "bt_easy"
    assert next_curriculum_level(levels, "bt_easy", 0.75, 20, threshold=0.7, min_games=20) == "bt_medium"
    assert next_curriculum_level(levels, "bt_hard", 1.0, 99, threshold=0.7, min_games=20) == "bt_hard"


def test_bad_mix_is_rejected():
    with pytest.raises(ValueError, match="pfsp_weighting"):
        OpponentMix(pfsp_weighting="softest")
    with pytest.raises(ValueError, match="shares"):
        OpponentMix(0.0, 0.0, 0.0)


def test_a_matchup_is_a_function_of_the_view_and_the_generator():
    view = LeagueView(snapshots=("s1", "s2"), bt_levels=("bt_easy",), win_rate={"s1": 0.6, "s2": 0.2},
                      region_win_rate=(0.5,) * 8)
    mix = OpponentMix(0.3, 0.4, 0.3)
    draws = [choose_matchup(view, mix, "hard", None, np.random.default_rng(seed)) for seed in range(50)]
    assert draws == [choose_matchup(view, mix, "hard", None, np.random.default_rng(seed)) for seed in range(50)]
    assert len({name for name, _ in draws}) == 4
    restricted = [choose_matchup(view, mix, "uniform", [2, 5], np.random.default_rng(s))[1] for s in range(200)]
    assert set(restricted) == {2, 5}


def test_decayed_win_rates_follow_the_learner_as_it_is_now():
    from league.matchmaking import decayed_tally, tally_win_rate

    lifetime, decayed = (0.0, 0.0), (0.0, 0.0)
    for score in [0.0] * 100 + [1.0] * 100:  # lost every match, then won every one
        lifetime, decayed = decayed_tally(lifetime, score, 1.0), decayed_tally(decayed, score, 0.99)
    assert tally_win_rate(lifetime) == pytest.approx(0.5)
    assert tally_win_rate(decayed) > 0.7


def test_one_early_result_does_not_decide_how_often_an_opponent_is_played():
    from league.matchmaking import decayed_tally, tally_win_rate

    won, lost = (tally_win_rate(decayed_tally((0.0, 0.0), s, 0.99)) for s in (1.0, 0.0))
    weights = pfsp_probabilities([won, lost], "hard")
    assert weights[1] / weights[0] < 3  # one virtual draw made it 9
