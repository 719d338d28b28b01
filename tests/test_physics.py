"""Movement, collision, shots, damage, recoil, reload, jump: the rules of the arena."""

import math

import numpy as np
import pytest

from envs import parallel_env
from envs import sim
from envs import spaces as sp
from envs.actions import random_legal_actions

from conftest import SMALL, box, face, flat_map, scenario


# Ballistics tests aim by hand: the shooting rule would move the aim point.
RAW_AIM = {"shooting_rules": False}


def act(**heads) -> np.ndarray:
    """The no-op action with some heads set by name."""
    a = sp.NOOP_ACTION.copy()
    for name, value in heads.items():
        a[sp.HEAD_INDEX[name]] = value
    return a


def step(env, a0=None, a1=None):
    return env.step({"player_0": act() if a0 is None else a0, "player_1": act() if a1 is None else a1})


def test_agents_never_end_a_step_inside_an_obstacle_or_out_of_bounds():
    env = parallel_env(**SMALL)
    rng = np.random.default_rng(1)
    m = env.arena_map
    obs, _ = env.reset(seed=1)
    for _ in range(3000):
        masks = np.stack([obs[a]["head_masks"] for a in env.agents])
        acts = random_legal_actions(rng, masks)
        acts[:, sp.H_MOVE_TYPE] = sp.MOVE_SPRINT * (masks[:, sp.HEAD_OFFSETS[sp.H_MOVE_TYPE] + 3] > 0)
        acts[:, sp.H_FIRE] = 0  # keep both alive: long walks
        obs, *_ = env.step({a: acts[i] for i, a in enumerate(env.agents)})
        for x, y, _z in env.core.positions():
            assert 0 < x < m.width and 0 < y < m.height
            ix, iy = m.cell_of(x, y)
            assert not m.blocked[iy, ix] and m.kind[iy, ix] == 0
        if not env.agents:
            obs, _ = env.reset()


def test_walking_into_a_wall_stops_at_it_and_reports_blocked():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 10, 3)]))
    env.core.place(0, 45.0, 40.0, yaw=0.0)
    env.core.place(1, 10.0, 10.0)
    for _ in range(40):
        obs, *_ = step(env, act(move_type=sp.MOVE_RUN, motion=0))
    x = env.core.state[0, sim.S_X]
    assert 48.5 < x < 49.7
    assert obs["player_0"]["basic"][sp.BASIC.offset("blocked")] == 1.0


def test_motion_directions_are_relative_to_the_view():
    env = scenario(flat_map())
    env.core.place(0, 50.0, 40.0, yaw=math.pi / 2)  # facing north
    env.core.place(1, 10.0, 10.0)
    step(env, act(move_type=sp.MOVE_WALK, motion=4))  # 90 degrees left of north = west
    st = env.core.state
    assert st[0, sim.S_X] < 50.0 - 0.1 and abs(st[0, sim.S_Y] - 40.0) < 1e-6


def test_a_shot_at_a_visible_standing_target_from_close_range_hits():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 50.0, 40.0, yaw=math.pi)
    face(env, 0, 1, part_height=1.2)
    assert env.core.state[0, sim.S_VISIBLE] == 1.0
    _, _, _, _, infos = step(env, act(fire=1))
    info = infos["player_0"]
    assert info["num_shots"] == 1 and info["hits"][sp_torso()] == 1
    assert env.core.state[1, sim.S_HEALTH] == pytest.approx(100 - env.config.combatant.damage_torso)


def sp_torso():
    return sim.PART_NAMES.index("torso")


