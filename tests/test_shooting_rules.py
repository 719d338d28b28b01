"""NSRL shooting rule: shots land in the confidence region of the most visible part, bursts within r/3."""

import math

import numpy as np
import pytest

from envs import sim
from envs import spaces as sp

from conftest import box, face, flat_map, scenario
from test_physics import act, step

BASE_ANGLE = math.atan(40.0 / 1500.0)


def shoot_range(distance, shots, gap_steps, obstacles=(), target_posture=sim.ST_STAND, rules=True, seed=0,
                shooter=None, nsrl=None):
    """Fire at a target that cannot die; returns each shot's angular offset (yaw, pitch)
    from the aim point and the body part aimed at. ``shooter``: heads the shooter holds every step."""
    env = scenario(flat_map(list(obstacles), width=200.0 + distance), combatant={"max_health": 1e12},
                   rifle={"magazine": 10 ** 6},
                   nsrl={"shooting_rules": rules, **(nsrl or {})}, max_steps=10 ** 6)
    env.reset(seed=seed, options={"spawn": [(20.0, 40.0), (20.0 + distance, 40.0)]})
    env.core.place(1, 20.0 + distance, 40.0, yaw=math.pi, posture=target_posture)
    face(env, 0, 1)
    offsets, parts = [], []
    hold = act(posture=[sp.POSTURE_STAND, sp.POSTURE_CROUCH, sp.POSTURE_PRONE][target_posture])
    shooter = shooter or {}
    while len(offsets) < shots:
        for _ in range(gap_steps - 1):
            step(env, act(**shooter), hold)
        _, _, _, _, infos = step(env, act(fire=1, **shooter), hold)
        info = infos["player_0"]
        for row in info["shots"][: info["num_shots"]]:
            origin, impact = row[0:3], row[3:6]
            st = env.core.state
            k = next((p for p in sim.AIM_PRIORITY if st[0, sim.S_PART_VIS0 + p] > 0), sim.PART_TORSO)
            parts_b = np.empty((3, 5))
            sim.body_parts(st, 1, parts_b)
            aim = np.array([parts_b[k, 0], parts_b[k, 1], 0.5 * (parts_b[k, 2] + parts_b[k, 3])]) - origin
            shot = impact - origin
            aim_yaw, aim_pitch = math.atan2(aim[1], aim[0]), math.atan2(aim[2], math.hypot(aim[0], aim[1]))
            yaw, pitch = math.atan2(shot[1], shot[0]), math.atan2(shot[2], math.hypot(shot[0], shot[1]))
            offsets.append(((yaw - aim_yaw) * math.cos(aim_pitch), pitch - aim_pitch))
            parts.append(k)
    return np.array(offsets), np.array(parts)


@pytest.mark.parametrize("distance", [15.0, 60.0, 150.0])
def test_single_shots_land_inside_the_confidence_region_as_a_truncated_gaussian(distance):
    offsets, _ = shoot_range(distance, shots=1500, gap_steps=4)
    radius = np.hypot(offsets[:, 0], offsets[:, 1])
    assert radius.max() <= BASE_ANGLE * (1 + 1e-6)
    # a 2-D Gaussian of sigma r/2 truncated at r has this share within r/2
    expected = (1 - math.exp(-0.5)) / (1 - math.exp(-2.0))
    assert abs((radius <= BASE_ANGLE / 2).mean() - expected) < 0.05
    # and no direction is preferred
    assert abs(offsets[:, 0].mean()) < 0.1 * BASE_ANGLE and abs(offsets[:, 1].mean()) < 0.1 * BASE_ANGLE


def test_consecutive_shots_of_a_burst_land_within_a_third_of_r_of_each_other():
    offsets, _ = shoot_range(40.0, shots=2000, gap_steps=1)
    radius = np.hypot(offsets[:, 0], offsets[:, 1])
    assert radius.max() <= BASE_ANGLE * (1 + 1e-6)
    jumps = np.hypot(*np.diff(offsets, axis=0).T)
    assert jumps.max() <= BASE_ANGLE / 3 * (1 + 1e-6)
    assert jumps.mean() > 0.05 * BASE_ANGLE  # bursts still wander


