"""Mechanics a policy that starts at random can live with, and the ways to find a hidden opponent:
a barrel that stays near the horizon and can be levelled, a rifle that is not reloading most of the
time, footsteps heard by pace, intel pings, and the per-match reset options of a curriculum."""

import math

import numpy as np
import pytest

from envs import parallel_env
from envs import sim
from envs import spaces as sp
from envs.actions import random_legal_actions

from conftest import SMALL, flat_map, scenario
from test_physics import act, step


def random_play(matches: int, seed: int = 0):
    """Random legal play on the small arena: (fire legal per step, barrel within the engage angle of a
    visible target per visible step), over both agents."""
    env = parallel_env(**SMALL)
    rng = np.random.default_rng(seed)
    engage = math.radians(env.config.nsrl.engage_angle_deg)
    fire_legal, on_target = [], []
    for match in range(matches):
        obs, _ = env.reset(seed=seed + match)
        while env.agents:
            masks = np.stack([obs[a]["head_masks"] for a in env.agents])
            fire_legal += list(masks[:, sp.HEAD_OFFSETS[sp.H_FIRE] + 1] > 0)
            actions = random_legal_actions(rng, masks)
            obs, *_ = env.step({a: actions[i] for i, a in enumerate(env.agents)})
            st = env.core.state
            on_target += [sim._aim_angle(st, a, 1 - a, np.empty((3, 5))) <= engage for a in range(2) if st[a, sim.S_VISIBLE] > 0]
    return np.mean(fire_legal), np.mean(on_target), len(on_target)


def test_a_random_policy_can_fire_and_points_near_a_visible_target():
    # An untrained policy picks about uniformly among the legal values of each head (random_legal_actions).
    fire_share, on_target_share, visible_steps = random_play(matches=100)
    assert fire_share >= 0.6
    assert visible_steps > 200
    assert on_target_share >= 0.2  # within the engage angle of a part it sees (sim._angle_to_target)


def test_pitch_values_are_centred_on_zero_and_level_brings_the_barrel_back():
    assert sum(sp.GUN_PITCH_DELTAS_DEG) == 0.0 and 0.0 in sp.GUN_PITCH_DELTAS_DEG
    assert sp.HEADS[sp.H_GUN_PITCH].values[sp.PITCH_LEVEL] == "level"
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 10.0, 10.0)
    down = sp.GUN_PITCH_DELTAS_DEG.index(-3.0)
    for _ in range(4):
        step(env, act(gun_pitch=down))
    assert env.core.state[0, sim.S_PITCH] == pytest.approx(math.radians(-12.0))
    obs, *_ = step(env, act(gun_pitch=sp.PITCH_LEVEL))
    assert env.core.state[0, sim.S_PITCH] == 0.0
    assert obs["player_0"]["head_masks"][sp.HEAD_OFFSETS[sp.H_GUN_PITCH] + sp.PITCH_LEVEL] == 1


def heard_after_one_step(distance: float, move_type: int, posture: int = sp.POSTURE_STAND, **overrides) -> bool:
    """Agent 0 moves one step at distance from agent 1, out of its sight: does agent 1 hear it?"""
    env = scenario(flat_map(), **overrides)
    env.core.place(1, 10.0, 40.0, yaw=math.pi)  # looking away, west
    env.core.place(0, 10.0 + distance, 40.0, yaw=0.0, posture=sp.POSTURE_CROUCH if posture == sp.POSTURE_CROUCH
                   else sim.ST_STAND)
    step(env, act(move_type=move_type, motion=0, posture=posture))
    st = env.core.state
    assert st[1, sim.S_VISIBLE] == 0
    return st[1, sim.S_HEARD_T] > sim.NEVER / 2


@pytest.mark.parametrize("move_type, key", [(sp.MOVE_WALK, "walk"), (sp.MOVE_RUN, "run"),
                                            (sp.MOVE_SPRINT, "sprint")])
def test_footsteps_are_heard_within_their_radius_and_never_beyond(move_type, key):
    radius = getattr(parallel_env(**SMALL).config.combatant, f"footsteps_{key}_m")
    speed = {"walk": 1.6, "run": 3.5, "sprint": 5.5}[key] * 0.1  # the mover is a step further after moving
    for distance in (0.5 * radius, radius - speed - 0.05):
        assert heard_after_one_step(distance, move_type), (key, distance)
    for distance in (radius + 0.05, radius + 5.0, 2.0 * radius):
        assert not heard_after_one_step(distance, move_type), (key, distance)


def test_sprint_carries_further_than_a_run_and_a_crouched_walk_is_near_silent():
    c = parallel_env(**SMALL).config.combatant
    assert c.footsteps_sprint_m > c.footsteps_run_m > c.footsteps_walk_m
    assert heard_after_one_step(c.footsteps_run_m - 1.0, sp.MOVE_RUN)
    assert not heard_after_one_step(c.footsteps_run_m - 1.0, sp.MOVE_WALK)
    assert not heard_after_one_step(3.0, sp.MOVE_WALK, posture=sp.POSTURE_CROUCH)
    assert not heard_after_one_step(5.0, sp.MOVE_STILL)


