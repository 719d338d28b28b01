"""Rooms under roofs: walls stop sight, bullets, depth and lidar; doors and windows let them through; a roof
hides what is under it from above; the map format carries roofs (version 2) and still reads version 1.

The depth and lidar reference marches each ray in 1 cm steps through the columns and the roofs. It is
written here, apart from the kernel (envs/raycast.py), so that the two cannot share a mistake."""

import math

import numpy as np
import pytest
from numba import njit

from envs import sim
from envs import spaces as sp
from envs.arena_map import ArenaMap, MapFileError, load_map
from envs.map_stats import reachable
from envs.navmesh import Navmesh
from envs.parallel_env import parallel_env
from envs.raycast import line_of_sight
from envs.settled import plan_settled_map

from conftest import box

STEP_M = 0.01
# One house on flat ground: 12 x 8 m, walls 0.3 m thick and 3 m tall, a roof from 2.7 to 3 m over it all;
# a door (2.6 m) in the south wall, a window (sill 1.15 m, as the settled map's) in the east wall and one in the
# north wall.
HOUSE = [
    box("building", 26.3, 16.15, 2.3, 0.15, 3.0), box("building", 33.7, 16.15, 2.3, 0.15, 3.0),  # south, door 28.7-31.3
    box("building", 26.5, 23.85, 2.5, 0.15, 3.0), box("building", 33.5, 23.85, 2.5, 0.15, 3.0),  # north, window 29-31
    box("building", 30.0, 23.85, 1.0, 0.15, 1.15),                                                 # its sill
    box("building", 24.15, 20.0, 3.7, 0.15, 3.0, yaw=math.pi / 2),                                 # west, whole
    box("building", 35.85, 17.6, 1.4, 0.15, 3.0, yaw=math.pi / 2),                                 # east, window 19-21
    box("building", 35.85, 22.4, 1.4, 0.15, 3.0, yaw=math.pi / 2),
    box("building", 35.85, 20.0, 1.0, 0.15, 1.15, yaw=math.pi / 2),                                # its sill
]
ROOF = [[30.0, 20.0, 6.0, 4.0, 0.0, 2.7, 3.0]]


def house_map(roofs=ROOF) -> ArenaMap:
    ground = np.zeros((80, 120), np.float32)  # 60 x 40 m
    return ArenaMap.from_arrays(60.0, 40.0, 0.5, ground, np.array(HOUSE, np.float32), roofs=np.array(roofs, np.float32))


def sight(m, a, b) -> bool:
    return line_of_sight(m.top, m.ceiling, m.cell_size, *a, *b)


def test_sight_and_bullets_stop_at_walls_and_the_roof_and_pass_through_the_door_and_windows():
    m = house_map()
    inside = (30.0, 20.0, 1.6)
    assert not sight(m, (15.0, 20.0, 1.6), inside)  # the west wall
    assert sight(m, (45.0, 20.0, 1.6), inside)  # the east window
    assert not sight(m, (45.0, 20.0, 0.5), (30.0, 20.0, 0.5))  # below its sill
    assert sight(m, (30.0, 5.0, 1.5), (30.0, 20.0, 1.5))  # the door
    assert not sight(m, (30.0, 5.0, 2.85), (30.0, 20.0, 2.85))  # the roof is the lintel above it
    assert not sight(m, (30.0, 20.0, 40.0), (31.0, 19.0, 1.0))  # from straight above
    assert not sight(m, (57.0, 20.0, 25.0), (33.0, 20.0, 1.0))  # from above at a slant, over the wall
    without_roof = house_map(roofs=np.zeros((0, 7)))
    assert sight(without_roof, (30.0, 20.0, 40.0), (31.0, 19.0, 1.0))
    assert sight(without_roof, (30.0, 5.0, 2.85), (30.0, 20.0, 2.85))


