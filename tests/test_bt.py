"""The behaviour-tree opponents: levels, legal and deterministic actions, speed,
the tree's visible choices in hand-made scenarios, and the levels' strength."""

import math
import time
from pathlib import Path

import numpy as np
import pytest

from envs import AGENTS, parallel_env
from envs import sim
from envs import spaces as sp
from league.bt import BRANCHES, LEVEL_NAMES, BTLevel, ExpertTree, load_level, make_level
from league.match import play_matches
from league.players import BTPlayer, make_player_factory

from conftest import box, flat_map, scenario

DOC = Path(__file__).resolve().parents[1] / "docs" / "behavior_trees.md"
# Strength tests play on the paper's map, all eight regions in turn.
LEAGUE_ARENA = dict(map_size=(1000.0, 400.0), max_steps=1500)


class Scripted:
    """A fixed action every tick, as a player."""

    name = "scripted"

    def __init__(self, **heads):
        self.action = sp.NOOP_ACTION.copy()
        for head, value in heads.items():
            self.action[sp.HEAD_INDEX[head]] = value

    def reset(self, seed):
        pass

    def act(self, observation):
        return self.action.copy()


def noop_step(env):
    """One step of no-ops: the observations of the state the scenario set up."""
    obs, *_ = env.step({a: sp.NOOP_ACTION.copy() for a in env.agents})
    return obs


def play(env, players, obs, steps):
    """Step players[0] as player_0 and players[1] as player_1; yield (obs before, actions, obs after)."""
    for _ in range(steps):
        if not env.agents:
            return
        actions = {a: players[i].act(obs[a]) for i, a in enumerate(AGENTS)}
        after, *_ = env.step(actions)
        yield obs, actions, after
        obs = after


def is_legal(action, masks):
    return all(masks[sp.HEAD_OFFSETS[h] + int(action[h])] for h in range(sp.NUM_HEADS))


# -- levels ---------------------------------------------------------------------


@pytest.mark.parametrize("name", LEVEL_NAMES)
def test_every_level_loads_from_its_config_file(name):
    level = load_level(name)
    assert isinstance(level, BTLevel) and level.name == name
    assert set(level.branches) <= set(BRANCHES)


@pytest.mark.parametrize("name", LEVEL_NAMES)
def test_every_level_composes_as_a_hydra_config_group_option(name):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf
    with initialize_config_dir(config_dir=str(DOC.parents[1] / "conf" / "bt"), version_base="1.3"):
        cfg = compose(config_name=name)
    assert make_level(dict(OmegaConf.to_container(cfg), name=name)) == load_level(name)


def test_bt_static_has_no_branches_and_the_others_have_all():
    assert load_level("bt_static").branches == ()
    for name in ("bt_easy", "bt_medium", "bt_hard"):
        assert load_level(name).branches == BRANCHES


def test_every_level_knob_is_documented():
    text = DOC.read_text()
    for field in BTLevel.__dataclass_fields__:
        assert f"`{field}`" in text, f"docs/behavior_trees.md does not document {field}"


def test_levels_differ_in_reaction_aim_bursts_cover_and_posture():
    easy, medium, hard = (load_level(n) for n in ("bt_easy", "bt_medium", "bt_hard"))
    assert easy.reaction_s > medium.reaction_s > hard.reaction_s
    assert easy.aim_error_deg > medium.aim_error_deg > hard.aim_error_deg
    assert easy.burst_rounds > medium.burst_rounds > hard.burst_rounds
    assert easy.cover_health < medium.cover_health < hard.cover_health
    assert easy.fire_range_m < medium.fire_range_m < hard.fire_range_m
    assert (easy.ads, easy.fight_posture, easy.peek) == (False, "stand", False)
    assert (hard.ads, hard.fight_posture, hard.peek) == (True, "crouch", True)


def test_an_unknown_level_key_is_refused_naming_it():
    with pytest.raises(ValueError, match="unknown key 'reaction'"):
        make_level({"name": "mine", "reaction": 0.2})


@pytest.mark.parametrize("key, value, expected", [
    ("ads", "yes", "expected true or false"),
    ("burst_rounds", 2.5, "expected an integer"),
    ("fight_posture", "lying", "stand"),
    ("aim_priority", ["head", "elbow"], "body parts"),
    ("branches", ["engage", "dance"], "branches"),
    ("chase_s", 40.0, "chase_s"),
])
def test_a_bad_level_value_is_refused_naming_the_key(key, value, expected):
    with pytest.raises(ValueError, match=expected):
        make_level({"name": "mine", key: value})