@pytest.mark.parametrize("rules", [True, False], ids=["shooting_rules", "raw_aim"])
def test_a_prone_target_behind_low_cover_cannot_be_hit(rules):
    env = scenario(flat_map([box("low_wall", 49.0, 40.0, 0.2, 3.0, 0.9)]), nsrl={"shooting_rules": rules})
    env.core.place(0, 40.0, 40.0)
    # lying close behind it, head first (the prone body keeps its head out of the wall's clearance)
    env.core.place(1, 50.9, 40.0, yaw=math.pi, posture=sim.ST_PRONE)
    assert env.core.state[0, sim.S_VISIBLE] == 0.0
    hits = 0
    for pitch_height in np.linspace(0.0, 0.6, 12):
        face(env, 0, 1, part_height=pitch_height)
        for _ in range(5):
            _, _, _, _, infos = step(env, act(fire=1), act(posture=sp.POSTURE_PRONE))
            hits += int(infos["player_0"]["hits"].sum())
    assert hits == 0 and env.core.state[1, sim.S_HEALTH] == 100.0


def test_the_same_target_standing_behind_the_low_cover_is_visible_and_hittable():
    env = scenario(flat_map([box("low_wall", 49.0, 40.0, 0.2, 3.0, 0.9)]), nsrl=RAW_AIM)
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 50.2, 40.0, yaw=math.pi)
    face(env, 0, 1, part_height=1.6)
    assert env.core.state[0, sim.S_PART_VIS0 + sim.PART_HEAD] == 1.0
    # the legs' top (0.9 m, as high as the wall but further off) shows over it to an eye looking down: the
    # legs are visible by their rim, and their middle is not
    assert env.core.state[0, sim.S_PART_VIS0 + sim.PART_LEGS] == 1.0
    assert not sim.line_of_sight(env.arena_map.top, env.arena_map.ceiling, 0.5, *sim.eye_position(env.core.state, 0), 50.0, 40.0, 0.45)
    _, _, terms, _, infos = step(env, act(fire=1))
    assert infos["player_0"]["hits"][sim.PART_HEAD] == 1
    assert terms["player_0"]  # a head shot kills


def test_damage_depends_on_the_body_part():
    damage = {}
    for part, height in (("head", 1.62), ("torso", 1.2), ("legs", 0.45)):
        env = scenario(flat_map(), nsrl=RAW_AIM)
        env.core.place(0, 40.0, 40.0)
        env.core.place(1, 48.0, 40.0, yaw=math.pi)
        face(env, 0, 1, part_height=height)
        step(env, act(fire=1, special=sp.SPECIAL_ADS))
        damage[part] = 100.0 - env.core.state[1, sim.S_HEALTH]
    c = env.config.combatant
    assert damage == {"head": c.damage_head, "torso": c.damage_torso, "legs": c.damage_legs}


def test_recoil_kicks_the_barrel_up_and_recovers():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 10.0, 10.0)
    for _ in range(5):
        step(env, act(fire=1))
    kicked = env.core.state[0, sim.S_RECOIL_PITCH]
    assert kicked > math.radians(1.0)
    for _ in range(10):
        step(env)
    assert env.core.state[0, sim.S_RECOIL_PITCH] < 0.05 * kicked


def test_spread_grows_with_movement_and_shrinks_with_crouch_and_ads():
    env = scenario(flat_map())
    env.core.place(1, 10.0, 10.0)

    def spread(**heads):
        env.core.place(0, 50.0, 40.0)
        step(env, act(**heads))
        return env.core.state[0, sim.S_SPREAD]

    still = spread()
    assert spread(move_type=sp.MOVE_RUN, motion=0) > still
    assert spread(posture=sp.POSTURE_CROUCH) < still
    assert spread(special=sp.SPECIAL_ADS) < still


def test_an_empty_magazine_reloads_by_itself_and_refills_after_the_reload_time():
    env = scenario(flat_map(), rifle={"magazine": 5, "reserve": 20})
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 10.0, 10.0)
    for _ in range(5):
        obs, *_ = step(env, act(fire=1))
    fire_mask = obs["player_0"]["head_masks"][sp.HEAD_OFFSETS[sp.H_FIRE] + 1]
    assert env.core.state[0, sim.S_MAG] == 0 and fire_mask == 0
    assert env.core.state[0, sim.S_RELOAD_LEFT] > 0  # nobody asked: the empty rifle reloads
    steps_needed = math.ceil(env.config.rifle.reload_seconds * env.config.decision_hz)
    for _ in range(steps_needed - 2):
        step(env)
    assert env.core.state[0, sim.S_MAG] == 0
    for _ in range(3):
        step(env)
    assert env.core.state[0, sim.S_MAG] == 5 and env.core.state[0, sim.S_RESERVE] == 15