def test_heard_footsteps_feed_the_navmesh_target():
    env = parallel_env(**SMALL)
    env.reset(seed=3, options={"spawn_distance": (20.0, 25.0)})
    st = env.core.state
    assert st[1, sim.S_SEEN_T] < sim.NEVER / 2 and st[1, sim.S_HEARD_T] < sim.NEVER / 2
    sprint = act(move_type=sp.MOVE_SPRINT, motion=0)
    for _ in range(10):
        env.step({"player_0": sprint, "player_1": act()})
    assert st[1, sim.S_HEARD_T] > sim.NEVER / 2 and st[1, sim.S_SEEN_T] < sim.NEVER / 2
    goal = env.core._navmesh_goal(1, sp.PATH_NAVMESH_TARGET)
    assert goal == (st[1, sim.S_HEARD_X], st[1, sim.S_HEARD_Y])
    assert math.dist(goal, st[0, :2]) <= env.config.rifle.hearing_error * 40.0 + 1.0


def test_intel_pings_reveal_the_opponent_every_period_and_only_then():
    env = parallel_env(**SMALL)
    env.reset(seed=5, options={"intel_ping_s": 2.0})
    st = env.core.state
    heard = []
    for _ in range(45):
        step(env)
        heard.append(st[0, sim.S_HEARD_T])
    times = sorted({round(t, 6) for t in heard if t > sim.NEVER / 2})
    assert times == pytest.approx([2.0, 4.0])
    assert (st[0, sim.S_HEARD_X], st[0, sim.S_HEARD_Y]) == (st[1, sim.S_X], st[1, sim.S_Y])
    env.reset(seed=5)  # the option is for one match: the config's 0 again
    for _ in range(45):
        step(env)
    assert env.core.state[0, sim.S_HEARD_T] < sim.NEVER / 2


def test_spawn_distance_and_penalty_scale_options_apply_to_one_match():
    env = parallel_env(**SMALL)
    for seed in range(10):
        env.reset(seed=seed, options={"spawn_distance": (10.0, 12.0)})
        p = env.core.positions()
        assert 10.0 <= math.dist(p[0, :2], p[1, :2]) <= 12.0
    env.reset(seed=0, options={"penalty_scale": 0.0})
    assert env.core.reward_weights[list(sim.HUMAN_LIKE_TERMS)].tolist() == [0.0] * 4
    env.reset(seed=0)
    assert env.core.reward_weights[sim.R_BLIND] == env.config.rewards.blind_fire


@pytest.mark.parametrize("options", [{"spawn_distance": (5.0, 1.0)}, {"spawn_distance": "far"},
                                     {"intel_ping_s": -1.0}, {"intel_ping_s": "often"},
                                     {"penalty_scale": 2.0}, {"penalty_scale": True}])
def test_bad_curriculum_options_are_refused_naming_the_option(options):
    env = parallel_env(**SMALL)
    with pytest.raises(ValueError, match=next(iter(options))):
        env.reset(seed=0, options=options)


def test_bodies_keep_apart():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    env.core.place(1, 43.0, 40.0, yaw=math.pi)
    forward = act(move_type=sp.MOVE_RUN, motion=0)
    for _ in range(20):
        step(env, forward, forward)
    p = env.core.positions()
    assert math.dist(p[0, :2], p[1, :2]) >= sim.BODY_SEPARATION - 1e-9


def test_aim_shaping_pays_for_turning_toward_a_visible_target_only():
    env = scenario(flat_map())
    env.core.place(1, 60.0, 40.0)
    env.core.place(0, 40.0, 40.0, yaw=math.radians(20.0))
    step(env)  # the first step in sight sets the angle to improve on
    right = sp.GUN_YAW_DELTAS_DEG.index(-10.0)
    _, rewards, *_, infos = step(env, act(gun_yaw=right))
    aim = infos["player_0"]["reward_terms"][sim.R_AIM]
    assert aim == pytest.approx(env.config.rewards.aim * 10.0, rel=0.05)
    step(env, act(gun_yaw=right))  # onto the target
    _, rewards, *_, infos = step(env, act(gun_yaw=right))  # past it now: turning away
    assert infos["player_0"]["reward_terms"][sim.R_AIM] < 0


def test_navmesh_target_searches_the_spawn_region_when_nothing_is_known():
    env = parallel_env(**{**SMALL, "max_steps": 2000})
    env.reset(seed=2, options={"region": 5})
    core = env.core
    x0, y0, x1, y1 = core.regions[5]
    search = act(path_type=sp.PATH_NAVMESH_TARGET, move_type=sp.MOVE_RUN)
    for _ in range(600):
        obs, *_ = env.step({"player_0": search, "player_1": act()})
        if not env.agents:
            break
        st = core.state
        if st[0, sim.S_SEEN_T] > sim.NEVER / 2 or st[0, sim.S_HEARD_T] > sim.NEVER / 2:
            break  # found (or heard): the search is over
        assert x0 - 1.0 <= st[0, sim.S_X] <= x1 + 1.0 and y0 - 1.0 <= st[0, sim.S_Y] <= y1 + 1.0
    visited = (core.search_visits[0] > 0).mean()
    found = core.state[0, sim.S_SEEN_T] > sim.NEVER / 2
    assert found or visited >= 0.6, visited  # it covers most of the region, or it finds the opponent first


def test_without_navmesh_search_navmesh_target_waits_for_a_known_position():
    env = parallel_env(**SMALL, nsrl={"navmesh_search": False})
    obs, _ = env.reset(seed=2)
    masks = sp.split_masks(obs["player_0"]["head_masks"])
    assert not masks["path_type"][sp.PATH_NAVMESH_TARGET]
    env = parallel_env(**SMALL)
    obs, _ = env.reset(seed=2)
    assert sp.split_masks(obs["player_0"]["head_masks"])["path_type"][sp.PATH_NAVMESH_TARGET]
