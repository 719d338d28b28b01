"""league.replay: what a replay holds, that it replays, and what bad files get."""

import dataclasses

import numpy as np
import pytest

from league.evaluate import main as evaluate_main
from league.match import DRAW, LOSS, WIN, play_matches
from league.players import make_player_factory
from league.replay import AGENT_FIELDS, Replay, ReplayError, arena_map_for, resimulate

SMALL = dict(map_size=(200.0, 160.0), max_steps=100)


@pytest.fixture(scope="module")
def fight(tmp_path_factory):
    """A short fight, a BT against random play: shots, hits, navmesh paths, tree branches and a kill."""
    out = tmp_path_factory.mktemp("replays")
    results = play_matches(make_player_factory("bt_easy"), make_player_factory("random"), seeds=[0],
                           regions=[0], replays=out, **SMALL)
    return results.outcomes[0], Replay.load(out / "match_0000_seed_0.npz")


def test_resimulating_a_replay_from_its_seed_and_actions_gives_the_same_states(fight):
    _, replay = fight
    assert len(replay.shots) and len(replay.path_start) > 1  # the match has something to reproduce
    again = resimulate(replay)
    for name in ("agents", "actions", "shots", "path_corners", "path_start", "path_id", "depth"):
        assert np.array_equal(getattr(replay, name), getattr(again, name)), name
    assert again.meta["winner_agent"] == replay.meta["winner_agent"]


def test_a_replay_holds_the_match_its_players_by_spawn_slot_and_the_outcome(fight):
    record, replay = fight
    meta = replay.meta
    assert (meta["seed"], meta["region"], meta["steps"]) == (record.seed, record.region, record.length)
    by_agent = record.players if record.side_a == 0 else record.players[::-1]
    assert meta["players"] == list(by_agent)
    assert meta["map"]["size"] == [200.0, 160.0] and meta["map"]["seed"] == 0 and meta["map"]["file"] is None
    winner_agent = {WIN: record.side_a, LOSS: 1 - record.side_a, DRAW: -1}[record.outcome]
    assert meta["winner_agent"] == winner_agent
    assert replay.agents.shape == (record.length + 1, 2, len(AGENT_FIELDS))
    assert replay.actions.shape == (record.length, 2, 9) and replay.depth.shape == (record.length + 1, 2, 40, 80)
    # rounds fired and hits agree with the match record
    for k, agent in ((0, record.side_a), (1, 1 - record.side_a)):
        mine = replay.shots[replay.shots[:, 1] == agent]
        assert len(mine) == record.shots[k] and int((mine[:, 8] >= 0).sum()) == record.hits[k]
    assert set(meta["branches"]) and (replay.branch >= 0).any()
    # a dead agent's health is 0 at the last frame
    if meta["winner_agent"] >= 0:
        loser = 1 - meta["winner_agent"]
        assert replay.agents[-1, loser, replay.field("alive")] == 0


def test_each_frame_names_the_path_followed_and_its_corners_ahead(fight):
    _, replay = fight
    frames, agents = np.nonzero(replay.path_id >= 0)
    t, a = int(frames[0]), int(agents[0])
    ahead = replay.path(t, a)
    assert len(ahead) >= 1 and replay.agents[t, a, replay.field("nav_running")] == 1
    assert replay.path(int(np.nonzero(replay.path_id[:, a] < 0)[0][0]), a).shape == (0, 2)


def test_a_missing_replay_is_refused_in_one_line(tmp_path):
    with pytest.raises(ReplayError, match="no such replay file") as e:
        Replay.load(tmp_path / "nope.npz")
    assert "\n" not in str(e.value)


def test_a_corrupt_or_foreign_file_is_refused_in_one_line(tmp_path, fight):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    truncated = tmp_path / "truncated.npz"
    _, replay = fight
    full = replay.save(tmp_path / "full.npz").read_bytes()
    truncated.write_bytes(full[: len(full) // 2])
    for path, message in ((junk, "not a replay or damaged"), (foreign, "not a replay"),
                          (truncated, "not a replay or damaged")):
        with pytest.raises(ReplayError, match=message) as e:
            Replay.load(path)
        assert "\n" not in str(e.value) and str(path) in str(e.value)


def test_evaluate_saves_a_replay_of_every_match(tmp_path, capsys):
    evaluate_main(["random", "--opponent", "bt_static", "--matches", "2", "--map-size", "200", "160",
                   "--max-steps", "20", "--replays", str(tmp_path)])
    files = sorted(p.name for p in tmp_path.glob("*.npz"))
    assert files == ["match_0000_seed_0.npz", "match_0001_seed_1.npz"]
    assert Replay.load(tmp_path / files[1]).meta["seed"] == 1
    assert "replays in" in capsys.readouterr().out


def test_a_five_minute_match_replay_is_under_2_mb(tmp_path):
    # random play on both sides (the hardest to compress: every view changes every step), nobody dies;
    # measured 1.08 MB
    results = play_matches(make_player_factory("random"), make_player_factory("random"), seeds=[1], regions=[0],
                           replays=tmp_path, map_size=(200.0, 160.0), max_steps=3000,
                           combatant={"max_health": 1e9})
    assert results.outcomes[0].length == 3000
    assert (tmp_path / "match_0000_seed_1.npz").stat().st_size < 2_000_000


def test_a_replay_whose_map_is_gone_or_changed_is_refused_by_name(fight):
    _, replay = fight
    moved = dataclasses.replace(replay, meta={**replay.meta, "map": {**replay.meta["map"], "file": "/no/such/map.npz"}})
    with pytest.raises(ReplayError, match="map file /no/such/map.npz is missing"):
        arena_map_for(moved)
    changed = dataclasses.replace(replay, meta={**replay.meta, "map": {**replay.meta["map"], "content_hash": "0" * 64}})
    with pytest.raises(ReplayError, match="map differs"):
        resimulate(changed)
