"""Every kind of bad input is a ValueError naming what was wrong, and changes nothing."""

import numpy as np
import pytest

from envs import make_config, parallel_env
from envs import spaces as sp

from conftest import SMALL

GOOD = sp.NOOP_ACTION


def snapshot(env):
    c = env.core
    return [a.copy() for a in (c.state, c.world, c.basic, c.opponent, c.env, c.depth, c.lidar, c.masks, c.track,
                               c.prev_action)] + [list(env.agents)]


def with_head(head: str, value):
    a = GOOD.tolist()
    a[sp.HEAD_INDEX[head]] = value
    return np.array(a)


BAD_ACTIONS = {
    "missing agent": ({"player_0": GOOD}, "no action for agent.*player_1"),
    "unknown agent": ({"player_0": GOOD, "player_1": GOOD, "player_9": GOOD}, "unknown agent.*player_9"),
    "head missing": ({"player_0": GOOD[:8], "player_1": GOOD}, r"player_0: action has shape \(8,\), expected \(9,\)"),
    "2-d action": ({"player_0": GOOD[None], "player_1": GOOD}, "player_0: action has shape"),
    "value out of range": ({"player_0": GOOD, "player_1": with_head("motion", 17)},
                           r"player_1: head 'motion' is 17, expected an integer in \[0, 16\]"),
    "negative value": ({"player_0": with_head("fire", -1), "player_1": GOOD}, r"head 'fire' is -1.*\[0, 1\]"),
    "NaN": ({"player_0": with_head("gun_yaw", float("nan")), "player_1": GOOD},
            r"head 'gun_yaw' is nan, expected an integer in \[0, 12\]"),
    "fractional": ({"player_0": with_head("posture", 1.5), "player_1": GOOD}, "head 'posture' is 1.5"),
    "strings": ({"player_0": np.array(["a"] * 9), "player_1": GOOD}, "dtype <U1, expected integers"),
    "not a dict": ([GOOD, GOOD], "actions must be a dict"),
}


@pytest.mark.parametrize("actions,message", BAD_ACTIONS.values(), ids=BAD_ACTIONS.keys())
def test_bad_action_raises_value_error_and_leaves_the_state_as_it_was(actions, message):
    env = parallel_env(**SMALL)
    twin = parallel_env(**SMALL)
    env.reset(seed=3)
    twin.reset(seed=3)
    for e in (env, twin):
        e.step({"player_0": GOOD, "player_1": GOOD})
    before = snapshot(env)
    with pytest.raises(ValueError, match=message):
        env.step(actions)
    after = snapshot(env)
    assert all(np.array_equal(x, y) for x, y in zip(before, after))
    # and the episode goes on exactly as if nothing had happened
    a, _, _, _, _ = env.step({"player_0": GOOD, "player_1": GOOD})
    b, _, _, _, _ = twin.step({"player_0": GOOD, "player_1": GOOD})
    assert all(np.array_equal(a[k]["depth"], b[k]["depth"]) and np.array_equal(a[k]["basic"], b[k]["basic"])
               for k in a)


def test_step_after_the_episode_ended_says_to_reset():
    env = parallel_env(map_size=(200.0, 160.0), max_steps=1)
    env.reset(seed=0)
    env.step({"player_0": GOOD, "player_1": GOOD})
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"player_0": GOOD, "player_1": GOOD})


BAD_CONFIGS = {
    "unknown key": (dict(max_stepz=10), "unknown key 'max_stepz'"),
    "unknown nested key": (dict(rifle={"magazin": 3}), "unknown key 'rifle.magazin'"),
    "wrong type": (dict(max_steps="long"), "max_steps='long', expected an integer"),
    "out of range": (dict(region=9), "region=9, expected None or a spawn region 0..7"),
    "bad render mode": (dict(render_mode="human"), "render_mode='human'"),
    "bad pair": (dict(spawn_distance=(50.0, 10.0)), "spawn_distance"),
    "nan": (dict(obstacle_density=float("nan")), "obstacle_density=nan, expected a finite number"),
}