def test_under_the_roof_one_is_hidden_from_above_yet_seen_through_the_window_one_stands_behind():
    m = house_map()
    env = parallel_env(arena_map=m)
    env.reset(seed=0, options={"spawn": [(5.0, 5.0), (55.0, 35.0)]})
    core = env.core
    core.place(0, 33.0, 20.0, yaw=0.0)  # inside, behind the east window
    core.place(1, 45.0, 20.0, yaw=math.pi)  # outside it, looking in
    assert core.state[1, sim.S_VISIBLE] == 1.0 and core.state[0, sim.S_VISIBLE] == 1.0
    core.place(1, 12.0, 20.0, yaw=0.0)  # outside the west wall, looking at it
    assert core.state[1, sim.S_VISIBLE] == 0.0
    parts = np.empty((3, 5))
    sim.body_parts(core.state, 0, parts)
    for k in range(3):  # an eye high above (a hilltop, a tower) sees no part of it
        assert not sim.part_in_sight(m.top, m.ceiling, m.cell_size, 33.0, 20.0, 30.0, parts, k)
        assert not sim.part_in_sight(m.top, m.ceiling, m.cell_size, 50.0, 20.0, 20.0, parts, k)


def test_a_shot_through_the_window_hits_and_one_into_the_wall_does_not():
    from envs.combat import _shoot  # noqa: F401 (the shot is segment_hit, as below)
    from envs.raycast import segment_hit

    m = house_map()
    assert segment_hit(m.top, m.ceiling, 0.5, 45.0, 20.0, 1.5, 33.0, 20.0, 1.5) > 1.0
    f = segment_hit(m.top, m.ceiling, 0.5, 45.0, 22.5, 1.5, 33.0, 22.5, 1.5)
    assert abs((45.0 - 12.0 * f) - 36.0) < 0.3  # stopped at the east wall's face


@njit(cache=True)
def _march(top, ceiling, cs, x, y, z, dx, dy, slope, max_d):
    """Horizontal distance to the first 1 cm sample inside a column or a roof, or -1."""
    ny, nx = top.shape
    for i in range(int(max_d / STEP_M) + 1):
        s = i * STEP_M
        ix, iy = int(math.floor((x + dx * s) / cs)), int(math.floor((y + dy * s) / cs))
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
            return -1.0
        h = z + slope * s
        if top[iy, ix] >= h or (ceiling[0, iy, ix] <= h <= ceiling[1, iy, ix]):
            return s
    return -1.0


@njit(cache=True)
def _reference_depth(top, ceiling, cs, ex, ey, ez, yaw, pitch, vfov, hfov, depth_range, out):
    rows, cols = out.shape
    for c in range(cols):
        a = yaw + 0.5 * hfov * (1.0 - (2.0 * c + 1.0) / cols)
        dx, dy = math.cos(a), math.sin(a)
        for r in range(rows):
            elev = pitch + 0.5 * vfov - (r + 0.5) * vfov / rows
            s = _march(top, ceiling, cs, ex, ey, ez, dx, dy, math.tan(elev), depth_range)
            out[r, c] = depth_range if s < 0 else min(s / math.cos(elev), depth_range)


@pytest.fixture(scope="module")
def settled():
    return plan_settled_map(seed=0)


