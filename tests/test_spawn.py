"""Spawns: both agents in the chosen region, 30-150 m apart, out of each other's sight."""

import math

import numpy as np
import pytest

from envs import parallel_env
from envs.arena_map import spawn_regions
from envs import sim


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
                assert not sim.line_of_sight(env.arena_map.top, 0.5, ex, ey, ez, parts[k, 0], parts[k, 1],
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