@pytest.mark.parametrize("overrides,message", BAD_CONFIGS.values(), ids=BAD_CONFIGS.keys())
def test_bad_config_names_the_key_and_what_was_expected(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(**overrides)


def test_bad_reset_options_are_rejected():
    env = parallel_env(**SMALL)
    with pytest.raises(ValueError, match="region=8"):
        env.reset(seed=0, options={"region": 8})
    with pytest.warns(UserWarning, match="ignoring unknown option.*regoin"):
        env.reset(seed=0, options={"regoin": 1})
    with pytest.raises(ValueError, match="inside an obstacle or off the walkable map"):
        env.reset(seed=0, options={"spawn": [(-5.0, 1.0), (20.0, 20.0)]})


BAD_RESETS = {
    "spawn off the map": (dict(seed=7, options={"spawn": [(-50.0, 10.0), (20.0, 20.0)]}),
                          "inside an obstacle or off the walkable map"),
    "no spawn pair that far apart": (dict(seed=7, options={"spawn_distance": (500.0, 600.0)}), "no spawn pair"),
    "nsrl_agents None": (dict(options={"nsrl_agents": None}), "nsrl_agents=None, expected a list of agents"),
    "nsrl_agents a number": (dict(options={"nsrl_agents": 5}), "nsrl_agents=5, expected a list of agents"),
    "depth_agents a name": (dict(options={"depth_agents": "player_0"}), "depth_agents='player_0', expected a list"),
    "depth_agents unknown": (dict(options={"depth_agents": ["player_9"]}),
                             r"depth_agents=\['player_9'\], expected a list of agents"),
    "options a list": (dict(options=[1, 2]), r"options=\[1, 2\], expected a dict"),
    "seed a string": (dict(seed="abc"), "seed='abc', expected a non-negative integer or None"),
    "seed fractional": (dict(seed=1.5), "seed=1.5, expected a non-negative integer"),
    "seed negative": (dict(seed=-1), "seed=-1, expected a non-negative integer"),
    "region True": (dict(options={"region": True}), "region=True, expected a spawn region 0..7"),
    "spawn of strings": (dict(options={"spawn": [("a", "b"), (1, 2)]}), "spawn=.*expected two finite"),
}


@pytest.mark.parametrize("kwargs,message", BAD_RESETS.values(), ids=BAD_RESETS.keys())
def test_a_failed_reset_leaves_the_episode_the_rng_and_the_agents_as_they_were(kwargs, message):
    env = parallel_env(**SMALL)
    twin = parallel_env(**SMALL)
    for e in (env, twin):
        e.reset(seed=3)
        for _ in range(3):
            e.step({"player_0": GOOD, "player_1": GOOD})
    before = snapshot(env)
    with pytest.raises(ValueError if "no spawn pair" not in message else RuntimeError, match=message):
        env.reset(**kwargs)
    after = snapshot(env)
    assert all(np.array_equal(x, y) for x, y in zip(before, after))
    assert env.agents == twin.agents
    # the episode goes on as if nothing had happened, drawing the same random numbers
    rng = np.random.default_rng(0)
    for _ in range(20):
        acts = {a: rng.integers(0, sp.HEAD_SIZES) for a in env.agents}
        a, ra, *_ = env.step(acts)
        b, rb, *_ = twin.step(acts)
        assert ra == rb
        assert all(np.array_equal(a[k][key], b[k][key]) for k in a for key in a[k])
    # and the next reset without a seed draws what the twin's draws
    assert np.array_equal(env.reset()[0]["player_0"]["basic"], twin.reset()[0]["player_0"]["basic"])


def test_a_ragged_action_list_names_the_agent():
    env = parallel_env(**SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="player_1: action .* is not an array of 9 integers"):
        env.step({"player_0": GOOD, "player_1": [[1, 2], [3], 0, 0, 0, 0, 0, 0, 0]})


def test_a_directory_as_map_file_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="is a directory, expected an .npz map file"):
        parallel_env(map_file=str(tmp_path))