def test_reload_is_legal_only_once_the_magazine_is_down_to_its_fraction():
    env = scenario(flat_map(), rifle={"magazine": 20, "reserve": 40, "reload_below_fraction": 0.25})
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 10.0, 10.0)
    reload_legal = []
    for _ in range(16):
        obs, *_ = step(env, act(fire=1))
        reload_legal.append(bool(obs["player_0"]["head_masks"][sp.HEAD_OFFSETS[sp.H_SPECIAL] + sp.SPECIAL_RELOAD]))
    mags = 20 - np.arange(1, 17)
    assert reload_legal == (mags <= 5).tolist()
    step(env, act(special=sp.SPECIAL_RELOAD))
    assert env.core.state[0, sim.S_RELOAD_LEFT] > 0


def test_a_masked_reload_sent_anyway_does_nothing():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 10.0, 10.0)
    step(env, act(fire=1))
    step(env, act(special=sp.SPECIAL_RELOAD))
    assert env.core.state[0, sim.S_RELOAD_LEFT] == 0 and env.core.state[0, sim.S_MAG] == 29


def test_jump_leaves_the_ground_holds_the_posture_mask_and_lands():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 10.0, 10.0)
    obs, *_ = step(env, act(posture=sp.POSTURE_JUMP))
    assert env.core.state[0, sim.S_Z] > 0.1
    posture_mask = sp.split_masks(obs["player_0"]["head_masks"])["posture"]
    assert posture_mask.tolist() == [False, False, False, True]
    for _ in range(10):
        obs, *_ = step(env, act(posture=sp.POSTURE_JUMP))
        if env.core.state[0, sim.S_AIRBORNE] == 0:
            break
    assert env.core.state[0, sim.S_Z] == 0.0


def test_prone_masks_jump_and_sprint():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0, posture=sim.ST_PRONE)
    masks = sp.split_masks(env.core.masks[0])
    assert not masks["posture"][sp.POSTURE_JUMP] and not masks["move_type"][sp.MOVE_SPRINT]
    assert masks["lean"].tolist() == [True, False, False]


def test_gunfire_is_heard_within_the_radius_only():
    env = scenario(flat_map(width=400.0, height=80.0), rifle={"hearing_radius": 100.0})
    env.core.place(0, 20.0, 40.0, yaw=math.pi)
    env.core.place(1, 100.0, 40.0)
    obs, *_ = step(env, act(fire=1))
    assert obs["player_1"]["opponent"][sp.OPPONENT.offset("heard_now")] == 1.0
    heard = env.core.state[1, [sim.S_HEARD_X, sim.S_HEARD_Y]]
    assert np.hypot(*(heard - [20.0, 40.0])) <= 0.05 * 80.0 + 1e-6
    env.core.place(1, 300.0, 40.0)
    obs, *_ = step(env, act(fire=1))
    assert obs["player_1"]["opponent"][sp.OPPONENT.offset("heard_now")] == 0.0


def test_simultaneous_kills_are_a_draw_not_a_win_for_the_first_index():
    env = scenario(flat_map(), nsrl=RAW_AIM)
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 50.0, 40.0, yaw=math.pi)
    face(env, 0, 1, part_height=1.62)
    face(env, 1, 0, part_height=1.62)
    _, rewards, terms, _, infos = step(env, act(fire=1, special=sp.SPECIAL_ADS), act(fire=1, special=sp.SPECIAL_ADS))
    assert all(terms.values())
    assert infos["player_0"]["winner"] == -1
    assert infos["player_0"]["reward_terms"][sim.REWARD_TERMS.index("draw")] == env.config.rewards.draw


# -- the prone body: a capsule along the view, kept out of obstacles ----------