def test_an_unknown_level_name_lists_the_known_ones():
    with pytest.raises(ValueError, match="bt_easy"):
        load_level("bt_impossible")


# -- the tree's actions ------------------------------------------------------------


@pytest.fixture(scope="module")
def small_arena():
    return parallel_env(map_size=(400.0, 200.0), max_steps=400)


def record_match(env, levels, seed, region):
    players = [BTPlayer(lv) for lv in levels]
    for k, p in enumerate(players):
        p.reset(seed * 10 + k)
    obs, _ = env.reset(seed=seed, options={"region": region})
    return [(o, a) for o, a, _ in play(env, players, obs, env.config.max_steps)]


def test_every_bt_action_is_legal_under_the_masks(small_arena):
    steps = 0
    for seed, levels in enumerate([("bt_hard", "bt_easy"), ("bt_medium", "bt_hard"), ("bt_easy", "bt_easy")]):
        for obs, actions in record_match(small_arena, levels, seed, region=seed):
            for agent in AGENTS:
                action = actions[agent]
                assert action.shape == (sp.NUM_HEADS,) and action.dtype == np.int64
                assert is_legal(action, obs[agent]["head_masks"]), (agent, action.tolist())
            steps += 1
    assert steps > 100


def test_a_bt_is_deterministic_given_its_seed(small_arena):
    first = record_match(small_arena, ("bt_hard", "bt_medium"), seed=3, region=5)
    again = record_match(small_arena, ("bt_hard", "bt_medium"), seed=3, region=5)
    assert len(first) == len(again)
    for (_, a), (_, b) in zip(first, again):
        assert all(np.array_equal(a[k], b[k]) for k in AGENTS)


def test_a_bt_draws_its_randomness_from_its_own_seed(small_arena):
    obs, _ = small_arena.reset(seed=0, options={"region": 2})
    one, two = BTPlayer("bt_easy"), BTPlayer("bt_easy")
    one.reset(1)
    two.reset(2)
    # the patrol's first point is drawn from the seed: different seeds walk different ways
    actions_one = [one.act(obs["player_0"]).tolist() for _ in range(30)]
    actions_two = [two.act(obs["player_0"]).tolist() for _ in range(30)]
    assert actions_one != actions_two


def test_one_bt_tick_takes_well_under_a_millisecond(small_arena):
    recorded = [o for o, _ in record_match(small_arena, ("bt_hard", "bt_easy"), seed=1, region=1)]
    observations = [o[agent] for o in recorded for agent in AGENTS]
    player = BTPlayer("bt_hard")
    player.reset(0)
    for o in observations[:20]:
        player.act(o)
    t0 = time.perf_counter()
    for o in observations:
        player.act(o)
    per_tick = (time.perf_counter() - t0) / len(observations)
    assert per_tick < 1e-3, f"{1e6 * per_tick:.0f} us per tick"


# -- the percept: the observation decoded with the arena's own scales ---------------


def test_a_tree_decodes_the_observation_of_a_non_default_arena_with_that_arenas_scales():
    """Lidar distances are / the lidar range and the view's pitch / the pitch limit: a tree told its
    arena reads metres and degrees; one that assumes the default arena misreads both."""
    env = scenario(flat_map([box("wall", 20.0, 40.0, 0.3, 6.0, 3.0)]), lidar_range=25.0,
                   combatant={"pitch_limit_deg": 45.0})
    env.core.place(0, 10.0, 40.0, yaw=0.0, pitch=math.radians(20.0))
    observation = noop_step(env)["player_0"]
    wall_m = 20.0 - 0.3 - 10.0  # ray 0 points straight ahead at the wall's face
    told, assumed = ExpertTree(load_level("bt_static"), arena=env.config), ExpertTree(load_level("bt_static"))
    for tree in (told, assumed):
        tree.reset(0)
        tree.tick(observation)
    percept = told.ctx.percept
    assert percept.pitch_deg == pytest.approx(20.0, abs=0.01)
    assert percept.lidar[0, 0] * percept.lidar_range_m == pytest.approx(wall_m, abs=0.5)
    assert percept.ray_clearance()[0] <= wall_m + 0.5
    default = assumed.ctx.percept
    assert default.pitch_deg == pytest.approx(20.0 * 60.0 / 45.0, abs=0.01)
    assert default.lidar[0, 0] * default.lidar_range_m == pytest.approx(wall_m * 40.0 / 25.0, abs=1.0)


# -- scenarios: the tree's choices --------------------------------------------------


