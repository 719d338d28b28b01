"""The match runner and the players: records, totals, sides, purity, and the Player protocol."""

import numpy as np
import pytest

from envs import parallel_env
from league.match import A, B, DRAW, MatchRecord, MatchResults, play_matches, player_seed
from league.players import BTPlayer, Player, RandomPlayer, make_player_factory

SMALL_ARENA = dict(map_size=(400.0, 200.0), max_steps=300)


@pytest.fixture(scope="module")
def arena():
    return parallel_env(**SMALL_ARENA)


def test_records_hold_players_region_seed_winner_length_shots_and_hits(arena):
    results = play_matches(make_player_factory("bt_hard"), make_player_factory("random"), seeds=[5, 6, 7],
                           regions=[2, 4], env=arena)
    assert [r.index for r in results.records] == [0, 1, 2]
    assert [r.seed for r in results.records] == [5, 6, 7]
    assert [r.region for r in results.records] == [2, 4, 2]
    for r in results.records:
        assert isinstance(r, MatchRecord) and r.players == ("bt_hard", "random")
        assert r.winner in (A, B, DRAW)
        assert 1 <= r.length <= SMALL_ARENA["max_steps"]
        assert all(0 <= h <= s for h, s in zip(r.hits, r.shots))
    assert results.wins + results.draws + results.losses == results.matches == 3
    assert results.shots == tuple(sum(r.shots[k] for r in results.records) for k in (A, B))
    assert results.hits == tuple(sum(r.hits[k] for r in results.records) for k in (A, B))
    assert "bt_hard vs random: 3 matches" in results.summary()


def test_results_are_a_pure_function_of_factories_seeds_and_regions(arena):
    def run():
        return play_matches(make_player_factory("bt_medium"), make_player_factory("random"), seeds=range(4),
                            regions=[0, 7], env=arena)
    assert run() == run()


def test_a_fresh_env_from_overrides_gives_the_same_results_as_a_reused_one(arena):
    args = (make_player_factory("bt_easy"), make_player_factory("random"))
    reused = play_matches(*args, seeds=[3, 4], regions=[1], env=arena)
    fresh = play_matches(*args, seeds=[3, 4], regions=[1], **SMALL_ARENA)
    assert reused == fresh


def test_sides_alternate_so_player_a_plays_both_spawns(arena):
    factories = (make_player_factory("bt_static"), make_player_factory("bt_static"))
    swapped = play_matches(*factories, seeds=range(4), regions=[0], env=arena)
    assert [r.side_a for r in swapped.records] == [0, 1, 0, 1]
    fixed = play_matches(*factories, seeds=range(2), regions=[0], swap_sides=False, env=arena)
    assert [r.side_a for r in fixed.records] == [0, 0]


def test_winner_and_totals_are_from_player_a_side_whichever_agent_it_plays():
    arena = parallel_env(map_size=(400.0, 200.0), max_steps=600)
    hard_first = play_matches(make_player_factory("bt_hard"), make_player_factory("bt_static"), seeds=range(6),
                              regions=range(8), env=arena)
    static_first = play_matches(make_player_factory("bt_static"), make_player_factory("bt_hard"), seeds=range(6),
                                regions=range(8), env=arena)
    assert hard_first.wins >= 5 and hard_first.losses == 0
    assert static_first.losses >= 5 and static_first.wins == 0
    assert hard_first.shots[B] == 0 and static_first.shots[A] == 0


def test_two_timeouts_are_two_draws(arena):
    results = play_matches(make_player_factory("bt_static"), make_player_factory("bt_static"), seeds=range(2),
                           regions=[3], env=arena)
    assert results.draws == 2 and results.win_rate == 0.0
    assert all(r.length == SMALL_ARENA["max_steps"] and r.shots == (0, 0) for r in results.records)


def test_a_record_scores_player_a_as_the_league_store_does():
    def record(winner):
        return MatchRecord(0, 0, 0, ("a", "b"), 1, winner, 10, (0, 0), (0, 0))
    assert [record(w).score_a for w in (A, DRAW, B)] == [1.0, 0.5, 0.0]


