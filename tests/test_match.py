"""The match layer (league.match) and the players: outcomes, totals, sides, purity, lanes, who gets the
NSRL rules, and the Player protocol."""

import numpy as np
import pytest

from envs import AGENTS, make_config, parallel_env
from envs.sim import S_NSRL
from league.match import (A, B, DRAW, LOSS, WIN, MatchLanes, MatchOutcome, MatchResults, MatchSpec, depth_agents,
                          nsrl_agents, play_matches, player_seed)
from league.players import BTPlayer, Player, RandomPlayer, make_player_factory

SMALL_ARENA = dict(map_size=(400.0, 200.0), max_steps=300)


@pytest.fixture(scope="module")
def arena():
    return make_config(**SMALL_ARENA)


def test_records_hold_players_region_seed_winner_length_shots_and_hits(arena):
    results = play_matches(make_player_factory("bt_hard"), make_player_factory("random"), seeds=[5, 6, 7],
                           regions=[2, 4], arena=arena)
    assert [r.index for r in results.outcomes] == [0, 1, 2]
    assert [r.seed for r in results.outcomes] == [5, 6, 7]
    assert [r.region for r in results.outcomes] == [2, 4, 2]
    for r in results.outcomes:
        assert isinstance(r, MatchOutcome) and r.players == ("bt_hard", "random")
        assert r.outcome in (WIN, DRAW, LOSS)
        assert 1 <= r.length <= SMALL_ARENA["max_steps"]
        assert all(0 <= h <= s for h, s in zip(r.hits, r.shots))
    assert results.wins + results.draws + results.losses == results.matches == 3
    assert results.shots == tuple(sum(r.shots[k] for r in results.outcomes) for k in (A, B))
    assert results.hits == tuple(sum(r.hits[k] for r in results.outcomes) for k in (A, B))
    assert "bt_hard vs random: 3 matches" in results.summary()


def test_results_are_a_pure_function_of_factories_seeds_and_regions(arena):
    def run():
        return play_matches(make_player_factory("bt_medium"), make_player_factory("random"), seeds=range(4),
                            regions=[0, 7], arena=arena)
    assert run() == run()


def test_an_arena_config_and_its_overrides_give_the_same_results(arena):
    args = (make_player_factory("bt_easy"), make_player_factory("random"))
    given = play_matches(*args, seeds=[3, 4], regions=[1], arena=arena)
    fresh = play_matches(*args, seeds=[3, 4], regions=[1], **SMALL_ARENA)
    assert given == fresh


def test_scripted_players_in_lanes_give_the_results_they_give_one_at_a_time(arena):
    """Lanes change nothing but speed for players whose every draw comes from their match's seed."""
    args = (make_player_factory("bt_medium"), make_player_factory("random"))
    one = play_matches(*args, seeds=range(6), regions=[0, 5], arena=arena)
    lanes = play_matches(*args, seeds=range(6), regions=[0, 5], arena=arena, lanes=4)
    assert lanes == one and [r.index for r in lanes.outcomes] == list(range(6))


def test_the_rules_go_to_learned_players_and_to_scripted_ones_only_with_opponent_nsrl():
    bt, policy = BTPlayer("bt_easy"), object()  # any player without learned = False plays the learner's game
    assert nsrl_agents((None, bt), side_a=1, opponent_nsrl=False) == ["player_1"]
    assert nsrl_agents((None, bt), side_a=1, opponent_nsrl=True) == ["player_1", "player_0"]
    assert nsrl_agents((policy, None), side_a=0, opponent_nsrl=False) == ["player_0", "player_1"]  # mirror, snapshot
    assert nsrl_agents((bt, RandomPlayer()), side_a=0, opponent_nsrl=False) == []  # the BT calibration


