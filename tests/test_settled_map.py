"""The settled map (terrain "settled"): reproducible from its seed, its knobs do what they say, its
figures stay in their stated ranges, every yard, bank and region can be reached, and matches play on it.
Rooms under roofs are tested in tests/test_interiors.py."""

import math
import re

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from envs import parallel_env
from envs.__main__ import main as envs_main
from envs.arena_map import MAX_SLOPE_DEG, ArenaMap, _steep, load_map
from envs.config import ArenaConfig
from envs.map_stats import map_stats, reachable
from envs.settled import (FORD_HALF_WIDTH_M, RAVINE_HALF_WIDTH_M, generate_settled_map, plan_settled_map)

from conftest import box, flat_map

KIND_BUILDING, KIND_TREE = 1, 7


@pytest.fixture(scope="module")
def default_settled():
    return plan_settled_map(seed=0)


def _reachable_at(arena_map, main, x, y) -> bool:
    cs = arena_map.cell_size
    return bool(main[int(y / cs), int(x / cs)])


def test_the_same_seed_gives_the_same_map_bit_for_bit_and_another_seed_another():
    a = generate_settled_map(500.0, 250.0, seed=3)
    b = generate_settled_map(500.0, 250.0, seed=3)
    c = generate_settled_map(500.0, 250.0, seed=4)
    assert np.array_equal(a.ground, b.ground) and np.array_equal(a.obstacles, b.obstacles)
    assert a.content_hash() == b.content_hash() != c.content_hash()


def test_the_default_settled_maps_figures_are_in_their_stated_ranges(default_settled):
    # the ranges the README states for the default settled map
    s = map_stats(default_settled[0])
    assert 30.0 <= s["relief_m"] <= 90.0  # ridges of 30-60 m over a ravine 6 m deep
    assert s["steepest_walkable_deg"] <= MAX_SLOPE_DEG + 1e-6
    assert 0.01 <= s["steep_share"] <= 0.15  # some ground too steep to climb, most not
    assert 0.5 <= s["cover_within_10m_share"] <= 0.85  # cover, and open fields between
    assert s["buildings"] >= 40 and s["walls"] >= 20
    assert s["buildings_with_rooms"] >= 16 and s["interior_area_m2"] >= 1000.0
    assert s["unreachable_share"] < 0.01
    for r in s["regions"]:  # every region a mix: buildings, rooms, cover and open ground, reachable
        assert r["buildings"] >= 3 and r["interior_area_m2"] > 50.0, r
        assert 0.35 <= r["cover_within_10m_share"] <= 0.9, r
        assert r["unreachable_share"] < 0.03, r


def test_a_small_settled_maps_regions_get_hamlets_with_rooms():
    # quickstart's arena: regions 50 x 80 m, too small for a village's cross streets, get hamlets; map_seed 0
    # (the README's figures) has rooms in all eight
    for seed in range(3):
        arena_map, plan = plan_settled_map(200.0, 160.0, seed=seed)
        assert all(s.hamlet for s in plan.settlements) and not plan.roads
        s = map_stats(arena_map)
        assert s["buildings_with_rooms"] >= 12 and s["unreachable_share"] < 0.01, (seed, s)
        rooms = [r["interior_area_m2"] > 0.0 for r in s["regions"]]
        assert sum(rooms) >= (8 if seed == 0 else 7), (seed, rooms)  # a hamlet's lots may all be refused
    assert not any(s.hamlet for s in plan_settled_map(500.0, 250.0, seed=0)[1].settlements)


def test_the_knobs_change_what_they_name():
    base = map_stats(generate_settled_map(500.0, 250.0, seed=1))
    none = generate_settled_map(500.0, 250.0, seed=1, settlements=0.0)
    assert base["buildings"] > 0 and map_stats(none)["buildings"] == 0
    woods = [int((generate_settled_map(500.0, 250.0, seed=1, woods=w).obstacles[:, 0] == KIND_TREE).sum())
             for w in (0.0, 1.0, 2.0)]
    assert woods[0] == 0 < woods[1] < woods[2]
    flat = map_stats(generate_settled_map(500.0, 250.0, seed=1, relief=0.0))["relief_m"]
    hilly = map_stats(generate_settled_map(500.0, 250.0, seed=1, relief=2.0))["relief_m"]
    assert flat < base["relief_m"] < hilly


@pytest.mark.parametrize("knob, value", [("settlements", -1.0), ("woods", 5.0), ("relief", "steep"),
                                         ("relief", math.nan), ("woods", True)])
def test_a_knob_out_of_range_is_an_error_naming_it(knob, value):
    with pytest.raises(ValueError, match=knob):
        generate_settled_map(500.0, 250.0, seed=0, **{knob: value})


def test_the_knobs_are_config_keys_for_the_settled_terrain_only():
    ArenaConfig(terrain="settled", relief=2.0).validate()
    with pytest.raises(ValueError, match="relief"):
        ArenaConfig(terrain="settled", relief=9.0).validate()
    with pytest.raises(ValueError, match="settlements.*settled"):
        ArenaConfig(terrain="generated", settlements=2.0).validate()
    with pytest.raises(ValueError, match="terrain"):
        ArenaConfig(terrain="city").validate()


