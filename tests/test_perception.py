"""What the rays see: depth image, lidar ring, visibility, memory of the opponent."""

import math

import numpy as np
import pytest

from envs import sim
from envs import spaces as sp

from conftest import box, flat_map, scenario

CENTRE_COLUMNS = slice(sp.DEPTH_SHAPE[1] // 2 - 1, sp.DEPTH_SHAPE[1] // 2 + 1)
# the two rows just below the horizon at pitch 0
EYE_ROWS = slice(sp.DEPTH_SHAPE[0] // 2, sp.DEPTH_SHAPE[0] // 2 + 2)


def test_depth_image_shows_a_wall_at_its_distance():
    env = scenario(flat_map([box("wall", 60, 40, 0.3, 15, 4)]))
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    env.core.place(1, 10.0, 70.0)
    depth = env.core.depth[0] * env.config.depth_range
    # the face (59.7 m) rasterises to the 0.5 m cell border at 59.5 m, and the
    # walk finds it there at any range (hits are taken on the 0.5 m grid)
    assert depth[EYE_ROWS, CENTRE_COLUMNS] == pytest.approx(19.5, abs=0.02)
    # the top rows look over the 4 m wall to the sky
    assert env.core.depth[0][0, CENTRE_COLUMNS].min() == 1.0


def test_depth_image_bottom_rows_see_the_ground_nearby():
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    bottom = env.core.depth[0][-1, CENTRE_COLUMNS] * env.config.depth_range
    expected = sim.EYE_HEIGHT[sim.ST_STAND] / math.sin(math.radians(env.config.depth_vfov_deg / 2) * (1 - 1 / 40))
    assert bottom == pytest.approx(expected, rel=0.05)


def test_depth_image_shows_the_opponent_in_the_open():
    env = scenario(flat_map(width=200.0))
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    env.core.place(1, 70.0, 40.0)
    depth = env.core.depth[0] * env.config.depth_range
    assert depth[EYE_ROWS, CENTRE_COLUMNS] == pytest.approx(29.75, abs=0.5)


def test_lidar_reports_distance_kind_and_height_of_what_it_hits():
    env = scenario(flat_map([box("crate", 45.5, 40, 0.5, 0.5, 1.5)]))
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    ray = env.core.lidar[0, 0]
    assert ray[0] * env.config.lidar_range == pytest.approx(5.0, abs=0.5)
    assert ray[1] == pytest.approx((sp.OBSTACLE_KINDS.index("crate") + 1) / (len(sp.OBSTACLE_KINDS) + 1))
    assert ray[2] == pytest.approx(0.15, abs=0.01)
    behind = env.core.lidar[0, sp.LIDAR_RAYS // 2]
    assert behind[0] == 1.0 and behind[1] == 0.0


def test_lidar_ring_turns_with_the_agent():
    env = scenario(flat_map([box("wall", 47, 40, 0.3, 5, 3), box("rock", 40, 46, 1.5, 1.5, 2)]))
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    ring = env.core.lidar[0].copy()
    k = 12
    env.core.place(0, 40.0, 40.0, yaw=-k * 2 * math.pi / sp.LIDAR_RAYS)
    turned = env.core.lidar[0]
    # the same world direction is k rays further round the ring after turning k steps clockwise
    assert np.abs(np.roll(ring, k, axis=0) - turned).max() < 0.03


def test_opponent_behind_a_wall_is_not_visible_and_in_the_open_is():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 6, 3)]))
    env.core.place(1, 60.0, 40.0)
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    opp = env.core.opponent[0]
    # hidden and never seen: nothing gives its direction away
    assert opp[sp.OPPONENT.offset("visible")] == 0.0 and opp[sp.OPPONENT.offset("in_fov")] == 0.0
    env.core.place(1, 60.0, 55.0)
    env.core.place(0, 40.0, 40.0, yaw=math.atan2(15, 20))
    opp = env.core.opponent[0]
    assert opp[sp.OPPONENT.offset("visible")] == 1.0
    assert opp[sp.OPPONENT.offset("distance")] == pytest.approx(25.0 / sp.FAR_M, abs=1e-4)
    assert opp[sp.OPPONENT.slice("part_visible")].tolist() == [1.0, 1.0, 1.0]


def test_opponent_behind_the_view_cone_is_not_seen():
    env = scenario(flat_map())
    env.core.place(1, 60.0, 40.0)
    env.core.place(0, 40.0, 40.0, yaw=math.pi)
    assert env.core.opponent[0][sp.OPPONENT.offset("visible")] == 0.0


def test_crouching_behind_a_low_wall_hides_the_whole_body():
    # 1.2 m: over a 1.1 m wall a standing eye 10 m off sees the top of a crouched head (1.08 m)
    env = scenario(flat_map([box("low_wall", 49.0, 40.0, 0.2, 3.0, 1.2)]))
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    env.core.place(1, 50.2, 40.0, posture=sim.ST_CROUCH)
    assert env.core.opponent[0][sp.OPPONENT.offset("visible")] == 0.0
    env.core.place(1, 50.2, 40.0, posture=sim.ST_STAND)
    assert env.core.opponent[0][sp.OPPONENT.offset("visible")] == 1.0


def test_last_seen_position_is_remembered_after_the_opponent_hides():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 6, 3)]))
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    env.core.place(1, 60.0, 60.0)
    env.core.place(0, 40.0, 40.0, yaw=math.atan2(20, 20))
    assert env.core.opponent[0][sp.OPPONENT.offset("visible")] == 1.0
    env.core.place(1, 60.0, 40.0)
    opp = env.core.opponent[0]
    assert opp[sp.OPPONENT.offset("visible")] == 0.0 and opp[sp.OPPONENT.offset("seen_ever")] == 1.0
    seen = opp[sp.OPPONENT.slice("last_seen_world")]
    assert seen == pytest.approx([2 * 60 / 100 - 1, 2 * 60 / 80 - 1], abs=1e-5)


def _brute_force_body_hit(parts, origin, direction, reach=20.0, step=0.005):
    """March 5 mm steps along the ray; the first body part (a vertical cylinder) a point falls inside."""
    for t in np.arange(0.0, reach, step):
        p = origin + t * direction
        for k in range(3):
            cx, cy, z0, z1, r = parts[k]
            if (p[0] - cx) ** 2 + (p[1] - cy) ** 2 <= r * r and z0 <= p[2] <= z1:
                return k
    return -1


@pytest.mark.parametrize("pitch_deg,recoil_deg", [(-60.0, 20.0), (-20.0, -20.0), (-50.0, 15.0), (-30.0, 0.0)])
def test_target_in_crosshair_follows_the_barrel_with_its_recoil(pitch_deg, recoil_deg):
    env = scenario(flat_map())
    env.core.place(0, 40.0, 40.0, yaw=0.0)
    env.core.place(1, 42.0, 40.0, yaw=math.pi)
    st = env.core.state
    st[0, sim.S_PITCH], st[0, sim.S_RECOIL_PITCH] = math.radians(pitch_deg), math.radians(recoil_deg)
    env.core._observe()
    barrel = math.radians(pitch_deg + recoil_deg)
    direction = np.array([math.cos(barrel), 0.0, math.sin(barrel)])
    parts = np.empty((3, 5))
    sim.body_parts(st, 1, parts)
    k = _brute_force_body_hit(parts, np.array(sim.eye_position(st, 0)), direction)
    expected = 1.0 if k >= 0 and st[0, sim.S_PART_VIS0 + k] > 0 else 0.0
    assert env.core.opponent[0, sp.OPPONENT.offset("target_in_crosshair")] == expected