def test_bt_static_stands_still_and_holds_fire_facing_an_enemy():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    env.core.place(1, 60.0, 40.0, yaw=math.pi)
    obs = noop_step(env)
    player = BTPlayer("bt_static")
    player.reset(0)
    for _ in range(10):
        assert np.array_equal(player.act(obs["player_0"]), sp.NOOP_ACTION)


def test_bt_kills_a_static_target_in_the_open():
    env = scenario(flat_map(width=200.0))
    env.core.place(0, 40.0, 40.0, yaw=0.3)
    env.core.place(1, 80.0, 45.0, yaw=math.pi)
    obs = noop_step(env)
    shooter, target = BTPlayer("bt_hard"), BTPlayer("bt_static")
    shooter.reset(0)
    branches = []
    for _, _, after in play(env, (shooter, target), obs, 100):
        branches.append(shooter.active_branch)
    assert env.core.winner() == 0
    assert "Engage" in branches and len(branches) < 60


def test_bt_takes_cover_when_hurt():
    # the enemy at (70, 50) sees us at (41, 41) past the south end of a wall; behind it we are hidden
    env = scenario(flat_map([box("wall", 44.0, 48.0, 0.3, 4.0, 3.0)]))
    env.core.place(1, 70.0, 50.0, yaw=math.atan2(-9.0, -29.0))
    env.core.place(0, 41.0, 41.0, yaw=math.atan2(9.0, 29.0))
    assert env.core.state[1, sim.S_VISIBLE] == 1.0
    st = env.core.state
    st[0, sim.S_HEALTH] = 40.0  # hurt, and just hit
    st[0, sim.S_LAST_HIT_TAKEN_T] = env.core.world[sim.W_TIME]
    obs = noop_step(env)
    bt, enemy = BTPlayer("bt_hard"), BTPlayer("bt_static")
    bt.reset(0)
    branches, hidden_at = [], None
    for i, (_, actions, _) in enumerate(play(env, (bt, enemy), obs, 25)):
        branches.append(bt.active_branch)
        assert actions["player_0"][sp.H_FIRE] == 0
        if env.core.state[1, sim.S_VISIBLE] == 0.0 and hidden_at is None:
            hidden_at = i
    assert branches[0] == "Take cover when hurt"
    assert hidden_at is not None and hidden_at < 20, "the hurt BT did not get out of the enemy's sight"
    assert branches[-1] == "Take cover when hurt"
    assert env.core.state[0, sim.S_POSTURE] == sim.ST_CROUCH
    assert env.core.state[0, sim.S_X] < 44.0  # behind the wall, on our side of it


def test_an_unhurt_bt_fights_instead_of_taking_cover():
    env = scenario(flat_map([box("wall", 44.0, 48.0, 0.3, 4.0, 3.0)]))
    env.core.place(1, 70.0, 50.0, yaw=math.atan2(-9.0, -29.0))
    env.core.place(0, 41.0, 41.0, yaw=math.atan2(9.0, 29.0))
    obs = noop_step(env)
    bt, enemy = BTPlayer("bt_hard"), BTPlayer("bt_static")
    bt.reset(0)
    next(play(env, (bt, enemy), obs, 1))
    assert bt.active_branch == "Engage"


@pytest.mark.parametrize("navmesh", [True, False])
def test_bt_chases_when_the_enemy_is_heard_but_not_seen(navmesh):
    # a long tall wall between us; the enemy fires at the sky on the far side
    env = scenario(flat_map([box("wall", 50.0, 40.0, 0.3, 25.0, 4.0)], width=120.0), nsrl={"navmesh": navmesh})
    env.core.place(0, 25.0, 40.0, yaw=math.pi)  # facing away
    env.core.place(1, 75.0, 45.0, yaw=0.0)
    obs = noop_step(env)
    bt = BTPlayer("bt_medium")
    bt.reset(0)
    shooter = Scripted(fire=1, gun_pitch=sp.GUN_PITCH_DELTAS_DEG.index(3.0))
    start = math.dist(env.core.state[0, :2], env.core.state[1, :2])
    chose = []
    for before, actions, _ in play(env, (bt, shooter), obs, 40):
        assert before["player_0"]["opponent"][sp.OPPONENT.offset("visible")] == 0.0
        chose.append((bt.active_branch, int(actions["player_0"][sp.H_PATH_TYPE])))
    assert sum(branch == "Chase" for branch, _ in chose) >= 35
    paths = {path for branch, path in chose if branch == "Chase"}
    if navmesh:
        # asks for a navmesh path to the sound, then keeps to it while the env walks it
        assert sp.PATH_NAVMESH_TARGET in paths and paths <= {sp.PATH_NAVMESH_TARGET, sp.PATH_NAVMESH_KEEP,
                                                            sp.PATH_ATOMIC}
    else:
        assert paths == {sp.PATH_ATOMIC}  # the navmesh values are masked: it steers motion itself
    assert math.dist(env.core.state[0, :2], env.core.state[1, :2]) < start - 5.0