def test_every_compound_has_a_gate_its_yard_is_reached_through(default_settled):
    arena_map, plan = default_settled
    main = reachable(arena_map)
    compounds = [c for s in plan.settlements for c in s.compounds]
    assert len(compounds) >= 6
    for cx, cy, hl, hw, yaw, (gx, gy) in compounds:
        inward = np.array([cx - gx, cy - gy]) / math.hypot(cx - gx, cy - gy)
        inside = np.array([gx, gy]) + 1.5 * inward  # just inside the gate
        assert _reachable_at(arena_map, main, *inside), (cx, cy)


def test_the_ravine_is_crossed_at_its_bridges_and_fords_and_nowhere_else(default_settled):
    arena_map, plan = default_settled
    main = reachable(arena_map)
    crossings = plan.bridges + plan.fords
    assert len(plan.bridges) >= 4 and len(plan.fords) >= 4
    cs = arena_map.cell_size
    for x, y in plan.ravine:
        near = min(abs(x - c) for c in crossings)
        if near > 15.0 and 5.0 < x < arena_map.width - 5.0:
            assert arena_map.blocked[int(y / cs), int(x / cs)], f"the ravine's bed at x={x:.0f} m is walkable"
    for c in crossings:
        y = float(np.interp(c, plan.ravine[:, 0], plan.ravine[:, 1]))
        assert _reachable_at(arena_map, main, c, y), f"crossing at x={c:.0f} m"
        for side in (-1.0, 1.0):  # both banks, beyond the ravine and a ford's slopes: the main piece holds both
            by = y + side * (RAVINE_HALF_WIDTH_M + FORD_HALF_WIDTH_M + 20.0)
            window = main[int((by - 6.0) / cs):int((by + 6.0) / cs), int((c - 6.0) / cs):int((c + 6.0) / cs)]
            assert window.any(), f"the bank {'north' if side > 0 else 'south'} of the crossing at x={c:.0f} m"


def test_roads_keep_to_walkable_grades_and_no_obstacle_stands_on_them(default_settled):
    arena_map, plan = default_settled
    assert len(plan.roads) >= len(plan.settlements) - 1
    cs = arena_map.cell_size
    steep = _steep(arena_map.ground, cs)
    for line in plan.roads:
        inside = np.zeros(len(line), bool)
        for s in plan.settlements:
            inside |= np.hypot(line[:, 0] - s.x, line[:, 1] - s.y) <= s.radius
        iy, ix = (line[~inside, 1] / cs).astype(int), (line[~inside, 0] / cs).astype(int)
        assert (arena_map.kind[iy, ix] == 0).all()
        assert steep[iy, ix].mean() < 0.01


def test_spawns_never_land_in_a_pocket_cut_off_from_the_rest():
    # a walled square with no way in: its inside is walkable but cannot be reached
    walls = [box("wall", 50, 30, 10, 0.3, 3), box("wall", 50, 50, 10, 0.3, 3),
             box("wall", 40, 40, 10.3, 0.3, 3, yaw=math.pi / 2), box("wall", 60, 40, 10.3, 0.3, 3, yaw=math.pi / 2)]
    arena_map = flat_map(walls, width=100.0, height=80.0)
    main = reachable(arena_map)
    assert not arena_map.blocked[int(40 / 0.5), int(50 / 0.5)] and not main[int(40 / 0.5), int(50 / 0.5)]
    env = parallel_env(arena_map=arena_map, spawn_area="map", spawn_distance=(5.0, 60.0))
    for seed in range(300):
        env.reset(seed=seed)
        for x, y, _ in env.core.positions():
            assert not (41.0 < x < 59.0 and 31.0 < y < 49.0), (seed, x, y)


def test_matches_play_on_the_settled_map_and_the_api_holds():
    env = parallel_env(terrain="settled", max_steps=120)
    parallel_api_test(env, num_cycles=120)
    main = reachable(env.core.map)
    for region in range(8):
        env.reset(seed=region, options={"region": region})
        for x, y, _ in env.core.positions():
            assert _reachable_at(env.core.map, main, x, y)


def test_a_saved_settled_map_loads_as_the_same_map(tmp_path):
    arena_map = generate_settled_map(500.0, 250.0, seed=2)
    arena_map.save(tmp_path / "settled.npz")
    again = load_map(tmp_path / "settled.npz")
    assert isinstance(again, ArenaMap) and again.content_hash() == arena_map.content_hash()


def test_python_m_envs_stats_prints_the_figures_and_draws_the_map(tmp_path, capsys):
    picture = tmp_path / "map.png"
    envs_main(["--stats", "--terrain", "settled", "--map-size", "500", "250", "--map-picture", str(picture)])
    out = capsys.readouterr().out
    assert "relief" in out and "within 10 m of cover" in out and "cut off" in out
    assert len(re.findall(r"^\s+\d\s+[\d.]+ m ", out, flags=re.M)) == 8  # a row per region
    import imageio.v3 as iio

    image = iio.imread(picture)
    assert image.ndim == 3 and image.shape[1] > 1000


def test_the_bt_levels_find_and_fight_each_other_on_the_settled_map():
    from league.match import play_matches
    from league.players import make_player_factory

    results = play_matches(make_player_factory("bt_medium"), make_player_factory("bt_easy"), seeds=[0, 1, 2, 3],
                           regions=[1, 3, 4, 6], terrain="settled", max_steps=1200)
    decided = [m for m in results.outcomes if m.outcome != 0]
    assert len(decided) >= 3, results.outcomes
