"""Reward terms: the paper's terminal values, navigation, and every term reported apart."""

import math

import numpy as np
import pytest

from envs import parallel_env
from envs import sim
from envs import spaces as sp

from conftest import SMALL, face, flat_map, scenario
from test_physics import act, step

TERM = {name: i for i, name in enumerate(sim.REWARD_TERMS)}


def play_scripted_win(env):
    """Agent 0 shoots a standing agent 1 at 10 m until it dies; returns the summed terms."""
    env.core.place(0, 40.0, 40.0)
    env.core.place(1, 50.0, 40.0, yaw=math.pi)
    totals = np.zeros((2, len(sim.REWARD_TERMS)))
    for _ in range(20):
        face(env, 0, 1, part_height=1.2)
        _, _, terms, _, infos = step(env, act(fire=1, special=sp.SPECIAL_ADS))
        totals += [infos["player_0"]["reward_terms"], infos["player_1"]["reward_terms"]]
        if terms["player_0"]:
            return totals, infos
    raise AssertionError("the scripted fight did not end")


def test_a_scripted_win_gives_plus_20_terminal_and_the_loser_minus_20():
    env = scenario(flat_map())
    totals, infos = play_scripted_win(env)
    assert totals[0, TERM["win"]] == 20.0 and totals[0, TERM["lose"]] == 0 and totals[0, TERM["draw"]] == 0
    assert totals[1, TERM["lose"]] == -20.0 and totals[1, TERM["win"]] == 0
    assert infos["player_0"]["kill"] and infos["player_0"]["winner"] == 0
    assert totals[0, TERM["hit_dealt"]] > 0 and totals[1, TERM["hit_taken"]] < 0


def test_a_timeout_is_a_draw_worth_minus_25_to_both():
    env = parallel_env(map_size=(200.0, 160.0), max_steps=5)
    env.reset(seed=0)
    for i in range(5):
        _, rewards, terms, truncs, infos = step(env)
    assert all(truncs.values()) and not any(terms.values()) and not env.agents
    for agent in ("player_0", "player_1"):
        assert infos[agent]["reward_terms"][TERM["draw"]] == -25.0
        assert infos[agent]["winner"] == -1


def test_reward_is_the_sum_of_its_reported_terms():
    env = parallel_env(**SMALL)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(4)
    from envs.actions import random_legal_actions
    for _ in range(200):
        acts = random_legal_actions(rng, np.stack([obs[a]["head_masks"] for a in env.agents]))
        obs, rewards, _, _, infos = env.step({a: acts[i] for i, a in enumerate(env.agents)})
        for a in rewards:
            assert rewards[a] == pytest.approx(float(infos[a]["reward_terms"].sum()), abs=1e-5)
        if not env.agents:
            obs, _ = env.reset()


def test_navigation_pays_0_05_per_metre_closed():
    env = scenario(flat_map())
    env.core.place(0, 20.0, 40.0, yaw=0.0)
    env.core.place(1, 80.0, 40.0, yaw=0.0)
    _, rewards, _, _, infos = step(env, act(move_type=sp.MOVE_RUN, motion=0))
    closed = env.config.combatant.run_speed * env.config.dt
    assert infos["player_0"]["reward_terms"][TERM["navigation"]] == pytest.approx(0.05 * closed, rel=1e-4)


def test_weights_come_from_config():
    env = parallel_env(map_size=(200.0, 160.0), max_steps=2, rewards={"draw": -7.5})
    env.reset(seed=0)
    step(env)
    _, _, _, _, infos = step(env)
    assert infos["player_0"]["reward_terms"][TERM["draw"]] == -7.5


def test_firing_with_nobody_in_view_costs_blind_fire():
    env = scenario(flat_map())
    env.core.place(0, 20.0, 40.0, yaw=math.pi)  # facing away: player_0 does not see player_1 ...
    env.core.place(1, 80.0, 40.0, yaw=math.pi)  # ... who sees it
    assert env.core.state[1, sim.S_VISIBLE] == 1.0 and env.core.state[0, sim.S_VISIBLE] == 0.0
    _, _, _, _, infos = step(env, act(fire=1), act(fire=1))
    assert infos["player_0"]["reward_terms"][TERM["blind_fire"]] == env.config.rewards.blind_fire
    assert infos["player_1"]["reward_terms"][TERM["blind_fire"]] == 0.0


def test_posture_spam_and_jitter_are_penalised():
    env = scenario(flat_map())
    env.core.place(0, 50.0, 40.0)
    env.core.place(1, 80.0, 70.0)
    left, right = sp.GUN_YAW_DELTAS_DEG.index(20.0), sp.GUN_YAW_DELTAS_DEG.index(-20.0)
    step(env, act(posture=sp.POSTURE_CROUCH, gun_yaw=left))
    _, _, _, _, infos = step(env, act(posture=sp.POSTURE_STAND, gun_yaw=right))
    terms = infos["player_0"]["reward_terms"]
    assert terms[TERM["posture_spam"]] == env.config.rewards.posture_spam
    assert terms[TERM["jitter"]] == env.config.rewards.jitter


@pytest.mark.parametrize("own_motion", [True, False])
def test_navigation_pays_own_motion_toward_the_opponent_only(own_motion):
    env = scenario(flat_map(), rewards={"navigation_own_motion": own_motion})
    env.core.place(0, 20.0, 40.0, yaw=0.0)
    env.core.place(1, 80.0, 40.0, yaw=math.pi)
    run = env.config.combatant.run_speed * env.config.dt
    # agent 0 stands still while agent 1 runs at it: only the paper's change of distance pays agent 0
    _, _, _, _, infos = step(env, act(), act(move_type=sp.MOVE_RUN, motion=0))
    nav = [infos[a]["reward_terms"][TERM["navigation"]] for a in ("player_0", "player_1")]
    assert nav[1] == pytest.approx(0.05 * run, rel=1e-4)
    assert nav[0] == (0.0 if own_motion else pytest.approx(0.05 * run, rel=1e-4))
    # sideways (90 degrees left of the opponent's direction) pays nothing of its own
    _, _, _, _, infos = step(env, act(move_type=sp.MOVE_RUN, motion=sp.MOTION_ANGLES_DEG.index(90.0)), act())
    if own_motion:
        assert infos["player_0"]["reward_terms"][TERM["navigation"]] == pytest.approx(0.0, abs=1e-9)
