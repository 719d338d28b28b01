"""The navmesh: paths stay walkable, are near-shortest, and the policy can ride them."""

import math

import numpy as np
import pytest
import shapely
from numba import njit
from shapely.geometry import LineString

from envs import parallel_env
from envs import sim
from envs import spaces as sp
from envs.arena_map import AGENT_RADIUS, generate_map
from envs.navmesh import NAVMESH_CLEARANCE, Navmesh, path_length

from conftest import box, flat_map, scenario
from test_physics import act, step


@pytest.fixture(scope="module")
def default_map():
    return generate_map()


@pytest.fixture(scope="module")
def mesh(default_map):
    return Navmesh.for_map(default_map)


def on_mesh_points(mesh, arena_map, n, seed):
    rng = np.random.default_rng(seed)
    points = []
    while len(points) < n:
        x, y = rng.uniform(0, arena_map.width), rng.uniform(0, arena_map.height)
        t, sx, sy = mesh.locate(x, y)
        if t >= 0 and (sx, sy) == (x, y):
            points.append((x, y))
    return np.array(points)


@njit(cache=True)
def _grid_distances(free, cs, sx, sy):
    """Dijkstra over the free cells, 16-connected (knight moves too, so a
    grid path is at most ~3% longer than the true shortest path)."""
    ny, nx = free.shape
    dist = np.full((ny, nx), np.inf)
    moves = [(1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1),
             (2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1)]
    heap_d = np.empty(ny * nx * 8)
    heap_i = np.empty(ny * nx * 8, np.int64)
    size = 0
    dist[sy, sx] = 0.0
    heap_d[0], heap_i[0] = 0.0, sy * nx + sx
    size = 1
    while size > 0:
        d, node = heap_d[0], heap_i[0]
        size -= 1
        heap_d[0], heap_i[0] = heap_d[size], heap_i[size]
        i = 0
        while True:
            l, r, m = 2 * i + 1, 2 * i + 2, i
            if l < size and heap_d[l] < heap_d[m]:
                m = l
            if r < size and heap_d[r] < heap_d[m]:
                m = r
            if m == i:
                break
            heap_d[m], heap_d[i] = heap_d[i], heap_d[m]
            heap_i[m], heap_i[i] = heap_i[i], heap_i[m]
            i = m
        y, x = node // nx, node % nx
        if d > dist[y, x]:
            continue
        for mx, my in moves:
            x2, y2 = x + mx, y + my
            if x2 < 0 or y2 < 0 or x2 >= nx or y2 >= ny or not free[y2, x2]:
                continue
            if abs(mx) + abs(my) == 3:  # a knight move must not cut a corner
                if not free[y + (my // 2 if abs(my) == 2 else 0), x + (mx // 2 if abs(mx) == 2 else 0)]:
                    continue
                if not free[y + (my if abs(my) == 1 else my // 2), x + (mx if abs(mx) == 1 else mx // 2)]:
                    continue
            elif abs(mx) + abs(my) == 2 and not (free[y, x2] and free[y2, x]):
                continue
            nd = d + cs * math.sqrt(mx * mx + my * my)
            if nd < dist[y2, x2]:
                dist[y2, x2] = nd
                heap_d[size], heap_i[size] = nd, y2 * nx + x2
                size += 1
                j = size - 1
                while j > 0:
                    p = (j - 1) >> 1
                    if heap_d[p] <= heap_d[j]:
                        break
                    heap_d[p], heap_d[j] = heap_d[j], heap_d[p]
                    heap_i[p], heap_i[j] = heap_i[j], heap_i[p]
                    j = p
    return dist


def test_paths_stay_walkable_start_and_end_at_the_query_points(mesh, default_map):
    obstacles_grown = shapely.union_all([p.buffer(AGENT_RADIUS) for p in default_map.obstacle_footprints()])
    points = on_mesh_points(mesh, default_map, 600, seed=1)
    for start, goal in zip(points[0::2], points[1::2]):
        path = mesh.find_path(start, goal)
        assert path is not None, (start, goal)
        assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
        line = LineString(path)
        assert not line.intersects(obstacles_grown), (start, goal)
        assert all(0 < x < default_map.width and 0 < y < default_map.height for x, y in path)


def test_paths_are_within_5_percent_of_a_fine_grid_search(mesh, default_map):
    free = mesh.triangle_grid >= 0
    cs = mesh.cell_size
    sources = on_mesh_points(mesh, default_map, 4, seed=2)
    goals = on_mesh_points(mesh, default_map, 40, seed=3)
    ratios = []
    for sx, sy in sources:
        ix, iy = int(sx / cs), int(sy / cs)
        dist = _grid_distances(free, cs, ix, iy)
        for gx, gy in goals:
            grid = dist[int(gy / cs), int(gx / cs)]
            if not np.isfinite(grid) or grid < 20.0:
                continue
            path = mesh.find_path(((ix + 0.5) * cs, (iy + 0.5) * cs),
                                  ((int(gx / cs) + 0.5) * cs, (int(gy / cs) + 0.5) * cs))
            ratios.append(path_length(path) / grid)
    assert len(ratios) >= 100
    assert max(ratios) <= 1.05, sorted(ratios)[-5:]


def test_unreachable_goal_gives_none():
    walled_in = [box("wall", 80, 40, 0.3, 12, 3), box("wall", 70, 52, 10.3, 0.3, 3), box("wall", 70, 28, 10.3, 0.3, 3),
                 box("wall", 60, 40, 0.3, 12, 3)]
    mesh = Navmesh.build(flat_map(walled_in))
    assert mesh.find_path((20.0, 40.0), (70.0, 40.0)) is None
    assert mesh.find_path((20.0, 40.0), (-50.0, 40.0)) is None


def test_mesh_is_cached_on_disk_per_map(tmp_path, monkeypatch):
    monkeypatch.setenv("ARENA_CACHE_DIR", str(tmp_path))
    m = flat_map([box("crate", 50, 40, 1, 1, 1.5)])
    first = Navmesh.for_map(m)
    files = list((tmp_path / "navmesh").glob("*.npz"))
    assert len(files) == 1
    again = Navmesh.for_map(m)
    assert np.array_equal(first.triangles, again.triangles)
    files[0].write_bytes(b"not a mesh")
    rebuilt = Navmesh.for_map(m)  # a broken cache file is rebuilt, not trusted
    assert np.array_equal(first.triangles, rebuilt.triangles)


def free_point_near(env, x, y):
    _, sx, sy = env.core.navmesh.locate(x, y)
    return sx, sy


def test_an_agent_ordered_to_navmesh_to_a_far_target_arrives():
    env = parallel_env(max_steps=3000, nsrl={"navmesh_true_target": True, "navmesh_time_limit_s": 120.0})
    m = env.arena_map
    start, goal = (free_point_near(env, x, y) for x, y in ((60.0, 40.0), (230.0, 170.0)))
    env.reset(seed=0, options={"spawn": [start, goal]})
    goal = env.core.state[1, [sim.S_X, sim.S_Y]].copy()
    start_distance = float(np.hypot(*(goal - env.core.state[0, [sim.S_X, sim.S_Y]])))
    mask_offset = sp.HEAD_OFFSETS[sp.H_PATH_TYPE]
    obs, *_ = step(env, act(path_type=sp.PATH_NAVMESH_TARGET, move_type=sp.MOVE_SPRINT), act())
    assert env.core.state[0, sim.S_NAV_RUNNING] == 1.0
    travelled = 0.0
    for _ in range(1500):
        path_mask = obs["player_0"]["head_masks"][mask_offset:mask_offset + 4]
        running = env.core.state[0, sim.S_NAV_RUNNING] > 0
        if not running:
            break
        assert path_mask.tolist() == [0, 0, 1, 0]  # only "keep" while a path runs
        assert obs["player_0"]["basic"][sp.BASIC.offset("navmesh")] == 1.0
        before = env.core.state[0, [sim.S_X, sim.S_Y]].copy()
        obs, *_ = step(env, act(path_type=sp.PATH_NAVMESH_KEEP, move_type=sp.MOVE_SPRINT), act())
        x, y = env.core.state[0, [sim.S_X, sim.S_Y]]
        travelled += float(np.hypot(x - before[0], y - before[1]))
        ix, iy = m.cell_of(x, y)
        assert not m.blocked[iy, ix]
    end = env.core.state[0, [sim.S_X, sim.S_Y]]
    # it stops where it was sent (the opponent stands there: bodies keep BODY_SEPARATION apart), or earlier
    # when the enemy comes into sight
    arrived = np.hypot(*(end - goal)) < sim.BODY_SEPARATION + 0.5
    assert arrived or env.core.state[0, sim.S_VISIBLE] == 1.0
    assert travelled > 0.5 * start_distance


def test_navmesh_requests_are_honoured_only_on_time_slices():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 10, 3)]), nsrl={"navmesh_true_target": True})
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 60.0, 40.0)
    step(env)  # step 1 is not a slice (slices every 10 decisions)
    mask = sp.split_masks(env.core.masks[0])["path_type"]
    assert mask.tolist() == [True, False, False, False]
    step(env, act(path_type=sp.PATH_NAVMESH_TARGET))
    assert env.core.state[0, sim.S_NAV_RUNNING] == 0.0
    for _ in range(8):
        step(env)
    assert sp.split_masks(env.core.masks[0])["path_type"][sp.PATH_NAVMESH_TARGET]
    step(env, act(path_type=sp.PATH_NAVMESH_TARGET))
    assert env.core.state[0, sim.S_NAV_RUNNING] == 1.0