def test_bt_patrols_with_no_trail_then_searches_where_the_trail_went_cold():
    walls = [box("wall", 50.0, 40.0, 0.3, 25.0, 4.0), box("wall", 200.0, 40.0, 0.3, 39.0, 4.0)]
    env = scenario(flat_map(walls, width=240.0))
    env.core.place(0, 30.0, 40.0, yaw=math.pi)
    env.core.place(1, 75.0, 45.0, yaw=0.0)
    obs = noop_step(env)
    bt = BTPlayer("bt_easy")
    bt.reset(0)
    quiet = Scripted()
    branches = [b for b in _branches(env, bt, quiet, obs, 5)]
    assert set(branches) == {"Patrol"}
    # one shot is heard, then the shooter slips away far out of sight
    obs, *_ = env.step({"player_0": bt.act(obs["player_0"]),
                        "player_1": Scripted(fire=1, gun_pitch=7).act(None)})
    env.core.place(1, 230.0, 40.0, yaw=0.0)
    obs = noop_step(env)
    branches = list(_branches(env, bt, quiet, obs, 200))
    assert "Search" in branches, branches
    first_search = branches.index("Search")
    # it chased the sound to where it came from, found nobody, and searched round it
    assert set(branches[:first_search]) == {"Chase"}
    assert "Engage" not in branches


def _branches(env, bt, other, obs, steps):
    for _ in play(env, (bt, other), obs, steps):
        yield bt.active_branch


def test_bt_leans_out_round_a_tall_cover_edge():
    # a tall wall just front-left of us; the enemy straight ahead past its edge
    env = scenario(flat_map([box("wall", 41.2, 41.8, 0.2, 1.2, 3.0)], width=120.0))
    env.core.place(1, 70.0, 40.0, yaw=math.pi)
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    obs = noop_step(env)
    assert obs["player_0"]["opponent"][sp.OPPONENT.offset("visible")] == 1.0
    bt = BTPlayer("bt_hard")
    bt.reset(0)
    action = bt.act(obs["player_0"])
    assert bt.active_branch == "Engage"
    assert action[sp.H_LEAN] == sp.LEAN_RIGHT and action[sp.H_POSTURE] == sp.POSTURE_CROUCH


def test_bt_rises_over_low_cover_to_fire_and_ducks_between_bursts():
    # a distant target, so that the fight lasts several bursts
    env = scenario(flat_map([box("low_wall", 41.2, 40.0, 0.2, 3.0, 1.1)], width=260.0))
    env.core.place(1, 240.0, 40.0, yaw=math.pi)
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    obs = noop_step(env)
    bt = BTPlayer("bt_hard")
    bt.reset(0)
    fired_standing = ducked = 0
    for before, actions, _ in play(env, (bt, BTPlayer("bt_static")), obs, 40):
        a = actions["player_0"]
        if a[sp.H_FIRE] == 1:
            assert a[sp.H_POSTURE] == sp.POSTURE_STAND
            fired_standing += 1
        elif a[sp.H_POSTURE] == sp.POSTURE_CROUCH and bt.active_branch == "Engage":
            ducked += 1
    assert fired_standing >= 4 and ducked >= 2


def test_bt_easy_holds_fire_and_closes_in_beyond_its_firing_range():
    env = scenario(flat_map(width=200.0))
    env.core.place(1, 120.0, 40.0, yaw=math.pi)
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    obs = noop_step(env)
    bt = BTPlayer("bt_easy")
    bt.reset(0)
    fire_range = bt.level.fire_range_m
    fired_at = []
    for _, actions, _ in play(env, (bt, BTPlayer("bt_static")), obs, 400):
        if actions["player_0"][sp.H_FIRE] == 1:
            fired_at.append(math.dist(env.core.state[0, :2], env.core.state[1, :2]))
    assert fired_at, "it never came into range"
    assert max(fired_at) <= fire_range + 0.5  # one step of walking in