def test_depth_and_lidar_in_and_around_houses_match_a_brute_force_march(settled):
    arena_map, plan = settled
    env = parallel_env(arena_map=arena_map)
    env.reset(seed=0)
    core, cfg = env.core, env.config
    houses = [h for s in plan.settlements for h in s.houses_with_rooms]
    rng = np.random.default_rng(3)
    got_d, ref_d, got_l, ref_l, indoor = [], [], [], [], 0
    while len(got_d) < 16:
        cx, cy, hl, hw, yaw, _, _ = houses[int(rng.integers(len(houses)))]
        r = rng.uniform(0.0, max(hl, hw) + 6.0)
        a = rng.uniform(-math.pi, math.pi)
        x, y = cx + r * math.cos(a), cy + r * math.sin(a)
        try:
            core.place(0, x, y, yaw=rng.uniform(-math.pi, math.pi), pitch=math.radians(rng.uniform(-10, 25)))
        except ValueError:
            continue
        core.state[1, sim.S_ALIVE] = 0.0
        core._observe()
        st = core.state
        ex, ey, ez = sim.eye_position(st, 0)
        indoor += arena_map.ceiling[0, int(y / 0.5), int(x / 0.5)] < np.inf
        ref = np.zeros(sp.DEPTH_SHAPE)
        _reference_depth(arena_map.top, arena_map.ceiling, 0.5, ex, ey, ez, st[0, sim.S_YAW], st[0, sim.S_PITCH],
                         math.radians(cfg.depth_vfov_deg), math.radians(cfg.view_fov_deg), cfg.depth_range, ref)
        got_d.append(core.depth[0].ravel() * cfg.depth_range)
        ref_d.append(ref.ravel())
        lz = st[0, sim.S_Z] + sim.STEP_LIFT_LIDAR
        ref_lidar = np.empty(sp.LIDAR_RAYS)
        for i in range(sp.LIDAR_RAYS):
            ang = st[0, sim.S_YAW] + 2.0 * math.pi * i / sp.LIDAR_RAYS
            s = _march(arena_map.top, arena_map.ceiling, 0.5, x, y, lz, math.cos(ang), math.sin(ang), 0.0,
                       cfg.lidar_range)
            ref_lidar[i] = cfg.lidar_range if s < 0 else s
        got_l.append(core.lidar[0, :, 0] * cfg.lidar_range)
        ref_l.append(ref_lidar)
    assert indoor >= 4  # the sample holds views from inside
    got, ref = np.concatenate(got_d), np.concatenate(ref_d)
    close = np.abs(got - ref) <= 0.02 * ref + STEP_M
    assert close.mean() >= 0.95
    assert np.all(got <= ref * 1.02 + 2 * STEP_M)  # never through a wall or a roof
    got, ref = np.concatenate(got_l), np.concatenate(ref_l)
    assert np.mean(np.abs(got - ref) <= 0.5) >= 0.95
    assert np.all(got <= ref + 0.05)


@pytest.mark.parametrize("size", [(1000.0, 400.0), (200.0, 160.0)], ids=["default", "quickstart"])
def test_every_house_with_rooms_is_entered_through_its_door_and_every_room_by_the_navmesh(settled, size):
    """The body fits through every door, and so does the navmesh (which keeps more clearance): a room it
    could not enter would be no cover to the BTs and no place for the search to look."""
    arena_map, plan = settled if size == (1000.0, 400.0) else plan_settled_map(*size, seed=0)
    main = reachable(arena_map)
    houses = [h for s in plan.settlements for h in s.houses_with_rooms]
    assert len(houses) >= (16 if size == (1000.0, 400.0) else 12)
    for cx, cy, hl, hw, yaw, door, (x, y) in houses:  # (x, y): 2 m in through the door
        assert main[int(y / 0.5), int(x / 0.5)], (cx, cy)
        assert arena_map.ceiling[0, int(y / 0.5), int(x / 0.5)] < np.inf  # under the roof
    mesh = Navmesh.for_map(arena_map)
    spots = sim.indoor_spots(arena_map.roofs, arena_map.blocked, ~main, arena_map.cell_size)
    rooms, goals = sim.search_rooms(arena_map.roofs, spots, (0.0, 0.0, *size))
    assert len(rooms) >= len(houses)  # a partition makes two rooms of a house
    unreached = [tuple(r[:2].round(1)) for r, (x, y) in zip(rooms, goals) if not mesh.on_main_piece(x, y)]
    assert not unreached