def test_the_depth_image_is_rendered_for_the_players_that_read_it_and_for_every_agent_in_a_replay(arena, tmp_path):
    bt, policy = BTPlayer("bt_easy"), object()  # a player without reads_depth = False looks at the image
    assert depth_agents((None, bt), side_a=1) == ["player_1"]
    assert depth_agents((bt, policy), side_a=1) == ["player_0"]
    assert depth_agents((bt, RandomPlayer()), side_a=0) == []
    assert depth_agents((bt, RandomPlayer()), side_a=0, everyone=True) == ["player_0", "player_1"]

    seen = {}

    def blank_depth(lanes, lane, infos):
        playing = lanes.playing[lane]
        for k in (A, B):
            seen.setdefault((playing.names[k], playing.spec.side_a), set()).add(
                bool(playing.observations[playing.agents[k]]["depth"].any()))

    play_matches(lambda: BTPlayer("bt_easy"), RandomPlayer, seeds=[0, 1], arena=arena, on_step=blank_depth)
    assert set().union(*seen.values()) == {False}  # neither player reads it: neither image is drawn
    seen.clear()
    play_matches(lambda: BTPlayer("bt_easy"), RandomPlayer, seeds=[0, 1], arena=arena, on_step=blank_depth,
                 replays=tmp_path)
    assert True in set().union(*seen.values())  # recorded: both views are drawn for the replay
    with pytest.raises(ValueError, match="depth_agents' to decide, from the players"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], arena=arena, reset_options={"depth_agents": []})


def test_training_evaluation_and_nsrl_vs_rl_give_the_rules_to_the_same_players(monkeypatch):
    """Every runner goes through MatchLanes.start: with league.opponent_nsrl=false the learner (player A)
    has the rules and the BT does not, in training, in league.evaluate and in nsrl_vs_rl's measurements."""
    import torch

    from league.evaluate import evaluate_policy
    from league.experiments.scenarios import record
    from league.players import FrozenPolicy, PolicyPlayer
    from league.train.config import LeagueConfig, OpponentEntry
    from league.train.match_env import MatchEnv
    from league.train.opponents import make_opponent_source
    from models.config import load_model_config
    from models.policy import build_policy

    seen: dict[str, set] = {}
    start = MatchLanes.start

    def spy(self, lane, spec, players, names, index=0):
        start(self, lane, spec, players, names, index)
        rules = self.arenas[lane].core.state[:, S_NSRL]
        seen.setdefault(caller, set()).add(tuple(float(rules[AGENTS.index(a)]) for a in self.playing[lane].agents))

    monkeypatch.setattr(MatchLanes, "start", spy)
    arena, model = make_config(map_size=(200.0, 160.0), max_steps=5), load_model_config("small")
    torch.manual_seed(0)
    policy = build_policy(model)
    league = LeagueConfig(opponents=[OpponentEntry(kind="bt", name="bt_easy")], opponent_nsrl=False)
    caller = "training"
    MatchEnv(arena, 4, make_opponent_source(league, model, arena.decision_hz), opponent_nsrl=False).reset()
    caller = "league.evaluate"
    evaluate_policy(policy, arena, "bt_easy", matches=4, lanes=2, opponent_nsrl=league.opponent_nsrl)
    caller = "nsrl_vs_rl"
    frozen = FrozenPolicy(model, None, weights=policy.networks.state_dict())
    record(lambda: PolicyPlayer(frozen), make_player_factory("bt_easy"), arena, [MatchSpec(seed=s, side_a=s % 2)
           for s in range(4)], lanes=2, opponent_nsrl=league.opponent_nsrl)
    assert seen == {name: {(1.0, 0.0)} for name in ("training", "league.evaluate", "nsrl_vs_rl")}


def test_sides_alternate_so_player_a_plays_both_spawns(arena):
    factories = (make_player_factory("bt_static"), make_player_factory("bt_static"))
    swapped = play_matches(*factories, seeds=range(4), regions=[0], arena=arena)
    assert [r.side_a for r in swapped.outcomes] == [0, 1, 0, 1]
    fixed = play_matches(*factories, seeds=range(2), regions=[0], swap_sides=False, arena=arena)
    assert [r.side_a for r in fixed.outcomes] == [0, 0]


def test_winner_and_totals_are_from_player_a_side_whichever_agent_it_plays():
    arena = make_config(map_size=(400.0, 200.0), max_steps=600)
    hard_first = play_matches(make_player_factory("bt_hard"), make_player_factory("bt_static"), seeds=range(6),
                              regions=range(8), arena=arena)
    static_first = play_matches(make_player_factory("bt_static"), make_player_factory("bt_hard"), seeds=range(6),
                                regions=range(8), arena=arena)
    assert hard_first.wins >= 5 and hard_first.losses == 0
    assert static_first.losses >= 5 and static_first.wins == 0
    assert hard_first.shots[B] == 0 and static_first.shots[A] == 0


