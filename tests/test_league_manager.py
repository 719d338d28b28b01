"""The league in the learner process (league.manager): every match recorded, the league published,
tensorboard scalars, snapshots, and the fixed-BT curriculum moving up only past its evaluation threshold
(tests/test_curriculum.py: stages with conditions, demotion and floors)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from league.manager import LeagueManager, open_league
from league.match import LOSS, WIN, MatchOutcome
from league.train.config import CollectorConfig, CurriculumStage, LeagueConfig, TrainConfig
from league.train.metrics import TrainingMatch
from league.matchmaking import BT, MIRROR, SNAPSHOT
from models.config import load_model_config
from models.policy import build_policy

LEVELS = [CurriculumStage(opponent=level) for level in ("bt_easy", "bt_medium", "bt_hard")]


def config(**league) -> TrainConfig:
    # 10 updates of 256 frames: a snapshot and an evaluation round every 2 updates; no calibration matches
    # and no snapshot evaluation rounds unless a test asks for them
    league = {"calibration_matches": 0, "snapshot_eval_matches": 0, "calibration_cache": None, **league}
    return TrainConfig(model=load_model_config("small"), league=LeagueConfig(source="league", **league),
                       collector=CollectorConfig(workers=1, lanes=4, steps_per_batch=64, total_frames=2560))


def match(kind: int, opponent_id: int, outcome: int, region: int = 0) -> TrainingMatch:
    return TrainingMatch(opponent_kind=kind, opponent_id=opponent_id, region=region, learner_slot=0, seed=1, steps=30,
                       outcome=outcome, episode_return=0.0, reward_terms=(), shots=0, hits=0, navmesh_steps=0)


def counters(updates: int) -> SimpleNamespace:
    return SimpleNamespace(updates=updates, frames=256 * updates)


class FakeEvaluator:
    """Wins ``rates[i]`` of the i-th round's matches; remembers the stages' opponents it was asked to play."""

    def __init__(self, rates):
        self.rates, self.asked, self.stages = list(rates), [], []

    def __call__(self, networks, stage, matches, seed):
        wins = round(self.rates[len(self.asked)] * matches)
        self.asked.append(stage.opponent)
        self.stages.append(stage)
        return [MatchOutcome(index=i, seed=seed + i, region=i % 8, players=("learner", stage.opponent), side_a=i % 2,
                             outcome=WIN if i < wins else LOSS, length=20, shots=(0, 0), hits=(0, 0))
                for i in range(matches)]


@pytest.fixture(scope="module")
def networks():
    return build_policy(load_model_config("small")).networks


def test_every_match_is_recorded_mirror_included_and_tensorboard_gets_elo_mix_and_regions(tmp_path, networks):
    cfg = config()
    store = open_league(cfg, tmp_path)
    manager = LeagueManager(cfg, tmp_path, store)
    manager.on_update(networks, counters(2))  # takes snap-2
    ids = {name: store.player_id(name) for name in ("learner", "bt_easy", "snap-2")}
    batch = [match(MIRROR, ids["learner"], 1, region=1), match(BT, ids["bt_easy"], 1, region=3),
             match(BT, ids["bt_easy"], -1, region=3), match(SNAPSHOT, ids["snap-2"], 0, region=5)]
    scalars = manager.on_matches(batch)
    recorded = store.matches()
    assert [(m.player_b, m.score_a, m.region, m.purpose, m.frames) for m in recorded] == [
        ("learner", 1.0, 1, "train", 512), ("bt_easy", 1.0, 3, "train", 512), ("bt_easy", 0.0, 3, "train", 512),
        ("snap-2", 0.5, 5, "train", 512)]
    assert store.published().matches == recorded[-1].id and store.published().update == 2
    assert scalars["league/elo_online_learner"] == store.player("learner").rating
    assert scalars["mix/kind_mirror"] == 0.25 and scalars["mix/kind_bt"] == 0.5 and scalars["mix/kind_snapshot"] == 0.25
    assert scalars["mix/bt_easy"] == 0.5 and scalars["mix/bt_hard"] == 0.0 and scalars["mix/snap-2"] == 0.25
    assert {k: v for k, v in scalars.items() if k.startswith("region/")} == {
        "region/win_rate_3": 0.5, "region/win_rate_5": 0.0}  # a mirror match says nothing about region 1
    assert "curriculum/stage" not in scalars
    # a resumed run's manager starts from the same windows
    again = LeagueManager(cfg, tmp_path, store).scalars()
    assert {k: v for k, v in again.items() if not k.startswith("league/")} == {
        k: v for k, v in scalars.items() if not k.startswith("league/")}


def test_a_snapshot_is_taken_once_and_an_update_replayed_after_a_resume_keeps_it(tmp_path, networks):
    cfg = config()
    store = open_league(cfg, tmp_path)
    LeagueManager(cfg, tmp_path, store).on_update(networks, counters(2))
    before = (tmp_path / "snapshots" / "snap-2.pt").read_bytes()
    other = build_policy(load_model_config("small")).networks
    for p in other.parameters():
        p.data.add_(1.0)
    LeagueManager(cfg, tmp_path, store).on_update(other, counters(2))
    LeagueManager(cfg, tmp_path, store).on_update(other, counters(3))  # not a snapshot update
    assert [p.name for p in store.players(kind="snapshot")] == ["snap-2"]
    assert (tmp_path / "snapshots" / "snap-2.pt").read_bytes() == before


def test_the_curriculum_moves_up_only_after_an_evaluation_round_passes_the_threshold(tmp_path, networks):
    cfg = config(curriculum=LEVELS, curriculum_threshold=0.75, eval_matches=8, latest_self=0.0, snapshots=0.0, bt=1.0)
    store = open_league(cfg, tmp_path)
    assert store.published().facts == {"curriculum_stage": 0}
    evaluator = FakeEvaluator([0.5, 0.625, 0.75, 1.0, 0.0])
    manager = LeagueManager(cfg, tmp_path, store, evaluator)
    levels, rates = [], {}
    for update in range(1, 7):
        manager.on_update(networks, counters(update))  # a round at updates 2, 4, 6
        scalars = manager.on_matches([])
        levels.append(scalars["curriculum/stage"])
        if "curriculum/eval_win_rate" in scalars:
            rates[update] = scalars["curriculum/eval_win_rate"]
        assert store.published().facts == {"curriculum_stage": manager.stage}
    assert rates == {2: 0.5, 4: 0.625, 6: 0.75}
    assert levels == [0, 0, 0, 0, 0, 1]
    assert evaluator.asked == ["bt_easy", "bt_easy", "bt_easy"]
    evals = store.matches(purpose="eval")
    assert len(evals) == 24 and {m.player_b for m in evals} == {"bt_easy"}
    assert {m.frames for m in evals} == {512, 1024, 1536}
    # the stage is league state: a resumed run goes on at bt_medium
    store.close()
    store = open_league(cfg, tmp_path)
    resumed = LeagueManager(cfg, tmp_path, store, evaluator)
    assert resumed.level == "bt_medium" and store.published().facts == {"curriculum_stage": 1}
    resumed.on_update(networks, counters(8))  # 1.0: up to bt_hard
    resumed.on_update(networks, counters(10))  # 0.0 at the top: stays
    assert evaluator.asked[3:] == ["bt_medium", "bt_hard"] and resumed.level == "bt_hard"


def test_a_curriculum_stage_outside_the_configured_ones_is_refused(tmp_path):
    store = open_league(config(curriculum=LEVELS, bt=1.0), tmp_path)
    store.set_state("curriculum_stage", 3)
    store.close()
    with pytest.raises(ValueError, match="curriculum stage 3 .* is not one of the 3 stages of league.curriculum"):
        open_league(config(curriculum=LEVELS, bt=1.0), tmp_path)


def test_an_older_store_with_a_level_name_resumes_at_the_stage_of_that_level(tmp_path):
    store = open_league(config(), tmp_path)  # no curriculum: no stage state
    store.set_state("curriculum_level", "bt_medium")  # what the fixed-BT curriculum kept
    store.close()
    store = open_league(config(curriculum=LEVELS, bt=1.0), tmp_path)
    assert store.get_state("curriculum_stage") == 1 and store.published().facts == {"curriculum_stage": 1}
    store.close()
    other = tmp_path / "other"
    other.mkdir()
    with open_league(config(), other) as older:
        older.set_state("curriculum_level", "bt_static")  # a level no stage plays
    with pytest.raises(ValueError, match="curriculum level 'bt_static' .* is the opponent of no stage"):
        open_league(config(curriculum=LEVELS, bt=1.0), other)


def test_evaluation_matches_give_each_match_and_repeat_with_the_seed(networks):
    from envs.config import make_config
    from league.manager import evaluation_matches

    policy = build_policy(load_model_config("small"))
    arena = make_config({"map_size": [200.0, 160.0], "max_steps": 30})
    before = torch.get_rng_state()
    first = evaluation_matches(policy, arena, "bt_easy", matches=5, lanes=2, seed=3)
    assert torch.equal(torch.get_rng_state(), before)  # the run's own random stream is left alone
    assert len(first) == 5 and all(m.outcome in (-1, 0, 1) and 0 <= m.region < 8 and 0 < m.length <= 30 for m in first)
    assert {m.side_a for m in first} == {0, 1}
    assert evaluation_matches(policy, arena, "bt_easy", matches=5, lanes=2, seed=3) == first


@pytest.mark.parametrize("league, key", [
    (dict(source="league", curriculum=[CurriculumStage(opponent="bt_impossible")]), r"league.curriculum\[0\].opponent"),
    (dict(source="fixed", curriculum=LEVELS), "league.curriculum"),
    (dict(source="league", curriculum=LEVELS, bt=0.0), "league.bt"),
    (dict(source="league", curriculum_threshold=1.5), "league.curriculum_threshold"),
    (dict(source="league", eval_matches=0), "league.eval_matches"),
])
def test_a_bad_curriculum_setting_is_a_config_error_naming_its_key(league, key):
    from league.train.config import ConfigError, check

    cfg = TrainConfig(league=LeagueConfig(**league))
    with pytest.raises(ConfigError, match=rf"^{key}="):
        check(cfg)


def test_a_new_snapshot_starts_at_the_learners_online_rating_so_the_learner_stays_near_its_strength(tmp_path,
                                                                                                      networks):
    # a learner of constant true strength 1400; every 100 matches a snapshot (as strong), half the matches
    # against the snapshots and half against the anchored levels: starting the snapshots at 1000 held the
    # learner near 1200 after 4,000 matches
    import numpy as np

    from league.elo import BT_ANCHORS, expected_score

    cfg = config(snapshot_every=1, min_snapshots=0)
    store = open_league(cfg, tmp_path)
    manager = LeagueManager(cfg, tmp_path, store)
    rng = np.random.default_rng(0)
    ids = {name: store.player_id(name) for name in BT_ANCHORS}
    snapshots: list[str] = []
    for update in range(1, 41):
        batch = []
        for _ in range(100):
            if snapshots and rng.random() < 0.5:
                name = snapshots[rng.integers(len(snapshots))]
                p, kind = 0.5, SNAPSHOT
            else:
                name = list(BT_ANCHORS)[rng.integers(3)]
                p, kind = expected_score(1400.0, BT_ANCHORS[name]), BT
            u = rng.random()
            batch.append(match(kind, ids[name], 1 if u < p else -1))
        manager.on_matches(batch)
        manager.on_update(networks, counters(update))
        snapshots.append(f"snap-{update}")
        ids[snapshots[-1]] = store.player_id(snapshots[-1])
        assert store.player(snapshots[-1]).start_rating == store.player("learner").rating
    assert abs(store.player("learner").rating - 1400.0) < 80
    assert store.replayed_ratings() == {p.name: p.rating for p in store.players()}


def test_every_new_snapshot_plays_an_evaluation_round_against_each_bt_level_as_itself(tmp_path, networks):
    cfg = config(snapshot_eval_matches=4)
    store = open_league(cfg, tmp_path)
    evaluator = FakeEvaluator([1.0, 0.5, 0.0] * 2)
    manager = LeagueManager(cfg, tmp_path, store, evaluator)
    manager.on_update(networks, counters(2))
    scalars = manager.on_matches([])
    manager.on_update(networks, counters(4))
    assert evaluator.asked == ["bt_easy", "bt_medium", "bt_hard"] * 2
    rounds = store.matches(purpose="eval")
    assert [(m.player_a, m.player_b) for m in rounds[::4]] == [
        (s, b) for s in ("snap-2", "snap-4") for b in ("bt_easy", "bt_medium", "bt_hard")]
    assert all(m.version is None and m.frames in (512, 1024) for m in rounds)  # the snapshot's own games
    assert [m.score_a for m in rounds[:12]] == [1.0] * 4 + [1.0, 1.0, 0.0, 0.0] + [0.0] * 4
    assert "league/elo_fit_snapshot" in scalars and "league/elo_online_learner" in scalars


def test_the_bt_levels_are_calibrated_once_by_matches_between_them_around_one_anchor(tmp_path):
    from envs.config import make_config

    cfg = config(calibration_matches=2)
    cfg.env = make_config({"map_size": [200.0, 160.0], "max_steps": 30})
    store = open_league(cfg, tmp_path)
    levels = {p.name: p for p in store.players(kind="bt")}
    assert {n: p.anchored_rating for n, p in levels.items()} == {"bt_easy": None, "bt_medium": 1000.0,
                                                                 "bt_hard": None}
    assert levels["bt_easy"].start_rating == 800.0 and levels["bt_hard"].start_rating == 1200.0
    played = store.matches(purpose="calibration")
    assert sorted({(m.player_a, m.player_b) for m in played}) == [
        ("bt_easy", "bt_hard"), ("bt_easy", "bt_medium"), ("bt_medium", "bt_hard")]
    assert len(played) == 6 and store.published().matches == played[-1].id
    store.close()
    with open_league(cfg, tmp_path, resume_at=0) as again:  # a resume plays them no more
        assert again.matches(purpose="calibration") == played


def _run_updates(manager, store, networks, first, last):
    """Updates first..last of a league run: a snapshot every 2, four training matches each."""
    for update in range(first, last + 1):
        manager.on_update(networks, counters(update))
        ids = {p.name: store.player_id(p.name) for p in store.players()}
        batch = [match(BT, ids["bt_easy"], 1), match(MIRROR, ids["learner"], 0)]
        batch += [match(SNAPSHOT, ids[p.name], -1) for p in store.players(kind="snapshot")[-2:]]
        manager.on_matches(batch)


def test_a_resume_cuts_the_store_back_to_its_checkpoint_leaving_no_lost_branch(tmp_path, networks):
    cfg = config(curriculum=LEVELS, bt=1.0, eval_every=3, eval_matches=2)
    store = open_league(cfg, tmp_path)
    manager = LeagueManager(cfg, tmp_path, store, FakeEvaluator([1.0] * 10))
    _run_updates(manager, store, networks, 1, 4)  # the checkpoint of update 4 is written here
    kept = (store.players(), store.matches(), store.get_state("curriculum_stage"))
    _run_updates(manager, store, networks, 5, 7)  # snap-6, an evaluation round at update 6, then a kill
    assert store.player("snap-6") is not None and store.get_state("curriculum_stage") == 2
    store.close()
    store = open_league(cfg, tmp_path, resume_at=4)
    assert (store.players(), store.matches(), store.get_state("curriculum_stage")) == kept
    assert not (tmp_path / "snapshots" / "snap-6.pt").exists()
    assert store.published().facts == {"curriculum_stage": kept[2]}
    assert {p.name: p.rating for p in store.players()} == store.replayed_ratings()
    # the branch replayed from the checkpoint takes snap-6 anew, from its own weights
    manager = LeagueManager(cfg, tmp_path, store, FakeEvaluator([0.0] * 10))
    _run_updates(manager, store, networks, 5, 6)  # the checkpoint of update 6 is written here
    assert [p.name for p in store.players(kind="snapshot")] == ["snap-2", "snap-4", "snap-6"]
    assert len({m.seed for m in store.matches(purpose="eval")}) == len(store.matches(purpose="eval"))
    # killed again: a second resume finds the marks of this branch, not of the one cut off
    kept = (store.players(), store.matches())
    _run_updates(manager, store, networks, 7, 7)
    store.close()
    with open_league(cfg, tmp_path, resume_at=6) as store:
        assert (store.players(), store.matches()) == kept


def test_a_resume_before_any_checkpoint_keeps_only_the_league_as_first_published(tmp_path, networks):
    cfg = config()
    store = open_league(cfg, tmp_path)
    first = store.players()
    _run_updates(LeagueManager(cfg, tmp_path, store), store, networks, 1, 3)
    store.close()
    with open_league(cfg, tmp_path, resume_at=0) as store:
        assert store.players() == first and store.matches() == []


def test_a_snapshot_whose_file_is_truncated_is_retired_from_the_pool_with_a_warning(tmp_path, networks, caplog):
    cfg = config()
    store = open_league(cfg, tmp_path)
    manager = LeagueManager(cfg, tmp_path, store)
    manager.on_update(networks, counters(2))
    manager.on_update(networks, counters(4))
    manager.on_matches([])
    store.close()
    path = tmp_path / "snapshots" / "snap-2.pt"
    path.write_bytes(path.read_bytes()[:1000])
    with open_league(cfg, tmp_path, resume_at=4) as store:
        assert "snap-2.pt: unreadable" in store.player("snap-2").retired
        assert store.player("snap-4").retired is None
    assert any("snapshot snap-2 retired from the pool" in r.message for r in caplog.records)


def test_snapshot_paths_are_relative_to_the_run_so_a_moved_run_reads_its_own_files(tmp_path, networks):
    import shutil

    cfg = config()
    store = open_league(cfg, tmp_path / "run")
    LeagueManager(cfg, tmp_path / "run", store).on_update(networks, counters(2))
    store.close()
    shutil.move(tmp_path / "run", tmp_path / "moved")
    with open_league(cfg, tmp_path / "moved", resume_at=2) as store:
        record = store.player("snap-2")
        assert record.path == "snapshots/snap-2.pt" and record.retired is None
        assert store.file(record.path) == tmp_path / "moved" / "snapshots" / "snap-2.pt"
        assert cfg.league.store == str((tmp_path / "moved" / "league.db").resolve())


def test_calibration_plays_the_levels_as_training_does_without_the_nsrl_rules_when_opponents_lack_them(
        tmp_path, monkeypatch):
    import league.manager
    from league.match import MatchResults

    asked = []
    monkeypatch.setattr(league.manager, "play_matches",
                        lambda *a, opponent_nsrl=True, **k: asked.append(opponent_nsrl) or MatchResults())
    for opponent_nsrl in (True, False):
        asked.clear()
        run = tmp_path / str(opponent_nsrl)
        open_league(config(calibration_matches=2, opponent_nsrl=opponent_nsrl), run).close()
        assert asked == [opponent_nsrl] * 3


def test_a_second_run_of_the_same_arena_takes_its_calibration_from_the_cache(tmp_path, monkeypatch):
    import dataclasses

    import league.manager
    from envs.config import make_config

    played = []
    real = league.manager._play_calibration
    monkeypatch.setattr(league.manager, "_play_calibration", lambda *a: played.append(a) or real(*a))
    cfg = config(calibration_matches=2, calibration_cache=str(tmp_path / "cache"))
    cfg.env = make_config({"map_size": [200.0, 160.0], "max_steps": 30})
    with open_league(cfg, tmp_path / "first") as first:
        kept = [(m.player_a, m.player_b, m.score_a, m.seed) for m in first.matches(purpose="calibration")]
    with open_league(cfg, tmp_path / "second") as second:
        assert [(m.player_a, m.player_b, m.score_a, m.seed) for m in second.matches(purpose="calibration")] == kept
    assert len(played) == 1 and len(list((tmp_path / "cache").glob("*.json"))) == 1
    other = dataclasses.replace(cfg, env=make_config({"map_size": [200.0, 160.0], "max_steps": 31}))
    open_league(other, tmp_path / "third").close()  # another arena: played anew
    assert len(played) == 2 and len(list((tmp_path / "cache").glob("*.json"))) == 2


def test_evaluation_rounds_keep_the_replays_of_the_last_rounds_and_clip_one_into_tensorboard(tmp_path, networks):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from envs.config import make_config
    from league.manager import PolicyEvaluation
    from league.replay import Replay, resimulate
    from league.train.config import LoggerConfig

    cfg = config(curriculum=LEVELS, bt=1.0, eval_replays=2, eval_every=1, eval_matches=3)
    cfg.env = make_config({"map_size": [200.0, 160.0], "max_steps": 30})
    cfg.collector.lanes = 2
    cfg.logger = LoggerConfig(video_every=2)
    with open_league(cfg, tmp_path) as store:
        manager = LeagueManager(cfg, tmp_path, store)
        assert isinstance(manager.evaluator, PolicyEvaluation)
        for update in (1, 2, 3):
            manager.on_update(networks, counters(update))
            manager.on_matches([])
        rounds = sorted(p.name for p in (tmp_path / "replays").iterdir())
        assert len(rounds) == 2  # the last two rounds; the first one is gone
        evals = [m for m in store.matches(purpose="eval")]
    replays = sorted((tmp_path / "replays").glob("round-*/*.npz"))
    assert len(replays) >= 2 * 3  # every match of those rounds (a lane may finish one more)
    replay = Replay.load(replays[0])
    assert replay.meta["players"].count("learner") == 1 and replay.steps > 0
    assert replay.steps in {m.length for m in evals}
    again = resimulate(replay)  # the recorded actions replay to the same states
    assert (again.agents == replay.agents).all()
    # a clip at update 2 (video_every=2): one GIF image in the run's tensorboard
    events = EventAccumulator(str(tmp_path / "tensorboard"), size_guidance={"images": 0})
    events.Reload()
    assert events.Tags()["images"] == ["eval/match"]
    (clip,) = events.Images("eval/match")
    assert clip.encoded_image_string[:6] in (b"GIF87a", b"GIF89a") and clip.width == 480