def test_the_search_never_heads_for_a_room_or_a_cell_the_navmesh_cannot_reach():
    """A room without a door: the search leaves it out, and every goal it gives leads somewhere."""
    sealed = [row for row in HOUSE if row[2] != 16.15] + [box("building", 30.0, 16.15, 6.0, 0.15, 3.0)]
    m = ArenaMap.from_arrays(60.0, 40.0, 0.5, np.zeros((80, 120), np.float32), np.array(sealed, np.float32),
                             roofs=np.array(ROOF, np.float32))
    env = parallel_env(arena_map=m, spawn_area="map", nsrl={"search_cell_m": 2.0})  # cells inside the room too
    env.reset(seed=0, options={"spawn": [(5.0, 5.0, 0.0), (50.0, 35.0, 0.0)]})
    core = env.core
    assert len(core._search_rooms) == 0
    inside = (np.abs(core._search_centres[..., 0] - 30.0) < 5.5) & (np.abs(core._search_centres[..., 1] - 20.0) < 3.5)
    assert inside.any() and not core._search_walkable[inside].any()
    for _ in range(core._search_walkable.sum() + 1):
        goal = core._search_goal(0)
        assert core.navmesh.find_path((5.0, 5.0), goal) is not None, goal
        i, j = np.argwhere(np.all(core._search_centres == goal, axis=-1))[0]
        core._search_visits[0, i, j] += 1


def test_a_map_with_roofs_saves_as_version_2_and_one_without_as_version_1(tmp_path):
    with_roof, without = house_map(), house_map(roofs=np.zeros((0, 7)))
    with_roof.save(tmp_path / "a.npz")
    without.save(tmp_path / "b.npz")
    with np.load(tmp_path / "a.npz") as f:
        assert int(f["format_version"]) == 2 and f["roofs"].shape == (1, 7)
    with np.load(tmp_path / "b.npz") as f:
        assert int(f["format_version"]) == 1 and "roofs" not in f.files
    assert load_map(tmp_path / "a.npz").content_hash() == with_roof.content_hash() != without.content_hash()
    assert np.array_equal(load_map(tmp_path / "a.npz").ceiling, with_roof.ceiling)


@pytest.mark.parametrize("row, message", [
    ([30.0, 20.0, 6.0, 4.0, 0.0, 3.0, 2.7], "column 'top'.*expected a top above the roof's underside"),
    ([30.0, 20.0, -1.0, 4.0, 0.0, 2.7, 3.0], "column 'half_length'.*expected a half length > 0"),
    ([30.0, 90.0, 6.0, 4.0, 0.0, 2.7, 3.0], "column 'cy'.*inside the map"),
    ([30.0, 20.0, 6.0, 4.0, 0.0, 0.0, 3.0], "column 'bottom'.*above the ground"),
    ([30.0, 20.0, 6.0, 4.0, math.nan, 2.7, 3.0], "column 'yaw'.*finite"),
])
def test_a_bad_roof_row_is_refused_naming_the_column(row, message):
    with pytest.raises(MapFileError, match=message):
        house_map(roofs=[row])


def test_a_version_1_file_with_roofs_or_a_version_2_file_without_is_refused(tmp_path):
    m = house_map()
    fields = m._stored_fields()
    np.savez(tmp_path / "v1.npz", **{**fields, "format_version": np.asarray(1)})
    with pytest.raises(MapFileError, match="'roofs' is not part of the format; a version-1 map"):
        load_map(tmp_path / "v1.npz")
    np.savez(tmp_path / "v2.npz", **{k: v for k, v in fields.items() if k != "roofs"})
    with pytest.raises(MapFileError, match="'roofs' is missing"):
        load_map(tmp_path / "v2.npz")


def test_a_canopy_hides_from_above_but_not_at_eye_level():
    ground = np.zeros((80, 120), np.float32)
    trunk = [box("tree", 30.0, 20.0, 0.4, 0.4, 12.0)]
    crown = [[30.0, 20.0, 3.0, 3.0, 0.3, 5.0, 12.0]]
    m = ArenaMap.from_arrays(60.0, 40.0, 0.5, ground, np.array(trunk, np.float32), roofs=np.array(crown, np.float32))
    under = (31.5, 21.5, 1.0)  # beside the trunk, under the crown
    assert sight(m, (10.0, 21.5, 1.6), under)  # at eye level, under the canopy
    assert not sight(m, (31.5, 21.5, 40.0), under)  # from above
    assert not sight(m, (36.0, 21.5, 40.0), under)  # from a tower beside it
    from envs.map_stats import map_stats

    stats = map_stats(m)
    assert stats["canopy_area_m2"] > 20.0 and stats["interior_area_m2"] == 0.0


