"""The training side of a match: MatchEnv's seats, opponents inside the env,
and the opponent seam (league/train/match_env.py, league/train/opponents.py).

Small arena, short matches, the small policy; CPU only."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from envs import AGENTS, make_config
from envs import spaces as sp
from league.train.config import OpponentEntry
from league.train.match_env import LEARNER, OPPONENT, MatchEnv
from league.matchmaking import BT, MIRROR, RANDOM, SNAPSHOT
from league.players import FrozenPolicy, PolicyPlayer, act_all
from league.train.opponents import FixedMixture, Matchup
from models.config import load_model_config
from models.policy import build_policy
from models.snapshots import save_policy_weights

torch.set_num_threads(1)
ARENA = make_config(map_size=(200.0, 160.0), max_steps=12)


@pytest.fixture(scope="module")
def small():
    return load_model_config("small")


def _mixture(entries, small):
    return FixedMixture([OpponentEntry(**e) for e in entries], None, small, ARENA.decision_hz)


def _policy_action(td: dict) -> torch.Tensor:
    """A legal action for every seat: the first legal value of every head."""
    masks = td.get(("player", "observation", "head_masks")).bool()
    heads = [masks[..., o:o + n].float().argmax(-1) for o, n in zip(sp.HEAD_OFFSETS, sp.HEAD_SIZES)]
    return torch.stack(heads, -1)


def _play(env: MatchEnv, steps: int):
    td = env.reset()
    out = []
    for _ in range(steps):
        td.set(("player", "action"), _policy_action(td))
        step, td = env.step_and_maybe_reset(td)
        out.append(step)
    return torch.stack(out, dim=1)


class SpyPlayer:
    """Plays a fixed legal action and remembers what it saw."""

    def __init__(self):
        self.seen = []
        self.seeds = []

    def reset(self, seed):
        self.seeds.append(seed)

    def act(self, observation):
        self.seen.append(observation)
        return np.asarray(sp.NOOP_ACTION)


def test_match_env_passes_torchrl_spec_checks(small):
    check_env_specs(MatchEnv(ARENA, 3, _mixture([{"kind": "random"}], small)))


def test_the_learner_takes_both_spawn_slots_in_turn(small):
    env = MatchEnv(ARENA, 2, _mixture([{"kind": "random"}], small), seed=1)
    data = _play(env, 40)  # matches of 12 steps: three or four per lane
    for lane in range(2):
        slots = data.get("learner_slot")[lane, :, 0]
        done = data.get(("next", "done"))[lane, :, 0]
        per_match = [int(slots[t]) for t in range(40) if t == 0 or done[t - 1]]
        assert len(per_match) >= 3
        assert per_match == [(lane + k) % 2 for k in range(len(per_match))], per_match


def test_a_player_opponent_acts_on_seat_one_from_its_own_observation(small):
    spy = SpyPlayer()
    source = lambda lane, rng: Matchup(kind=RANDOM, opponent_id=7, player=spy)  # noqa: E731
    env = MatchEnv(ARENA, 1, source, seed=2)
    td = env.reset()
    opponent_agent = AGENTS[1 - int(td.get("learner_slot")[0, 0])]
    observed = td.get(("player", "observation", "basic"))[0, OPPONENT].numpy()
    td.set(("player", "action"), _policy_action(td))
    env.step(td)
    np.testing.assert_array_equal(spy.seen[0]["basic"], observed)
    arena = env.pool.arenas[0]
    assert np.array_equal(arena.core.prev_action[AGENTS.index(opponent_agent)], sp.NOOP_ACTION)
    assert td.get(("player", "learner"))[0, :, 0].tolist() == [True, False]
    assert int(td.get("opponent_id")[0, 0]) == 7 and len(spy.seeds) == 1


def test_mirror_matches_mark_both_seats_as_the_learner(small):
    env = MatchEnv(ARENA, 4, _mixture([{"kind": "mirror"}], small))
    td = env.reset()
    assert td.get(("player", "learner")).all()
    assert (td.get("opponent_kind") == MIRROR).all()


def test_outcome_is_the_learners_and_totals_add_up_over_the_match(small):
    env = MatchEnv(make_config(map_size=(200.0, 160.0), max_steps=60), 8,
                   _mixture([{"kind": "random"}], small), seed=3)
    data = _play(env, 60)
    nxt = data.get("next")
    ended = nxt.get("done")[..., 0]
    assert ended.any()
    checked = 0
    for lane, t in zip(*torch.nonzero(ended, as_tuple=True)):
        start = t
        while start > 0 and not nxt.get("done")[lane, start - 1, 0]:
            start -= 1
        rewards = nxt.get(("player", "reward"))[lane, start:t + 1, :, 0].sum(0)
        torch.testing.assert_close(nxt.get(("player", "episode_return"))[lane, t, :, 0], rewards)
        outcome = int(nxt.get("outcome")[lane, t, 0])
        learner_won = nxt.get(("player", "episode_terms"))[lane, t, LEARNER, 0] > 0  # REWARD_TERMS[0] is win
        learner_lost = nxt.get(("player", "episode_terms"))[lane, t, LEARNER, 1] < 0
        assert outcome == (1 if learner_won else -1 if learner_lost else 0)
        checked += 1
    assert checked >= 8


def test_a_timeout_terminates_the_match_it_is_not_a_truncation(small):
    env = MatchEnv(make_config(map_size=(200.0, 160.0), max_steps=3), 2, _mixture([{"kind": "mirror"}], small))
    data = _play(env, 3)
    assert data.get(("next", "terminated"))[:, -1].all()
    assert not data.get(("next", "truncated")).any()



def test_each_seat_reads_its_agents_observation_reward_and_rounds_as_the_arena_gives_them(small):
    """MatchEnv gathers the cores' arrays by seat; the arena's own dicts (observations(), infos()) agree."""
    from envs.actions import random_legal_actions

    env = MatchEnv(make_config(map_size=(200.0, 160.0), max_steps=40), 4, _mixture([{"kind": "mirror"}], small),
                   seed=5)
    td = env.reset()
    rng = np.random.default_rng(0)
    fired = 0
    rounds = np.zeros((4, 2, 2))  # per lane and seat: fired, hit, summed from the arena's infos
    restarted = set()  # lanes whose first match ended: their totals start over
    for _ in range(30):
        masks = td.get(("player", "observation", "head_masks")).numpy().reshape(-1, sp.MASK_SIZE)
        td.set(("player", "action"), torch.from_numpy(random_legal_actions(rng, masks).reshape(4, 2, -1)))
        step, td = env.step_and_maybe_reset(td)
        nxt = step.get("next")
        for lane in range(4):
            if nxt.get("done")[lane, 0] or lane in restarted:
                restarted.add(lane)
                continue  # the lane's arena has started its next match
            playing, arena = env.pool.playing[lane], env.pool.arenas[lane]
            infos = arena.infos()
            for seat, agent in enumerate(playing.agents):
                observed = arena.observations()[agent]
                for part in ("basic", "opponent", "env", "lidar", "head_masks"):
                    np.testing.assert_array_equal(nxt.get(("player", "observation", part))[lane, seat].numpy(),
                                                  observed[part])
                np.testing.assert_array_equal(nxt.get(("player", "observation", "depth"))[lane, seat].numpy(),
                                              observed["depth"].astype(np.float16))
                reward = float(nxt.get(("player", "reward"))[lane, seat, 0])
                assert reward == pytest.approx(float(infos[agent]["reward_terms"].sum()), abs=1e-5)
                fired += infos[agent]["num_shots"]
                rounds[lane, seat] += infos[agent]["num_shots"], infos[agent]["hits"].sum()
                assert float(nxt.get(("player", "episode_shots"))[lane, seat, 0]) == rounds[lane, seat, 0]
                assert float(nxt.get(("player", "episode_hits"))[lane, seat, 0]) == rounds[lane, seat, 1]
    assert fired > 0  # the rounds' totals were exercised


# -- the opponent seam -------------------------------------------------------


def test_fixed_mixture_draws_opponents_at_their_weights(small):
    source = _mixture([{"kind": "mirror", "weight": 3.0}, {"kind": "random", "weight": 1.0}], small)
    rng = np.random.default_rng(0)
    draws = [source(0, rng) for _ in range(4000)]
    mirror = np.mean([d.kind == MIRROR for d in draws])
    assert abs(mirror - 0.75) < 0.03
    assert all((d.player is None) == (d.kind == MIRROR) for d in draws)
    assert {d.opponent_id for d in draws} == {0, 1}


def test_bt_opponents_are_fresh_behaviour_tree_players_of_their_level(small):
    source = _mixture([{"kind": "bt", "name": "bt_easy"}], small)
    rng = np.random.default_rng(0)
    first, second = source(0, rng), source(1, rng)
    assert first.kind == BT and first.player.name == "bt_easy"
    assert first.player is not second.player  # two lanes never share a tree's memory


def _observation(seed: int) -> dict:
    env = MatchEnv(ARENA, 1, lambda lane, rng: Matchup(kind=MIRROR, opponent_id=0, player=None), seed=seed)
    env.reset()
    return env.pool.playing[0].observations[AGENTS[0]]


def test_policy_players_of_one_snapshot_act_in_one_batch_as_they_would_alone(small, tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "snapshot.pt"
    save_policy_weights(build_policy(small).networks, path)
    frozen = FrozenPolicy(small, path, greedy=True)
    alone, together = [PolicyPlayer(frozen) for _ in range(3)], [PolicyPlayer(frozen) for _ in range(3)]
    observations = [_observation(s) for s in range(3)]
    for step in range(3):  # the LSTM state carries over steps, per player
        expected = [p.act(o) for p, o in zip(alone, observations)]
        got = act_all(together, observations)
        for e, g in zip(expected, got):
            np.testing.assert_array_equal(e, g)


def test_a_snapshot_opponent_picks_up_new_weights_at_its_next_match(small, tmp_path):
    path = tmp_path / "snapshot.pt"
    torch.manual_seed(1)
    first = build_policy(small)
    save_policy_weights(first.networks, path)
    source = _mixture([{"kind": "snapshot", "name": str(path)}], small)
    rng = np.random.default_rng(0)
    matchup = source(0, rng)
    assert matchup.kind == SNAPSHOT
    net = matchup.player.frozen.policy.networks
    assert torch.equal(net.value_head[0].weight, first.networks.value_head[0].weight)
    torch.manual_seed(2)
    second = build_policy(small)
    save_policy_weights(second.networks, path)
    source(0, rng)  # the next match
    assert torch.equal(net.value_head[0].weight, second.networks.value_head[0].weight)


@pytest.mark.parametrize("opponent_nsrl", [True, False])
def test_the_nsrl_rules_reach_the_opponent_only_when_asked(small, opponent_nsrl):
    """league.opponent_nsrl=false: the rules are the learner's seat's alone against a player opponent
    (its navmesh paths masked, its rounds aimed raw), both seats' in mirror matches."""
    from envs.sim import S_NSRL

    import dataclasses

    # The enemy's true position is known: a navmesh path to it is legal on every time slice.
    arena = dataclasses.replace(ARENA, nsrl=dataclasses.replace(ARENA.nsrl, navmesh_true_target=True)).validate()
    env = MatchEnv(arena, 4, _mixture([{"kind": "random"}, {"kind": "mirror"}], small), seed=3,
                   opponent_nsrl=opponent_nsrl)
    data = _play(env, 30)
    navmesh = [sp.HEAD_OFFSETS[sp.H_PATH_TYPE] + v
               for v in (sp.PATH_NAVMESH_TARGET, sp.PATH_NAVMESH_KEEP, sp.PATH_NAVMESH_COVER)]
    masks = data.get(("player", "observation", "head_masks"))[..., navmesh]
    mirror = (data.get("opponent_kind") == MIRROR)[..., 0]
    assert mirror.any() and (~mirror).any()
    for lane, arena, playing in zip(env.lanes, env.pool.arenas, env.pool.playing):  # the matches in progress
        rules = arena.core.state[:, S_NSRL]
        expected = opponent_nsrl or lane.matchup.kind == MIRROR
        assert rules[AGENTS.index(playing.agents[LEARNER])] == 1.0
        assert rules[AGENTS.index(playing.agents[OPPONENT])] == float(expected)
    opponent_masks = masks[~mirror][:, OPPONENT]
    assert opponent_masks.any() if opponent_nsrl else not opponent_masks.any()
    assert masks[..., LEARNER, :].any()