# One value per numeric key that would break the game, and what the error says is expected.
BAD_VALUES = {
    "obstacle_density": (200.0, r"in \[0, 10\]"), "max_steps": (0, ">= 1"), "decision_hz": (0.0, "> 0"),
    "physics_substeps": (0, "1..64"), "view_fov_deg": (0.0, r"in \(0, 180\)"),
    "depth_vfov_deg": (180.0, r"in \(0, 180\)"), "view_range": (0.0, "> 0"), "depth_range": (-1.0, "> 0"),
    "lidar_range": (0.0, "> 0"), "intel_ping_s": (-1.0, ">= 0"), "settlements": (-1.0, r"in \[0, 4\]"),
    "woods": (5.0, r"in \[0, 4\]"), "relief": (-0.5, r"in \[0, 4\]"), "map_seed": (-1, ">= 0"), "region": (8, "None or a spawn region 0..7"),
    "map_size": ((0.0, 10.0), "two positive sizes"), "spawn_distance": ((0.0, 10.0), r"\(min, max\) metres"),
    "combatant.max_health": (0.0, "> 0"), "combatant.damage_head": (-1.0, ">= 0"),
    "combatant.damage_torso": (-1.0, ">= 0"), "combatant.damage_legs": (-1.0, ">= 0"),
    "combatant.walk_speed": (-1.0, "> 0"), "combatant.run_speed": (0.0, "> 0"),
    "combatant.sprint_speed": (0.0, "> 0"), "combatant.jump_speed": (0.0, "> 0"),
    "combatant.gravity": (0.0, "> 0"), "combatant.pitch_limit_deg": (0.0, r"in \(0, 90\)"),
    "combatant.crouch_speed_factor": (0.0, r"in \(0, 1\]"), "combatant.prone_speed_factor": (-0.5, r"in \(0, 1\]"),
    "combatant.ads_speed_factor": (2.0, r"in \(0, 1\]"),
    "combatant.footsteps_walk_m": (-1.0, ">= 0"), "combatant.footsteps_run_m": (-1.0, ">= 0"),
    "combatant.footsteps_sprint_m": (-1.0, ">= 0"), "combatant.footsteps_crouch_factor": (-1.0, ">= 0"),
    "combatant.footsteps_prone_factor": (-1.0, ">= 0"),
    "rifle.magazine": (0, ">= 1"), "rifle.reserve": (-1, ">= 0"), "rifle.rounds_per_minute": (0.0, "> 0"),
    "rifle.reload_seconds": (0.0, "> 0"), "rifle.reload_below_fraction": (1.5, r"in \[0, 1\]"),
    "rifle.range": (-5.0, "> 0"), "rifle.spread_deg": (-1.0, r"in \[0, 45\)"),
    "rifle.spread_per_speed_deg": (-1.0, r"in \[0, 45\)"), "rifle.spread_airborne_deg": (90.0, r"in \[0, 45\)"),
    "rifle.spread_crouch_factor": (-0.1, r"in \[0, 1\]"), "rifle.spread_prone_factor": (1.5, r"in \[0, 1\]"),
    "rifle.spread_ads_factor": (-1.0, r"in \[0, 1\]"), "rifle.recoil_pitch_deg": (-1.0, r"in \[0, 45\)"),
    "rifle.recoil_yaw_deg": (-1.0, r"in \[0, 45\)"), "rifle.recoil_recovery_per_s": (-1.0, ">= 0"),
    "rifle.hearing_radius": (-1.0, ">= 0"), "rifle.hearing_error": (-0.1, r"in \[0, 1\]"),
    "nsrl.navmesh_slice_steps": (0, ">= 1"), "nsrl.navmesh_time_limit_s": (0.0, "> 0"),
    "nsrl.confidence_angle_deg": (0.0, r"in \(0, 45\)"), "nsrl.burst_gap_s": (-1.0, ">= 0"),
    "nsrl.engage_angle_deg": (0.0, r"in \(0, 180\]"), "nsrl.search_cell_m": (0.5, ">= 1 metre"),
}


def _nested(key, value):
    head, _, rest = key.partition(".")
    return {head: value} if not rest else {head: {rest: value}}


@pytest.mark.parametrize("key", list(BAD_VALUES))
def test_every_numeric_config_key_has_a_range_check(key):
    value, expected = BAD_VALUES[key]
    with pytest.raises(ValueError, match=rf"{key}=.*, expected {expected}"):
        make_config(**_nested(key, value))


def test_the_table_of_bad_values_covers_every_numeric_key():
    import dataclasses
    from envs.config import ArenaConfig

    def numeric_keys(obj, prefix=""):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                if f.name != "rewards":  # any finite weight is a valid reward design
                    yield from numeric_keys(value, f"{f.name}.")
            elif "int" in str(f.type) or "float" in str(f.type):
                yield prefix + f.name

    assert sorted(numeric_keys(ArenaConfig())) == sorted(BAD_VALUES)