def test_bodies_inside_houses_never_end_a_step_in_a_wall_or_the_roof(settled):
    from envs.actions import random_legal_actions

    arena_map, plan = settled
    env = parallel_env(arena_map=arena_map, max_steps=10_000)
    env.reset(seed=1)
    core = env.core
    rng = np.random.default_rng(5)
    houses = [h for s in plan.settlements for h in s.houses_with_rooms][:6]
    parts = np.empty((3, 5))
    cs = arena_map.cell_size
    for cx, cy, hl, hw, yaw, door, (x, y) in houses:
        core.place(0, x, y, yaw=rng.uniform(-math.pi, math.pi))
        for _ in range(80):
            core.step(random_legal_actions(rng, core.masks))
            if core.terminated:
                break
            ix, iy = int(core.state[0, sim.S_X] / cs), int(core.state[0, sim.S_Y] / cs)
            assert not arena_map.blocked[iy, ix]
            sim.body_parts(core.state, 0, parts)
            assert parts[sim.PART_HEAD, 3] < arena_map.ceiling[0, iy, ix]  # the head stays under the roof


def _cover_for(arena_map, me, threat):
    """Agent 0's cover from agent 1, both spawned facing each other."""
    env = parallel_env(arena_map=arena_map, map_size=(60.0, 40.0), max_steps=50)
    toward = math.atan2(threat[1] - me[1], threat[0] - me[0])
    env.reset(seed=0, options={"spawn": [(*me, toward), (*threat, toward + math.pi)]})
    st = env.core.state
    assert st[0, sim.S_VISIBLE] > 0  # the threat is known: it is in sight
    return (st[0, sim.S_COVER_X], st[0, sim.S_COVER_Y]) if st[0, sim.S_COVER_FOUND] > 0 else None


def test_cover_from_a_threat_outside_is_found_under_the_roof_through_the_door():
    """A room hides from every side and from above: cover is looked for there too, among the spots a straight
    walk reaches (through the door, not through a wall or a window), and preferred."""
    m = house_map()
    me, threat = (30.0, 14.0), (45.0, 5.0)  # at the door, the threat off to the south-east
    cover = _cover_for(m, me, threat)
    assert cover is not None
    x, y = cover
    assert 24.0 < x < 36.0 and 16.0 < y < 24.0 and m.ceiling[0, int(y / 0.5), int(x / 0.5)] < 3.0  # indoors
    assert not sight(m, (*threat, 1.62), (x, y, sim.EYE_HEIGHT[sim.ST_CROUCH]))  # hidden there, crouched
    assert sight(m, (*me, 0.5), (x, y, 0.5))  # and walked to in a straight line
    assert _cover_for(house_map(roofs=np.zeros((0, 7))), me, threat) is None  # walls alone: nothing found


def test_a_hurt_bt_runs_into_the_house_and_takes_cover_there():
    from league.players import BTPlayer

    def final_position(arena_map):
        env = parallel_env(arena_map=arena_map, map_size=(60.0, 40.0), max_steps=200)
        obs, _ = env.reset(seed=0, options={"spawn": [(30.0, 14.0, -0.5), (45.0, 5.0, 2.5)]})
        bt = BTPlayer("bt_hard")
        bt.play_in(env.config)
        bt.reset(0)
        st, world = env.core.state, env.core.world
        for _ in range(40):
            st[0, sim.S_HEALTH], st[0, sim.S_LAST_HIT_TAKEN_T] = 30.0, world[sim.W_TIME]  # hit, and hurt
            obs, *_ = env.step({"player_0": bt.act(obs["player_0"]), "player_1": np.array(sp.NOOP_ACTION)})
            if not env.agents:  # (in the open it fights, and may win)
                break
        return st[0, sim.S_X], st[0, sim.S_Y], bt.active_branch

    x, y, branch = final_position(house_map())
    assert 24.0 < x < 36.0 and 16.5 < y < 23.5 and branch == "Take cover when hurt"
    x, y, branch = final_position(house_map(roofs=np.zeros((0, 7))))
    assert not (16.5 < y < 23.5)  # without a roof the house's walls are no room to hide in