def test_with_the_navmesh_off_its_values_are_masked():
    env = parallel_env(map_size=(200.0, 160.0), max_steps=50, nsrl={"navmesh": False})
    obs, _ = env.reset(seed=0)
    for o in obs.values():
        assert sp.split_masks(o["head_masks"])["path_type"].tolist() == [True, False, False, False]
    assert env.core.navmesh is None


def test_mesh_keeps_its_clearance_from_every_obstacle(mesh, default_map):
    grown = shapely.union_all([p.buffer(NAVMESH_CLEARANCE - 0.05) for p in default_map.obstacle_footprints()])
    assert mesh.walkable_polygon().intersection(grown).area < 1e-6


def test_a_path_that_makes_no_progress_ends_after_a_second():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 10, 3)]))
    env.core.place(0, 48.5, 40.0)  # just short of the wall
    env.core.place(1, 10.0, 10.0)
    st = env.core.state
    # a path straight through the wall, as a broken mesh might give
    env.core.nav_path[0, :2] = [(48.5, 40.0), (55.0, 40.0)]
    st[0, sim.S_NAV_N], st[0, sim.S_NAV_I], st[0, sim.S_NAV_RUNNING] = 2, 1, 1.0
    st[0, sim.S_NAV_T0] = env.core.world[sim.W_TIME]
    for i in range(30):
        step(env, act(path_type=sp.PATH_NAVMESH_KEEP))
        if st[0, sim.S_NAV_RUNNING] == 0:
            break
    assert st[0, sim.S_NAV_RUNNING] == 0 and i <= 3 + sim.NAV_STALL_STEPS