def test_the_region_in_metres_grows_with_distance():
    near, _ = shoot_range(15.0, shots=300, gap_steps=4)
    far, _ = shoot_range(150.0, shots=300, gap_steps=4)
    spread_near = 15.0 * np.hypot(*near.T).mean()
    spread_far = 150.0 * np.hypot(*far.T).mean()
    assert spread_far == pytest.approx(10 * spread_near, rel=0.25)
    assert 15.0 * BASE_ANGLE == pytest.approx(0.40, abs=1e-3)  # the paper: 40 cm at 15 m


def test_aim_point_follows_body_part_priority_when_parts_are_hidden():
    _, parts = shoot_range(20.0, shots=20, gap_steps=4)
    assert set(parts) == {sim.PART_TORSO}
    # a 1.5 m wall in front of the target hides legs and torso: the rule aims at the head
    _, parts = shoot_range(20.0, shots=20, gap_steps=4, obstacles=[box("wall", 39.0, 40.0, 0.2, 3.0, 1.5)])
    assert set(parts) == {sim.PART_HEAD}


def test_with_the_rule_off_the_barrel_stays_where_heads_and_recoil_put_it():
    env = scenario(flat_map(), nsrl={"shooting_rules": False})
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 60.0, 40.0, yaw=math.pi)
    face(env, 0, 1)
    yaw0, pitch0 = env.core.state[0, sim.S_YAW], env.core.state[0, sim.S_PITCH]
    left = sp.GUN_YAW_DELTAS_DEG.index(2.0)
    step(env, act(fire=1, gun_yaw=left))
    st = env.core.state
    assert st[0, sim.S_YAW] == pytest.approx(yaw0 + math.radians(2.0))
    assert st[0, sim.S_PITCH] == pytest.approx(pitch0)
    assert st[0, sim.S_RECOIL_PITCH] > 0
    # while with the rule on the barrel settles on the target
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 60.0, 40.0, yaw=math.pi)
    face(env, 0, 1)
    step(env, act(fire=1, gun_yaw=left))
    assert abs(env.core.state[0, sim.S_YAW]) < math.radians(0.5)


def test_the_rule_only_takes_shots_the_barrel_points_near_the_target():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0, yaw=math.radians(40.0))  # the target is in view, 40 degrees off the barrel
    env.core.place(1, 60.0, 40.0, yaw=math.pi)
    assert env.core.state[0, sim.S_VISIBLE] == 1.0
    yaw0 = env.core.state[0, sim.S_YAW]
    _, _, _, _, infos = step(env, act(fire=1))
    assert infos["player_0"]["hits"].sum() == 0
    assert env.core.state[0, sim.S_YAW] == pytest.approx(yaw0)  # the barrel was not pulled onto the target


CROUCH_ADS = dict(posture=sp.POSTURE_CROUCH, special=sp.SPECIAL_ADS)
JUMPING = dict(posture=sp.POSTURE_JUMP)


def test_the_confidence_region_follows_the_rifles_spread():
    from envs.config import RifleConfig
    rf = RifleConfig()
    radius = {}
    for name, shooter in (("stand", None), ("crouch_ads", CROUCH_ADS), ("jump", JUMPING)):
        offsets, _ = shoot_range(25.0, shots=400, gap_steps=4, shooter=shooter)
        radius[name] = np.hypot(offsets[:, 0], offsets[:, 1])
    # crouched with ADS: the baseline times crouch and ADS factors of the spread
    tight = BASE_ANGLE * rf.spread_crouch_factor * rf.spread_ads_factor
    assert radius["crouch_ads"].max() <= tight * (1 + 1e-6)
    assert radius["crouch_ads"].mean() < 0.5 * radius["stand"].mean()
    # in the air: the airborne spread widens it
    assert radius["jump"].mean() > 2.0 * radius["stand"].mean()
    assert radius["stand"].max() <= BASE_ANGLE * (1 + 1e-6)


def test_with_confidence_follows_spread_off_the_region_is_the_fixed_baseline():
    fixed = {"confidence_follows_spread": False}
    stand, _ = shoot_range(25.0, shots=300, gap_steps=4, nsrl=fixed)
    crouch, _ = shoot_range(25.0, shots=300, gap_steps=4, shooter=CROUCH_ADS, nsrl=fixed)
    jump, _ = shoot_range(25.0, shots=300, gap_steps=4, shooter=JUMPING, nsrl=fixed)
    for offsets in (stand, crouch, jump):
        radius = np.hypot(offsets[:, 0], offsets[:, 1])
        assert radius.max() <= BASE_ANGLE * (1 + 1e-6)
        assert radius.mean() == pytest.approx(np.hypot(*stand.T).mean(), rel=0.15)