def test_behind_a_window_bt_hard_rises_to_fire_and_ducks_out_of_sight_between_bursts():
    """A window's sill is cover a crouched body hides behind: bt_hard (a level that peeks) fights from it,
    standing to fire through the window and crouching out of the target's sight between bursts."""
    from league.players import BTPlayer

    harmless = {f"damage_{part}": 0.01 for part in ("head", "torso", "legs")}  # the target lives on
    env = parallel_env(arena_map=house_map(), map_size=(60.0, 40.0), max_steps=200, combatant=harmless)
    obs, _ = env.reset(seed=0, options={"spawn": [(34.8, 20.0, 0.0), (52.0, 20.0, math.pi)]})
    bt = BTPlayer("bt_hard")
    bt.play_in(env.config)
    bt.reset(0)
    st, fired, ducked_seen = env.core.state, 0, []
    for _ in range(40):
        obs, *_ = env.step({"player_0": bt.act(obs["player_0"]), "player_1": np.array(sp.NOOP_ACTION)})
        if st[0, sim.S_POSTURE] == sim.ST_CROUCH:
            ducked_seen.append(bool(st[1, sim.S_VISIBLE]))
        else:
            fired += int(env.core.n_shots[0])
    assert fired > 0 and ducked_seen and not any(ducked_seen)


def test_the_navmesh_search_enters_rooms_and_finds_a_silent_opponent_inside():
    """Walls hide a room from the cells round it, so the search counts a room as visited only once it is
    entered: an opponent standing still indoors is found, not passed by."""
    m = house_map()
    rooms, goals = sim.search_rooms(m.roofs, sim.indoor_spots(m.roofs, m.blocked, ~reachable(m), m.cell_size),
                                    (0.0, 0.0, 60.0, 40.0))
    assert rooms.shape == (1, 5) and np.allclose(rooms[0], [30.0, 20.0, 6.0, 4.0, 0.0])
    assert 24.0 < goals[0, 0] < 36.0 and 16.0 < goals[0, 1] < 24.0  # a spot under the roof
    env = parallel_env(arena_map=m, spawn_area="map", max_steps=900)
    env.reset(seed=0, options={"spawn": [(5.0, 5.0, 0.0), (26.0, 22.5, 0.0)]})  # the silent one indoors
    core = env.core
    search = np.array(sp.NOOP_ACTION)
    search[sp.HEAD_INDEX["path_type"]] = sp.PATH_NAVMESH_TARGET
    search[sp.HEAD_INDEX["move_type"]] = sp.MOVE_RUN
    search[sp.HEAD_INDEX["gun_yaw"]] = sp.GUN_YAW_DELTAS_DEG.index(20.0)  # looking round as it goes
    room_goal = False
    for _ in range(900):
        if core.state[0, sim.S_SEEN_T] > sim.NEVER / 2:
            break
        room_goal = room_goal or np.allclose(core._search_goal(0), goals[0])
        env.step({"player_0": search, "player_1": np.array(sp.NOOP_ACTION)})
    assert core.state[0, sim.S_SEEN_T] > sim.NEVER / 2  # found
    assert room_goal  # by heading for the room
    env.reset(seed=0, options={"spawn": [(5.0, 5.0, 0.0), (26.0, 22.5, 0.0)]})
    assert core._search_room_visits.sum() == 0  # a new match: no room visited yet