def test_an_agent_outside_nsrl_agents_cannot_start_a_path_by_sending_the_masked_value():
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 10, 3)]), nsrl={"navmesh_true_target": True})
    env.reset(seed=0, options={"spawn": [(40.0, 40.0), (60.0, 40.0)], "nsrl_agents": ["player_0"]})
    for _ in range(10):  # to the next time slice
        step(env)
    masks = sp.split_masks(env.core.masks[1])["path_type"]
    assert masks.tolist() == [True, False, False, False]
    step(env, act(), act(path_type=sp.PATH_NAVMESH_TARGET))
    assert env.core.state[1, sim.S_NAV_RUNNING] == 0.0
    # the agent the rules apply to may
    for _ in range(9):
        step(env)
    step(env, act(path_type=sp.PATH_NAVMESH_TARGET), act(path_type=sp.PATH_NAVMESH_TARGET))
    assert env.core.state[0, sim.S_NAV_RUNNING] == 1.0 and env.core.state[1, sim.S_NAV_RUNNING] == 0.0


def _segment_cells_blocked(arena_map, a, b, step=0.01):
    """The blocked cells a straight segment passes through, by a 1 cm march."""
    n = max(int(np.hypot(*(b - a)) / step), 1) + 1
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    ix = np.floor(pts[:, 0] / arena_map.cell_size).astype(int)
    iy = np.floor(pts[:, 1] / arena_map.cell_size).astype(int)
    return arena_map.blocked[iy, ix]


def test_no_segment_of_a_path_touches_a_cell_the_agent_may_not_enter(mesh, default_map):
    rng = np.random.default_rng(5)
    points = on_mesh_points(mesh, default_map, 300, seed=11)
    bad, found = [], 0
    for i in range(150):
        path = mesh.find_path(points[2 * i], points[2 * i + 1])
        if path is None:
            continue
        found += 1
        for a, b in zip(path[:-1], path[1:]):
            if _segment_cells_blocked(default_map, a, b).any():
                bad.append((i, a.tolist(), b.tolist()))
                break
    assert found > 100
    assert not bad, f"{len(bad)} of {found} paths cross blocked cells, e.g. {bad[:3]}"
