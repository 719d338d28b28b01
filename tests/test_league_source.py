"""The workers' matchmaking (LeagueSource): matchups follow the published league and the seed only."""

from __future__ import annotations

import numpy as np
import pytest

from league.elo import BT_ANCHORS
from league.store import LeagueStore
from league.train.config import CurriculumStage, LeagueConfig
from league.matchmaking import BT, MIRROR, SNAPSHOT
from league.train.opponents import LeagueSource
from models.config import load_model_config
from models.policy import build_policy
from models.snapshots import save_policy_weights

MODEL = load_model_config("small")


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    path = tmp_path_factory.mktemp("snapshots") / "snap.pt"
    save_policy_weights(build_policy(MODEL).networks, path)
    return str(path)


def league(path, weights: str) -> LeagueStore:
    """A league with a snapshot, the BT levels and some history, published."""
    store = LeagueStore(path)
    store.add_player("learner", "learner")
    for name, rating in BT_ANCHORS.items():
        store.add_player(name, "bt", anchored_rating=rating)
    store.add_player("snap-1", "snapshot", frames=100, parent="learner", path=weights)
    for i in range(24):
        store.record_match("learner", ("bt_easy", "snap-1", "bt_hard")[i % 3], (1.0, 0.0, 0.5)[i % 3 if i % 5 else 1],
                           side_a=i % 2, region=i % 8, length=10, frames=i, seed=i)
    store.publish(1)
    return store


def source(store: LeagueStore, **mix) -> LeagueSource:
    config = LeagueConfig(source="league", store=str(store.path), **mix)
    return LeagueSource(config, MODEL, decision_hz=10.0)


def matchup(m) -> tuple[int, int, int]:
    return m.kind, m.opponent_id, m.region


def test_matchups_follow_the_published_league_and_the_seed_not_when_or_in_which_order_lanes_ask(tmp_path, weights):
    a, b = league(tmp_path / "a.db", weights), league(tmp_path / "b.db", weights)
    source_a, source_b = source(a), source(b)
    worker_a, worker_b = np.random.default_rng(7), np.random.default_rng(7)  # two runs of one worker seed
    lanes = 4
    first = {(lane, k): matchup(source_a(lane, worker_a)) for k in range(6) for lane in range(lanes)}
    second = {}
    for k in range(6):
        for lane in reversed(range(lanes)):  # other lanes finish first
            second[(lane, k)] = matchup(source_b(lane, worker_b))
            # the learner goes on writing; nothing of it is published yet
            b.record_match("learner", "snap-1", 1.0, side_a=0, region=lane, length=1, frames=0, seed=k)
        b.add_player(f"snap-{k + 2}", "snapshot", frames=200, parent="learner", path=weights)
    assert second == first
    assert {kind for kind, _, _ in first.values()} == {MIRROR, SNAPSHOT, BT}
    assert len({region for _, _, region in first.values()}) > 1
    other_seed, worker_c = source(league(tmp_path / "c.db", weights)), np.random.default_rng(8)
    assert {(lane, k): matchup(other_seed(lane, worker_c)) for k in range(6) for lane in range(lanes)} != first


def test_a_new_published_version_reaches_the_next_match(tmp_path, weights):
    store = league(tmp_path / "league.db", weights)
    worker = source(store, latest_self=0.0, snapshots=1.0, bt=0.0)
    rng = np.random.default_rng(0)
    worker(0, rng)
    store.add_player("snap-2", "snapshot", frames=200, parent="learner", path=weights)
    worker(0, rng)
    assert worker.view.snapshots == ("snap-1",)
    store.publish(2)
    worker(0, rng)
    assert worker.view.snapshots == ("snap-1", "snap-2") and worker.version.update == 2


def test_a_curriculum_plays_only_the_published_stage(tmp_path, weights):
    store = league(tmp_path / "league.db", weights)
    store.publish(1, curriculum_stage=1)
    stages = [CurriculumStage(opponent=level) for level in ("bt_easy", "bt_medium", "bt_hard")]
    worker = source(store, latest_self=0.0, snapshots=0.0, bt=1.0, curriculum=stages)
    rng = np.random.default_rng(0)
    medium = store.player_id("bt_medium")
    assert {matchup(worker(lane, rng))[:2] for lane in range(8)} == {(BT, medium)}
    store.set_state("curriculum_stage", 2)  # not yet published
    assert matchup(worker(0, rng))[:2] == (BT, medium)
    store.publish(2, curriculum_stage=2)
    assert matchup(worker(0, rng))[:2] == (BT, store.player_id("bt_hard"))


def test_a_truncated_or_retired_snapshot_is_left_out_of_the_pool_and_the_worker_goes_on(tmp_path, weights, caplog):
    store = league(tmp_path / "league.db", weights)
    broken = tmp_path / "snapshots" / "snap-2.pt"
    broken.parent.mkdir()
    broken.write_bytes(open(weights, "rb").read()[:500])
    store.add_player("snap-2", "snapshot", frames=200, parent="learner", path="snapshots/snap-2.pt")
    store.add_player("snap-3", "snapshot", frames=300, parent="learner", path=weights)
    store.retire("snap-3", "a test")
    store.publish(2)
    worker = source(store, latest_self=0.0, snapshots=1.0, bt=0.0)
    rng = np.random.default_rng(0)
    drawn = {matchup(worker(lane, rng))[1] for lane in range(12)}
    assert drawn == {store.player_id("snap-1")} and worker.view.snapshots == ("snap-1",)
    assert any("snap-2 left out of this worker's pool" in r.message for r in caplog.records)


def test_a_worker_keeps_a_bounded_number_of_snapshot_networks(tmp_path, weights):
    from league.train.opponents import FROZEN_CACHE

    store = league(tmp_path / "league.db", weights)
    for k in range(2, FROZEN_CACHE + 6):
        store.add_player(f"snap-{k}", "snapshot", frames=100 * k, parent="learner", path=weights)
    store.publish(2)
    worker = source(store, latest_self=0.0, snapshots=1.0, bt=0.0, pfsp_weighting="uniform")
    rng = np.random.default_rng(0)
    drawn = {worker(lane, rng).opponent_id for lane in range(60)}
    assert len(drawn) > FROZEN_CACHE and len(worker._frozen) == FROZEN_CACHE


def test_a_policy_opponent_samples_from_its_own_stream_and_leaves_the_workers_untouched(weights):
    import torch

    from league.players import FrozenPolicy, PolicyPlayer
    from envs import parallel_env

    env = parallel_env(map_size=(200.0, 160.0), max_steps=30)
    observations, _ = env.reset(seed=0)
    frozen = FrozenPolicy(MODEL, weights)
    actions = []
    for _ in range(2):
        player = PolicyPlayer(frozen)
        torch.manual_seed(123)
        before = torch.get_rng_state()
        player.reset(5)
        actions.append([player.act(observations["player_0"]) for _ in range(3)])
        assert torch.equal(torch.get_rng_state(), before)  # the worker's stream (the learner's sampling) untouched
    assert all(np.array_equal(a, b) for a, b in zip(*actions))  # its own stream follows its seed
