"""Conformance: PettingZoo's own tests, TorchRL's wrapper, spaces honoured, seeds reproduce."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from envs.actions import random_legal_actions
from envs import parallel_env
from envs.arena_map import generate_map

from conftest import SMALL

DEFAULT = dict(max_steps=200)


@pytest.mark.parametrize("config", [DEFAULT, SMALL], ids=["default_map", "small_arena"])
def test_pettingzoo_parallel_api(config):
    parallel_api_test(parallel_env(**config), num_cycles=300)


@pytest.mark.parametrize("config", [DEFAULT, SMALL], ids=["default_map", "small_arena"])
def test_pettingzoo_parallel_seed(config):
    parallel_seed_test(lambda: parallel_env(**config), num_cycles=200)


def test_torchrl_wrapper_passes_check_env_specs():
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(env=parallel_env(**SMALL), categorical_actions=True, seed=0)
    assert env.group_map == {"player": ["player_0", "player_1"]}
    check_env_specs(env)
    rollout = env.rollout(5)
    assert rollout["player", "observation", "depth"].shape == (5, 2, 40, 80)
    assert rollout["player", "action"].shape == (5, 2, 9)


def _rollout_observations(env, steps, seed):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        yield obs
        acts = random_legal_actions(rng, np.stack([obs[a]["head_masks"] for a in env.agents]))
        obs, *_ = env.step({a: acts[i] for i, a in enumerate(env.agents)})
        if not env.agents:
            obs, _ = env.reset()


@pytest.mark.parametrize("config,steps", [(SMALL, 1500), (DEFAULT, 400)], ids=["small_arena", "default_map"])
def test_observations_stay_finite_and_inside_their_spaces(config, steps):
    env = parallel_env(**config)
    space = env.observation_space("player_0")
    for obs in _rollout_observations(env, steps, seed=3):
        for agent, o in obs.items():
            for key, value in o.items():
                assert np.all(np.isfinite(value)), (agent, key)
            assert space.contains(o), agent


def test_same_seed_gives_the_same_map_bit_for_bit():
    a, b = generate_map(200.0, 160.0, seed=5), generate_map(200.0, 160.0, seed=5)
    assert np.array_equal(a.top, b.top) and np.array_equal(a.obstacles, b.obstacles)
    assert a.content_hash() == b.content_hash()
    assert generate_map(200.0, 160.0, seed=6).content_hash() != a.content_hash()


def test_same_seed_gives_the_same_episode_and_another_seed_does_not():
    def episode(seed):
        env = parallel_env(**SMALL)
        return [np.concatenate([o["basic"] for o in obs.values()]) for obs in _rollout_observations(env, 60, seed)]

    first, again, other = episode(11), episode(11), episode(12)
    assert all(np.array_equal(x, y) for x, y in zip(first, again))
    assert not np.array_equal(first[0], other[0])


def test_reset_region_option_spawns_there():
    env = parallel_env(**SMALL)
    for region in range(8):
        _, infos = env.reset(seed=region, options={"region": region})
        assert infos["player_0"]["region"] == region


def test_rgb_array_render_draws_both_agents():
    env = parallel_env(render_mode="rgb_array", **SMALL)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    from envs.render import AGENT_COLOURS
    for colour in AGENT_COLOURS:
        assert (frame == colour).all(axis=2).sum() > 5
    assert parallel_env(**SMALL).render() is None


def test_render_draws_the_navmesh_path_being_followed():
    from conftest import box, flat_map, scenario
    from envs import sim
    from envs import spaces as sp
    from envs.render import PATH_COLOURS
    env = scenario(flat_map([box("wall", 50, 40, 0.3, 10, 3)]), render_mode="rgb_array",
                   nsrl={"navmesh_true_target": True})
    env.reset(seed=0, options={"spawn": [(40.0, 40.0, 0.0), (60.0, 40.0, 0.0)]})
    noop = sp.NOOP_ACTION.copy()
    go = noop.copy()
    go[sp.H_PATH_TYPE] = sp.PATH_NAVMESH_TARGET
    for _ in range(10):  # to the next navmesh time slice
        env.step({"player_0": noop, "player_1": noop})
    assert not (env.render() == PATH_COLOURS[0]).all(axis=2).any()  # no path: none drawn
    env.step({"player_0": go, "player_1": noop})
    assert env.core.state[0, sim.S_NAV_RUNNING] == 1.0
    frame = env.render()
    path = env.core.nav_path[0, :int(env.core.state[0, sim.S_NAV_N])]
    # the path goes round the wall's end: its pixels reach every corner still ahead
    drawn = (frame == PATH_COLOURS[0]).all(axis=2)
    assert drawn.sum() > 20
    h_px = frame.shape[0]
    scale = frame.shape[1] / env.arena_map.width
    ys, xs = np.nonzero(drawn)
    for corner in path[int(env.core.state[0, sim.S_NAV_I]):-1]:  # the last corner is under the opponent's disc
        assert np.hypot(xs / scale - corner[0], (h_px - 1 - ys) / scale - corner[1]).min() < 1.5


def test_an_agent_outside_depth_agents_reads_zeros_and_nothing_else_changes():
    """The depth image is rendered only for depth_agents; skipping it changes nothing else: every other part
    of both observations, the rewards and the infos match an arena that renders both, step for step."""
    full, partial = parallel_env(**SMALL), parallel_env(**SMALL)
    obs_f, _ = full.reset(seed=4)
    obs_p, _ = partial.reset(seed=4, options={"depth_agents": ["player_1"]})
    rng = np.random.default_rng(0)
    for step in range(60):
        assert not obs_p["player_0"]["depth"].any()
        assert obs_f["player_0"]["depth"].any()  # the image that was skipped is not blank
        for agent in full.agents:
            for key, value in obs_f[agent].items():
                if not (agent == "player_0" and key == "depth"):
                    assert np.array_equal(value, obs_p[agent][key]), (step, agent, key)
        masks = np.stack([obs_f[a]["head_masks"] for a in full.agents])
        actions = dict(zip(full.agents, random_legal_actions(rng, masks)))
        obs_f, rew_f, *_ = full.step(actions)
        obs_p, rew_p, *_ = partial.step(actions)
        assert rew_f == rew_p
        if not full.agents:
            break
    # a later reset without the option renders both again
    obs_p, _ = partial.reset(seed=4)
    obs_f, _ = full.reset(seed=4)
    assert np.array_equal(obs_p["player_0"]["depth"], obs_f["player_0"]["depth"])


def _same(a, b) -> bool:
    """Nested dicts of arrays and numbers equal, key for key."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return np.array_equal(a, b)