def _head_in_obstacle(env, a: int) -> bool:
    from envs.sim import PART_HEAD, body_parts
    parts = np.empty((3, 5))
    body_parts(env.core.state, a, parts)
    x, y = parts[PART_HEAD, 0], parts[PART_HEAD, 1]
    m = env.arena_map
    ix, iy = m.cell_of(x, y)
    return bool(m.kind[iy, ix] > 0)


def test_lying_down_facing_a_wall_is_masked_and_refused():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 10, 3)]))
    env.core.place(0, 48.3, 40.0, yaw=0.0)  # the centre is clear, the head would be in the wall
    env.core.place(1, 10.0, 10.0)
    prone = sp.HEAD_OFFSETS[sp.H_POSTURE] + sp.POSTURE_PRONE
    assert env.core.masks[0, prone] == 0
    step(env, act(posture=sp.POSTURE_PRONE))  # sent anyway
    assert env.core.state[0, sim.S_POSTURE] == sim.ST_STAND
    # facing away from the wall there is room
    env.core.place(0, 48.3, 40.0, yaw=math.pi)
    assert env.core.masks[0, prone] == 1
    step(env, act(posture=sp.POSTURE_PRONE))
    assert env.core.state[0, sim.S_POSTURE] == sim.ST_PRONE
    with pytest.raises(ValueError, match="prone body"):
        env.core.place(0, 48.3, 40.0, yaw=0.0, posture=sim.ST_PRONE)


def test_a_prone_body_crawling_into_a_wall_stops_with_its_head_outside():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 10, 3)]))
    env.core.place(0, 45.0, 40.0, yaw=0.0, posture=sim.ST_PRONE)
    env.core.place(1, 10.0, 10.0)
    for _ in range(150):
        step(env, act(posture=sp.POSTURE_PRONE, move_type=sp.MOVE_RUN, motion=0))
        assert not _head_in_obstacle(env, 0)
    x = env.core.state[0, sim.S_X]
    assert 47.5 < x < 48.5  # stopped short by the head, not by the centre (which could go on to 49.0)
    assert env.core.depth[0].max() > 0.0  # the eye is out of the wall: the image is not all zeros


def test_a_prone_body_cannot_turn_into_a_wall():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 10, 3)]))
    env.core.place(0, 48.3, 40.0, yaw=math.pi, posture=sim.ST_PRONE)
    env.core.place(1, 10.0, 10.0)
    left_45 = sp.HEAD_OFFSETS[sp.H_GUN_YAW] + sp.GUN_YAW_DELTAS_DEG.index(45.0)
    for _ in range(6):  # turn by 45 degrees again and again: from facing away, round towards the wall
        step(env, act(gun_yaw=sp.GUN_YAW_DELTAS_DEG.index(45.0), posture=sp.POSTURE_PRONE))
        assert not _head_in_obstacle(env, 0)
    # it stopped at -45 degrees: facing the wall (0) the head would be in it, and that turn is masked
    assert sim._wrap(env.core.state[0, sim.S_YAW]) == pytest.approx(-math.pi / 4)
    assert env.core.masks[0, left_45] == 0


def test_random_play_never_puts_a_prone_head_inside_an_obstacle():
    env = parallel_env(**SMALL)
    rng = np.random.default_rng(3)
    obs, _ = env.reset(seed=3)
    prone_steps = 0
    for _ in range(3000):
        masks = np.stack([obs[a]["head_masks"] for a in env.agents])
        acts = random_legal_actions(rng, masks)
        acts[:, sp.H_FIRE] = 0
        # lie down whenever allowed, and crawl
        can_lie = masks[:, sp.HEAD_OFFSETS[sp.H_POSTURE] + sp.POSTURE_PRONE] > 0
        acts[can_lie, sp.H_POSTURE] = sp.POSTURE_PRONE
        obs, *_ = env.step({a: acts[i] for i, a in enumerate(env.agents)})
        for a in range(2):
            if env.core.state[a, sim.S_POSTURE] == sim.ST_PRONE:
                prone_steps += 1
                assert not _head_in_obstacle(env, a)
        if not env.agents:
            obs, _ = env.reset()
    assert prone_steps > 2000