def test_two_timeouts_are_two_draws(arena):
    results = play_matches(make_player_factory("bt_static"), make_player_factory("bt_static"), seeds=range(2),
                           regions=[3], arena=arena)
    assert results.draws == 2 and results.win_rate == 0.0
    assert all(r.length == SMALL_ARENA["max_steps"] and r.shots == (0, 0) for r in results.outcomes)


def test_an_outcome_scores_player_a_as_the_league_store_does():
    def record(outcome):
        return MatchOutcome(0, 0, 0, ("a", "b"), 1, outcome, 10, (0, 0), (0, 0))
    assert [record(w).score_a for w in (WIN, DRAW, LOSS)] == [1.0, 0.5, 0.0]


def test_wins_by_region_counts_wins_draws_losses():
    records = tuple(MatchOutcome(i, i, region, ("a", "b"), 0, outcome, 10, (0, 0), (0, 0))
                    for i, (region, outcome) in enumerate([(0, WIN), (0, DRAW), (1, LOSS), (1, WIN)]))
    results = MatchResults(records)
    assert results.wins_by_region() == {0: (1, 1, 0), 1: (1, 0, 1)}
    assert results.win_rate == 0.5 and results.loss_rate == 0.25


def test_players_are_reset_with_seeds_drawn_from_the_match_seed():
    assert player_seed(3, A) == player_seed(3, A)
    assert len({player_seed(3, A), player_seed(3, B), player_seed(4, A)}) == 3


def test_bad_arguments_are_refused_with_a_clear_error(arena):
    with pytest.raises(ValueError, match="regions is empty"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], regions=[], arena=arena)
    with pytest.raises(ValueError, match="not both"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], arena=arena, max_steps=10)
    with pytest.raises(ValueError, match="give seeds or specs"):
        play_matches(RandomPlayer, RandomPlayer, arena=arena)
    with pytest.raises(ValueError, match="region=9"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], regions=[9], arena=arena)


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
    assert len(results.outcomes) == 2


def test_a_missing_policy_file_is_a_clear_error():
    with pytest.raises(ValueError, match="runs/none.pt: no such file or run directory; expected a run directory"):
        make_player_factory("policy:runs/none.pt@small")


def test_an_unknown_player_is_refused_listing_the_known_ones():
    with pytest.raises(ValueError, match="random"):
        make_player_factory("bt_godlike")


def test_random_player_is_reproducible_from_its_seed(arena):
    obs, _ = parallel_env(config=arena).reset(seed=0)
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
    sides = {(r.region, r.side_a) for r in results.outcomes}
    assert sides == {(region, side) for region in range(8) for side in (0, 1)}


def test_reset_options_reach_every_match_but_the_rules_are_the_runner_s(arena):
    with pytest.raises(ValueError, match="penalty_scale"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], arena=arena, reset_options={"penalty_scale": 2.0})
    with pytest.raises(ValueError, match="nsrl_agents's to decide: pass opponent_nsrl"):
        play_matches(RandomPlayer, RandomPlayer, seeds=[0], arena=arena, reset_options={"nsrl_agents": []})
    plain = play_matches(RandomPlayer, RandomPlayer, seeds=[0, 1], arena=arena)
    assert play_matches(RandomPlayer, RandomPlayer, seeds=[0, 1], arena=arena,
                        reset_options={"penalty_scale": 1.0}) == plain


def test_a_bt_decodes_with_the_scales_of_the_arena_it_plays_in():
    """The runner tells each player its match's arena (Player.play_in): a BT on an arena of another lidar
    range reads its observation with that range, wherever it was made."""
    from envs.spaces import arena_scales

    arena = make_config(map_size=(200.0, 160.0), max_steps=3, lidar_range=25.0)
    made = []

    def bt():
        made.append(BTPlayer("bt_easy"))
        return made[-1]

    play_matches(bt, RandomPlayer, seeds=[0], arena=arena)
    assert made[0].tree.ctx.scales == arena_scales(arena) != arena_scales(None)