def test_nsrl_agents_must_name_agents_of_the_env():
    from envs import parallel_env

    env = parallel_env(config=ARENA)
    with pytest.raises(ValueError, match="nsrl_agents='player_0'.*expected a list of agents"):
        env.reset(seed=0, options={"nsrl_agents": "player_0"})
    with pytest.raises(ValueError, match="nsrl_agents"):
        env.reset(seed=0, options={"nsrl_agents": ["player_7"]})


def test_training_batches_carry_the_depth_image_in_half_precision(small):
    env = MatchEnv(ARENA, 2, _mixture([{"kind": "mirror"}], small), seed=0)
    depth = env.reset().get(("player", "observation", "depth"))
    assert depth.dtype == torch.float16 and env.observation_spec["player", "observation", "depth"].dtype == torch.float16


def test_the_acting_step_acts_with_the_weights_its_network_holds_at_each_call(small):
    """The acting step runs through onnxruntime with the weights fed at every call: an optimizer's in-place
    update and weights swapped in from outside (TorchRL's ``to_module``, as its weight updates do) both
    reach the next decision, which agrees with the torch value network every time."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from models.fake_data import fake_batch

    policy = build_policy(small)
    acting = policy.acting()
    td = fake_batch(policy.keys, (6,), small.lstm_size)
    k = policy.keys

    def values():
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return acting(td.clone()).get(k.agent(k.value)), policy.value(td.clone()).get(k.agent(k.value))

    before, expected = values()
    torch.testing.assert_close(before, expected, rtol=1e-5, atol=1e-5)
    with torch.no_grad():
        for p in policy.networks.parameters():
            p.add_(0.05 * torch.randn_like(p))
    after, expected = values()
    assert (after - before).abs().max() > 1e-3
    torch.testing.assert_close(after, expected, rtol=1e-5, atol=1e-5)
    swapped = TensorDict.from_module(policy.networks).data.apply(lambda t: t * 0.5)
    with swapped.to_module(policy.networks):
        halved, expected = values()
        torch.testing.assert_close(halved, expected, rtol=1e-5, atol=1e-5)
    assert (halved - after).abs().max() > 1e-3
    torch.testing.assert_close(values()[0], after, rtol=1e-5, atol=1e-5)  # and back


def test_the_acting_step_gives_the_actors_and_the_value_heads_numbers_and_never_scores_a_stored_action(
        small, monkeypatch):
    """Collection and evaluation run ``Policy.acting()``, one plain-tensor step: it must act as the TorchRL
    actor + value head that the loss scores (greedy action, log-prob, value, next LSTM state), zero the state
    where a match starts, and never teacher-force the action a collector leaves in the tensordict."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from models.fake_data import fake_batch

    policy = build_policy(small)
    td = fake_batch(policy.keys, (5,), small.lstm_size)
    td.set("is_init", torch.tensor([[True], [False], [False], [True], [False]]))
    k = policy.keys
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        reference = policy.actor(td.clone().exclude(k.agent(k.action)))
        value = policy.value(td.clone()).get(k.agent(k.value))
        calls = []
        original = policy.networks.heads.teacher_forced
        monkeypatch.setattr(policy.networks.heads, "teacher_forced", lambda *a: calls.append(1) or original(*a))
        acted = policy.acting()(td.clone())
    assert not calls
    assert torch.equal(acted.get(k.agent(k.action)), reference.get(k.agent(k.action)))
    for key in (k.agent(k.log_prob), ("next", *k.agent(k.hidden)), ("next", *k.agent(k.cell))):
        torch.testing.assert_close(acted.get(key), reference.get(key), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(acted.get(k.agent(k.value)), value, rtol=1e-5, atol=1e-5)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):  # as collectors sample
        draws = [policy.acting()(td.clone()) for _ in range(4)]
        scored = [policy.actor.get_dist(d.clone()).log_prob(d.get(k.agent(k.action))) for d in draws]
    assert len({tuple(d.get(k.agent(k.action)).flatten().tolist()) for d in draws}) > 1  # it samples
    for d, log_prob in zip(draws, scored):  # and stores the log-prob the loss will score the action with
        torch.testing.assert_close(d.get(k.agent(k.log_prob)), log_prob, rtol=1e-5, atol=1e-5)
