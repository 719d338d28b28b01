"""Spawns: both agents in the chosen region, 30-150 m apart, out of each other's sight."""

import math

import numpy as np
import pytest

from envs import parallel_env
from envs.arena_map import spawn_regions
from envs import sim
from envs import spaces as sp


@pytest.fixture(scope="module")
def default_env():
    return parallel_env(max_steps=100)


@pytest.mark.parametrize("region", range(8))
def test_spawn_pairs_never_see_each_other_at_reset(default_env, region):
    env = default_env
    x0, y0, x1, y1 = spawn_regions(1000.0, 400.0)[region]
    for seed in range(25):
        obs, infos = env.reset(seed=seed, options={"region": region})
        (ax, ay, _), (bx, by, _) = env.core.positions()
        assert x0 <= ax <= x1 and y0 <= ay <= y1 and x0 <= bx <= x1 and y0 <= by <= y1
        assert 30.0 <= math.hypot(bx - ax, by - ay) <= 150.0
        # not merely out of view: no line of sight between any eye and any body part
        assert env.core._mutually_hidden(ax, ay, bx, by)
        st = env.core.state
        for a in range(2):
            b = 1 - a
            parts = np.empty((3, 5))
            sim.body_parts(st, b, parts)
            ex, ey, ez = sim.eye_position(st, a)
            for k in range(3):
                assert not sim.line_of_sight(env.arena_map.top, env.arena_map.ceiling, 0.5, ex, ey, ez, parts[k, 0], parts[k, 1],
                                             0.5 * (parts[k, 2] + parts[k, 3]))
        assert all(o["opponent"][0] == 0.0 for o in obs.values())


def test_random_regions_cover_all_eight(default_env):
    seen = {default_env.reset(seed=s)[1]["player_0"]["region"] for s in range(60)}
    assert seen == set(range(8))


def test_a_region_without_cover_says_so():
    from conftest import flat_map
    env = parallel_env(arena_map=flat_map(width=400.0, height=200.0))
    with pytest.raises(RuntimeError, match="no spawn pair .* region 3"):
        env.reset(seed=0, options={"region": 3})


def test_spawn_area_map_spawns_anywhere_on_the_map():
    env = parallel_env(spawn_area="map", max_steps=10)
    xs = []
    for seed in range(40):
        env.reset(seed=seed)
        (ax, ay, _), (bx, by, _) = env.core.positions()
        assert 30.0 <= math.hypot(bx - ax, by - ay) <= 150.0
        assert env.core._mutually_hidden(ax, ay, bx, by)
        xs += [ax, bx]
    # both halves and the far ends of the map get spawns
    assert min(xs) < 250 and max(xs) > 750


def surface_points(part, eye):
    """The handful of surface points of a body part (cx, cy, z0, z1, r) that visibility traces to, seen
    from the eye: near face and both silhouette edges at mid height, near rim of top and bottom."""
    cx, cy, z0, z1, r = part
    u = np.array([eye[0] - cx, eye[1] - cy])
    u = u / np.linalg.norm(u) if np.linalg.norm(u) > 1e-6 else np.array([1.0, 0.0])
    v = np.array([-u[1], u[0]])
    c, zm = np.array([cx, cy]), 0.5 * (z0 + z1)
    return [(*(c + r * u), zm), (*(c + r * v), zm), (*(c - r * v), zm), (*(c + r * u), z1), (*(c + r * u), z0 + 0.05)]


def exposed_points(env, a):
    """Surface points of b's body in line of sight from a's eye."""
    st = env.core.state
    parts = np.empty((3, 5))
    sim.body_parts(st, 1 - a, parts)
    eye = sim.eye_position(st, a)
    return [(k, p) for k in range(3) for p in surface_points(parts[k], eye)
            if sim.line_of_sight(env.arena_map.top, env.arena_map.ceiling, env.arena_map.cell_size, *eye, *p)]


def test_no_surface_point_of_either_body_is_in_sight_at_spawn_over_2000_resets():
    env = parallel_env(map_size=(200.0, 160.0), max_steps=10)
    for seed in range(2000):
        env.reset(seed=seed, options={"region": seed % 8})
        for a in range(2):
            assert not exposed_points(env, a), f"seed {seed}: agent {1 - a} exposed to agent {a}"


def test_visible_means_some_surface_point_is_in_sight():
    from envs.actions import random_legal_actions
    env = parallel_env(map_size=(200.0, 160.0), max_steps=200)
    rng = np.random.default_rng(0)
    checked = 0
    for seed in range(6):
        obs, _ = env.reset(seed=seed, options={"spawn_distance": (10.0, 40.0)})
        while env.agents:
            masks = np.stack([obs[a]["head_masks"] for a in env.agents])
            acts = random_legal_actions(rng, masks)
            acts[:, sp.H_FIRE] = 0  # no fire: long matches
            obs, *_ = env.step({a: acts[i] for i, a in enumerate(env.agents)})
            st = env.core.state
            for a in range(2):
                dx, dy = st[1 - a, sim.S_X] - st[a, sim.S_X], st[1 - a, sim.S_Y] - st[a, sim.S_Y]
                ang = abs((math.atan2(dy, dx) - st[a, sim.S_YAW] + math.pi) % (2 * math.pi) - math.pi)
                if ang > math.radians(env.config.view_fov_deg) / 2 and math.hypot(dx, dy) >= 1.0:
                    continue
                exposed = {k for k, _ in exposed_points(env, a)}
                for k in range(3):
                    assert (st[a, sim.S_PART_VIS0 + k] > 0) == (k in exposed)
                checked += 1
    assert checked > 200