def test_step_array_gives_what_step_gives_to_the_end_of_the_episode():
    short = {**SMALL, "max_steps": 60}
    by_dict, by_array = parallel_env(**short), parallel_env(**short)
    obs, infos = by_dict.reset(seed=3)
    by_array.reset(seed=3)
    assert _same(obs, by_array.observations()) and _same(infos, by_array.infos())
    rng = np.random.default_rng(0)
    while by_dict.agents:
        actions = random_legal_actions(rng, np.stack([obs[a]["head_masks"] for a in by_dict.agents]))
        obs, rewards, terminated, truncated, infos = by_dict.step(dict(zip(by_dict.agents, actions)))
        by_array.step_array(actions if by_dict.core.step_count % 2 else actions.T.copy().T)  # C order or not
        assert _same(obs, by_array.observations()) and _same(infos, by_array.infos())
        assert np.allclose([rewards[a] for a in sorted(rewards)], by_array.core.rewards)
        assert by_array.agents == by_dict.agents
    with pytest.raises(RuntimeError, match="finished episode"):
        by_array.step_array(actions)


@pytest.mark.parametrize("actions, message", [
    (np.array([[0] * 9, [0, 0, 0, 0, 0, 0, 0, 0, 99]]), r"player_1: head 'special' is 99"),
    (np.zeros(9, np.int64), r"player_0: action has shape \(\), expected \(9,\)"),
    (np.zeros((2, 8), np.int64), r"player_0: action has shape \(8,\), expected \(9,\)"),
    (None, r"expected a \(2, 9\) integer array, one row per agent"),
])
def test_step_array_refuses_bad_actions_naming_the_agent_and_steps_nothing(actions, message):
    env = parallel_env(**SMALL)
    env.reset(seed=1)
    state = env.core.state.copy()
    with pytest.raises(ValueError, match=message):
        env.step_array(actions)
    assert np.array_equal(env.core.state, state) and env.core.step_count == 0