def test_bt_hard_looks_all_round_on_patrol():
    env = scenario(flat_map([box("wall", 150.0, 40.0, 0.3, 39.0, 4.0)], width=200.0))
    env.core.place(1, 190.0, 75.0)
    env.core.place(0, 40.0, 40.0)
    obs = noop_step(env)
    bt = BTPlayer("bt_hard")
    bt.reset(0)
    turns = [int(a["player_0"][sp.H_GUN_YAW]) for _, a, _ in play(env, (bt, Scripted()), obs, 40)]
    full_left = sp.GUN_YAW_DELTAS_DEG.index(45.0)
    longest, run = 0, 0
    for t in turns:
        run = run + 1 if t == full_left else 0
        longest = max(longest, run)
    assert longest >= 8  # eight turns of 45 degrees: once all round


def test_bt_reloads_out_of_sight_when_low():
    env = scenario(flat_map([box("wall", 50.0, 40.0, 0.3, 25.0, 4.0)], width=120.0))
    env.core.place(0, 30.0, 40.0)
    env.core.place(1, 75.0, 45.0)
    env.core.state[0, sim.S_MAG] = 5  # a sixth of the magazine, below bt_hard's reload_below
    obs = noop_step(env)
    bt = BTPlayer("bt_hard")
    bt.reset(0)
    action = bt.act(obs["player_0"])
    assert bt.active_branch == "Reload in cover" and action[sp.H_SPECIAL] == sp.SPECIAL_RELOAD


def test_the_bt_acts_on_the_observation_alone():
    # the same observation gives the same action whatever the hidden opponent is doing
    env = scenario(flat_map([box("wall", 50.0, 40.0, 0.3, 25.0, 4.0)], width=120.0))
    env.core.place(0, 30.0, 40.0)
    env.core.place(1, 75.0, 45.0)
    obs_a = noop_step(env)["player_0"]
    env.core.place(1, 80.0, 20.0, yaw=2.0)
    env.core.state[1, sim.S_HEALTH] = 10.0
    obs_b = noop_step(env)["player_0"]
    for key in ("basic", "opponent", "env", "lidar", "head_masks"):
        if key != "basic":
            assert np.array_equal(obs_a[key], obs_b[key]), key
    one, two = BTPlayer("bt_hard"), BTPlayer("bt_hard")
    one.reset(5)
    two.reset(5)
    obs_b = dict(obs_b, basic=obs_a["basic"])  # own clock and previous action aside
    assert np.array_equal(one.act(obs_a), two.act(obs_b))


# -- strength: the levels' order -------------------------------------------------------


@pytest.fixture(scope="module")
def league_arena():
    return parallel_env(**LEAGUE_ARENA)


def win_rate(env, a, b, matches):
    results = play_matches(make_player_factory(a), make_player_factory(b), seeds=range(matches),
                           regions=range(8), arena=env.config)
    assert results.matches == matches
    assert set(r.region for r in results.outcomes) == set(range(8))
    return results


def test_bt_easy_beats_random_play(league_arena):
    results = win_rate(league_arena, "bt_easy", "random", 40)
    assert results.win_rate >= 0.85, results.summary()


def test_bt_hard_beats_bt_easy(league_arena):
    results = win_rate(league_arena, "bt_hard", "bt_easy", 40)
    assert results.win_rate >= 0.6, results.summary()


def test_bt_medium_sits_between_easy_and_hard(league_arena):
    over_easy = win_rate(league_arena, "bt_medium", "bt_easy", 40)
    under_hard = win_rate(league_arena, "bt_medium", "bt_hard", 40)
    assert over_easy.wins > over_easy.losses, over_easy.summary()
    assert under_hard.losses > under_hard.wins, under_hard.summary()


@pytest.mark.slow
def test_bt_easy_beats_random_play_in_90_percent_of_100_matches(league_arena):
    results = win_rate(league_arena, "bt_easy", "random", 100)
    assert results.win_rate >= 0.9, results.summary()


@pytest.mark.slow
def test_bt_hard_beats_bt_easy_in_70_percent_of_100_matches(league_arena):
    results = win_rate(league_arena, "bt_hard", "bt_easy", 100)
    assert results.win_rate >= 0.7, results.summary()


@pytest.mark.slow
def test_bt_medium_sits_between_easy_and_hard_over_100_matches(league_arena):
    over_easy = win_rate(league_arena, "bt_medium", "bt_easy", 100)
    under_hard = win_rate(league_arena, "bt_medium", "bt_hard", 100)
    over_random = win_rate(league_arena, "bt_medium", "random", 100)
    assert over_easy.win_rate > 0.5, over_easy.summary()
    assert under_hard.loss_rate > 0.5, under_hard.summary()
    assert over_random.win_rate >= 0.9, over_random.summary()