def test_wins_by_region_counts_wins_draws_losses():
    records = tuple(MatchRecord(i, i, region, ("a", "b"), 0, winner, 10, (0, 0), (0, 0))
                    for i, (region, winner) in enumerate([(0, A), (0, DRAW), (1, B), (1, A)]))
    results = MatchResults(records)
    assert results.wins_by_region() == {0: (1, 1, 0), 1: (1, 0, 1)}
    assert results.win_rate == 0.5 and results.loss_rate == 0.25


def test_players_are_reset_with_seeds_drawn_from_the_match_seed():
    assert player_seed(3, A) == player_seed(3, A)
    assert len({player_seed(3, A), player_seed(3, B), player_seed(4, A)}) == 3


def test_bad_arguments_are_refused_with_a_clear_error(arena):
    with pytest.raises(ValueError, match="regions is empty"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], regions=[], env=arena)
    with pytest.raises(ValueError, match="not both"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], env=arena, max_steps=10)
    with pytest.raises(ValueError, match="region=9"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], regions=[9], env=arena)


@pytest.mark.parametrize("spec, kind", [("random", RandomPlayer), ("bt_easy", BTPlayer), ("bt_static", BTPlayer)])
def test_player_factories_make_players_of_the_protocol(spec, kind):
    player = make_player_factory(spec)()
    assert isinstance(player, kind) and isinstance(player, Player)
    assert player.name == spec


def test_a_level_file_path_makes_a_bt_player():
    from league.bt.levels import CONF_DIR
    player = make_player_factory(str(CONF_DIR / "bt_medium.yaml"))()
    assert isinstance(player, BTPlayer) and player.name == "bt_medium"


def test_a_policy_weights_file_makes_a_player_that_plays_a_match(tmp_path):
    import torch
    from models.config import load_model_config
    from models.policy import build_policy
    from models.snapshots import save_policy_weights
    torch.manual_seed(0)
    path = tmp_path / "snapshot.pt"
    save_policy_weights(build_policy(load_model_config("small")).networks, path)
    factory = make_player_factory(f"policy:{path}@small")
    player = factory()
    assert isinstance(player, Player)
    results = play_matches(factory, make_player_factory("bt_static"), seeds=[0, 1], regions=[0, 1],
                           map_size=(200.0, 160.0), max_steps=30)
    assert len(results.records) == 2


def test_a_missing_policy_file_is_a_clear_error():
    with pytest.raises(ValueError, match="runs/none.pt: no such file or run directory; expected a run directory"):
        make_player_factory("policy:runs/none.pt@small")


def test_an_unknown_player_is_refused_listing_the_known_ones():
    with pytest.raises(ValueError, match="random"):
        make_player_factory("bt_godlike")


def test_random_player_is_reproducible_from_its_seed(arena):
    obs, _ = arena.reset(seed=0)
    one, two = RandomPlayer(), RandomPlayer()
    one.reset(11)
    two.reset(11)
    for _ in range(20):
        assert np.array_equal(one.act(obs["player_0"]), two.act(obs["player_0"]))


def test_every_region_is_played_from_both_sides():
    from league.match import play_matches
    from league.players import make_player_factory

    results = play_matches(make_player_factory("random"), make_player_factory("random"), seeds=range(16),
                           map_size=(200.0, 160.0), max_steps=3)
    sides = {(r.region, r.side_a) for r in results.records}
    assert sides == {(region, side) for region in range(8) for side in (0, 1)}


def test_reset_options_reach_every_match(arena):
    with pytest.raises(ValueError, match="nsrl_agents=\\['nobody'\\]"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], env=arena, reset_options={"nsrl_agents": ["nobody"]})
    plain = play_matches(RandomPlayer, RandomPlayer, seeds=[0, 1], env=arena)
    assert play_matches(RandomPlayer, RandomPlayer, seeds=[0, 1], env=arena,
                        reset_options={"nsrl_agents": list(arena.possible_agents)}) == plain
