"""The curriculum of stages (league.train.config.CurriculumStage): evaluation rounds move it up and down a
stage, never below the highest floor reached; the stage is store state a resumed run keeps; the workers
play the published stage's opponent (its BT level with the stage's knob overrides) in its conditions (the
arena's reset options); bad stages are config errors naming their key."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from league.bt import load_level
from league.manager import LeagueManager, open_league
from league.match import LOSS, WIN, MatchOutcome
from league.matchmaking import curriculum_floor, next_curriculum_stage
from league.players import BTPlayer, RandomPlayer
from league.train.config import (CollectorConfig, ConfigError, CurriculumStage, LeagueConfig, TrainConfig, check,
                                 register_schema, to_train_config)
from league.matchmaking import BT, MIRROR, RANDOM, stage_level, stage_options, stage_player
from league.train.opponents import LeagueSource, Matchup
from models.config import load_model_config

MODEL = load_model_config("small")
NETWORKS = torch.nn.Linear(1, 1)
STAGES = [
    CurriculumStage(opponent="bt_static", spawn_distance=[10.0, 30.0], intel_ping_s=1.0, penalty_scale=0.0),
    CurriculumStage(opponent="bt_static", penalty_scale=0.25, floor=True),
    CurriculumStage(opponent="bt_easy", reaction_s=2.0, aim_error_deg=4.0, penalty_scale=0.5),
    CurriculumStage(opponent="bt_easy", floor=True),
    CurriculumStage(opponent="bt_medium"),
]
WEAK_EASY = "bt_easy[reaction_s=2,aim_error_deg=4]"  # stage 2's opponent in the store


def config(**league) -> TrainConfig:
    # 10 updates of 256 frames: an evaluation round every 2 updates
    league = {"curriculum": STAGES, "curriculum_threshold": 0.75, "curriculum_demote_below": 0.25,
              "eval_matches": 4, "latest_self": 0.0, "snapshots": 0.0, "bt": 1.0, "calibration_matches": 0,
              "snapshot_eval_matches": 0, "calibration_cache": None, **league}
    return TrainConfig(model=MODEL, league=LeagueConfig(source="league", **league),
                       collector=CollectorConfig(workers=1, lanes=4, steps_per_batch=64, total_frames=2560))


def counters(updates: int) -> SimpleNamespace:
    return SimpleNamespace(updates=updates, frames=256 * updates)


class ScriptedEvaluator:
    """Wins ``rates[i]`` of the i-th round's matches; remembers the stages it was asked to play."""

    def __init__(self, rates):
        self.rates, self.asked = list(rates), []

    def __call__(self, networks, stage, matches, seed):
        wins = round(self.rates[len(self.asked)] * matches)
        self.asked.append(stage)
        return [MatchOutcome(index=i, seed=seed + i, region=i % 8, players=("learner", stage.opponent), side_a=i % 2,
                             outcome=WIN if i < wins else LOSS, length=20, shots=(0, 0), hits=(0, 0))
                for i in range(matches)]


def rounds(manager: LeagueManager, first_update: int, n: int) -> list[tuple[int, float]]:
    """``n`` evaluation rounds (every other update): (the stage after each, its tensorboard win rate)."""
    out = []
    for update in range(first_update, first_update + 2 * n, 2):
        manager.on_update(NETWORKS, counters(update))  # snapshots too: weights of a stand-in
        scalars = manager.on_matches([])
        assert scalars["curriculum/stage"] == manager.stage
        assert manager.store.published().facts == {"curriculum_stage": manager.stage}
        out.append((manager.stage, scalars["curriculum/eval_win_rate"]))
    return out


def test_the_stage_moves_on_evaluation_rounds_and_never_below_the_floor_reached(tmp_path):
    store = open_league(config(), tmp_path)
    assert store.get_state("curriculum_stage") == 0 and store.published().facts == {"curriculum_stage": 0}
    # a weakened level plays as an unanchored player of its own; the real levels keep their anchors
    assert store.player(WEAK_EASY).kind == "bt" and store.player(WEAK_EASY).anchored_rating is None
    assert store.player(WEAK_EASY).meta == {"level": "bt_easy", "reaction_s": 2.0, "aim_error_deg": 4.0}
    assert store.player("bt_static").anchored_rating is None and store.player("bt_easy").anchored_rating == 800.0
    rates = [0.0, 1.0, 0.0, 0.5, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0]
    evaluator = ScriptedEvaluator(rates)
    manager = LeagueManager(config(), tmp_path, store, evaluator)
    assert manager.eval_every == 2
    played = rounds(manager, 2, len(rates))
    assert [rate for _, rate in played] == rates
    # 0 is the lowest stage; 1 a floor; 1.0 up, 0.0 down but not past the floor, 0.5 stays
    assert [stage for stage, _ in played] == [0, 1, 1, 1, 2, 1, 2, 3, 3, 4, 3, 3]
    assert [STAGES.index(stage) for stage in evaluator.asked] == [0, 0, 1, 1, 1, 2, 1, 2, 3, 3, 4, 3]
    evals = store.matches(purpose="eval")
    assert len(evals) == 4 * len(rates)
    assert [evals[4 * i].player_b for i in range(len(rates))] == [
        stage_player(stage)[0] for stage in evaluator.asked]
    assert {m.player_b for m in evals} == {"bt_static", WEAK_EASY, "bt_easy", "bt_medium"}


def test_without_demotion_a_losing_round_keeps_the_stage(tmp_path):
    store = open_league(config(curriculum_demote_below=0.0), tmp_path)
    manager = LeagueManager(config(curriculum_demote_below=0.0), tmp_path, store, ScriptedEvaluator([1.0, 1.0, 0.0]))
    assert [stage for stage, _ in rounds(manager, 2, 3)] == [1, 2, 2]


def test_a_resumed_run_keeps_the_stage_and_its_floor(tmp_path):
    store = open_league(config(), tmp_path)
    manager = LeagueManager(config(), tmp_path, store, ScriptedEvaluator([1.0, 1.0, 1.0]))
    assert [stage for stage, _ in rounds(manager, 2, 3)] == [1, 2, 3]
    store.close()
    store = open_league(config(), tmp_path)  # a new process: the store as it was
    assert store.get_state("curriculum_stage") == 3 and store.published().facts == {"curriculum_stage": 3}
    resumed = LeagueManager(config(), tmp_path, store, ScriptedEvaluator([0.0, 1.0, 0.0]))
    assert resumed.stage == 3 and resumed.level == "bt_easy"
    assert [stage for stage, _ in rounds(resumed, 8, 3)] == [3, 4, 3]  # stage 3 is the floor it reached
    store.close()


def test_the_promotion_rule():
    assert next_curriculum_stage(0, 3, 0.8, 32, threshold=0.8, min_games=32) == 1
    assert next_curriculum_stage(0, 3, 0.9, 31, threshold=0.8, min_games=32) == 0  # too few games
    assert next_curriculum_stage(2, 3, 1.0, 32, threshold=0.8, min_games=32) == 2  # the top
    assert next_curriculum_stage(2, 3, 0.1, 32, 0.8, 32, demote_below=0.2) == 1
    assert next_curriculum_stage(2, 3, 0.1, 32, 0.8, 32, demote_below=0.2, floor=2) == 2
    assert next_curriculum_stage(0, 3, 0.0, 32, 0.8, 32, demote_below=0.2) == 0
    assert next_curriculum_stage(2, 3, 0.0, 32, 0.8, 32) == 2  # demote_below 0: never
    floors = [False, False, True, False, True, False]
    assert [curriculum_floor(floors, i) for i in range(6)] == [0, 0, 2, 2, 4, 4]


# -- the workers -------------------------------------------------------------------------------------


def worker_source(store, **league) -> LeagueSource:
    return LeagueSource(dataclasses.replace(config(**league).league, store=str(store.path)), MODEL, decision_hz=10.0)


def test_a_worker_plays_the_published_stage_with_its_knobs_and_conditions(tmp_path):
    store = open_league(config(), tmp_path)
    worker = worker_source(store)
    rng = np.random.default_rng(0)
    first = [worker(lane, rng) for lane in range(4)]
    assert {(m.kind, m.opponent_id) for m in first} == {(BT, store.player_id("bt_static"))}
    assert all(m.options == {"spawn_distance": (10.0, 30.0), "intel_ping_s": 1.0, "penalty_scale": 0.0}
               for m in first)
    assert all(isinstance(m.player, BTPlayer) and m.player.level == load_level("bt_static") for m in first)
    store.set_state("curriculum_stage", 2)
    store.publish(1, curriculum_stage=2)
    weak = worker(0, rng)
    easy = load_level("bt_easy")
    assert (weak.kind, weak.opponent_id) == (BT, store.player_id(WEAK_EASY))
    assert weak.options == {"intel_ping_s": 0.0, "penalty_scale": 0.5}  # the arena's spawn distance
    level = weak.player.level
    assert (level.reaction_s, level.aim_error_deg) == (2.0, 4.0) and (easy.reaction_s, easy.aim_error_deg) != (2, 4)
    assert level.name == WEAK_EASY and level.max_turn_deg == easy.max_turn_deg and level.branches == easy.branches
    store.publish(2, curriculum_stage=3)
    real = worker(0, rng)
    assert real.opponent_id == store.player_id("bt_easy") and real.player.level == easy
    store.close()


def test_a_share_of_the_matches_rehearses_the_last_floor_stage_in_its_conditions(tmp_path):
    store = open_league(config(curriculum_review=0.25), tmp_path)
    worker = worker_source(store, curriculum_review=0.25)
    rng = np.random.default_rng(0)
    # stage 0 has no floor below it, and stage 1 is the first floor: nothing to rehearse yet
    for stage in (0, 1):
        store.publish(stage + 1, curriculum_stage=stage)
        assert {worker(lane % 4, rng).opponent_id for lane in range(64)} == {store.player_id(stage_player(STAGES[stage])[0])}
    store.publish(3, curriculum_stage=2)  # the weakened bt_easy: rehearses stage 1, the still target at the arena's spawns
    matchups = [worker(lane % 4, rng) for lane in range(400)]
    review = [m for m in matchups if m.opponent_id == store.player_id("bt_static")]
    assert {m.opponent_id for m in matchups} == {store.player_id("bt_static"), store.player_id(WEAK_EASY)}
    assert 0.18 < len(review) / len(matchups) < 0.32
    assert all(m.options == stage_options(STAGES[1]) and m.player.level == load_level("bt_static") for m in review)
    assert all(m.options == stage_options(STAGES[2]) for m in matchups if m not in review)
    store.publish(4, curriculum_stage=4)  # bt_medium rehearses bt_easy, the highest floor below it
    assert {worker(lane % 4, rng).opponent_id for lane in range(64)} == {store.player_id("bt_easy"),
                                                                           store.player_id("bt_medium")}
    # without the key, the current stage alone
    plain = worker_source(store)
    assert {plain(lane % 4, rng).opponent_id for lane in range(64)} == {store.player_id("bt_medium")}
    store.close()
    with pytest.raises(ConfigError, match=r"^league\.curriculum_review="):
        check(config(curriculum_review=1.0))


def test_mirror_matches_of_a_curriculum_carry_the_stage_conditions_and_random_is_an_opponent(tmp_path):
    stages = [CurriculumStage(opponent="random", spawn_distance=[15.0, 25.0], intel_ping_s=2.0, penalty_scale=0.0)]
    store = open_league(config(curriculum=stages, latest_self=0.5, bt=0.5), tmp_path)
    assert store.player("random").kind == "random"
    worker = worker_source(store, curriculum=stages, latest_self=0.5, bt=0.5)
    rng = np.random.default_rng(0)
    matchups = [worker(lane, rng) for lane in range(16)]
    assert {m.kind for m in matchups} == {MIRROR, RANDOM}
    assert all(isinstance(m.player, RandomPlayer) for m in matchups if m.kind == RANDOM)
    assert {m.opponent_id for m in matchups if m.kind == RANDOM} == {store.player_id("random")}
    assert all(m.options == {"spawn_distance": (15.0, 25.0), "intel_ping_s": 2.0, "penalty_scale": 0.0}
               for m in matchups)
    store.close()


def test_the_match_env_resets_the_arena_with_the_matchup_options():
    from envs.config import make_config
    from league.train.match_env import MatchEnv

    options = {"spawn_distance": (10.0, 20.0), "intel_ping_s": 1.0, "penalty_scale": 0.0}

    def source(lane, rng):
        return Matchup(BT, 0, BTPlayer("bt_static"), region=lane + 3, options=dict(options))

    env = MatchEnv(make_config({"map_size": [200.0, 160.0], "max_steps": 30}), 2, source, seed=0)
    resets = []
    for arena in env.pool.arenas:
        def record(seed=None, options=None, reset=arena.reset):
            # (league.match decides who gets the rules and whose depth image is drawn)
            resets.append({k: v for k, v in options.items() if k not in ("nsrl_agents", "depth_agents")})
            return reset(seed=seed, options=options)

        arena.reset = record
    env.reset()
    assert resets == [{**options, "region": 3}, {**options, "region": 4}]
    assert [playing.region for playing in env.pool.playing] == [3, 4]


def test_an_evaluation_round_plays_the_stage_and_repeats_with_the_seed():
    from envs.config import make_config
    from league.manager import evaluation_matches
    from models.policy import build_policy

    policy = build_policy(MODEL)
    arena = make_config({"map_size": [200.0, 160.0], "max_steps": 20})
    assert stage_level(STAGES[2]).reaction_s == 2.0
    assert stage_options(STAGES[2]) == {"intel_ping_s": 0.0, "penalty_scale": 0.5}
    first = evaluation_matches(policy, arena, STAGES[0], matches=3, lanes=2, seed=5)
    assert len(first) == 3 and all(0 < m.length <= 20 for m in first)
    assert evaluation_matches(policy, arena, STAGES[0], matches=3, lanes=2, seed=5) == first


# -- config --------------------------------------------------------------------------------------------

CONF = Path(__file__).resolve().parents[1] / "conf"
register_schema()
OmegaConf.register_new_resolver("resume_or", lambda resume, fresh: resume if resume else fresh, replace=True)


def _compose(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def test_the_learning_ladder_composes_into_stages():
    config = to_train_config(_compose("+experiment=quickstart"))
    g = config.league
    assert g.source == "league" and (g.latest_self, g.snapshots, g.bt) == (0.0, 0.0, 1.0)
    assert all(isinstance(s, CurriculumStage) for s in g.curriculum) and len(g.curriculum) == 11
    assert [s.opponent for s in g.curriculum] == ["bt_static"] * 6 + ["bt_easy"] * 3 + ["bt_medium", "bt_hard"]
    assert [i for i, s in enumerate(g.curriculum) if s.floor] == [5, 8]
    assert g.curriculum[0].spawn_distance == [10.0, 30.0] and g.curriculum[5].spawn_distance is None
    # pinged and unpinged stages alternate (always pinged, the policy learns to wait for the ping)
    assert [s.intel_ping_s for s in g.curriculum[:6]] == [2.0, 0.0, 10.0, 0.0, 10.0, 0.0]
    assert [s.penalty_scale for s in g.curriculum[:9]] == [0.0] * 5 + [0.25, 0.5, 0.5, 1.0]
    assert (g.curriculum[6].reaction_s, g.curriculum[6].aim_error_deg) == (2.0, 4.0)
    assert config.env.map_size == (200.0, 160.0) and config.env.max_steps == 600  # quickstart's arena
    # the setup benchmarks/learning.py measured (README): rehearsal of the last floor, async collection
    assert g.curriculum_review == 0.2
    assert config.algo.mode == "async" and (config.collector.workers, config.collector.lanes) == (1, 32)


@pytest.mark.parametrize("stage, key", [
    (dict(opponent="bt_impossible"), "opponent"),
    (dict(opponent="bt_easy", spawn_distance=[30.0, 10.0]), "spawn_distance"),
    (dict(opponent="bt_easy", spawn_distance=[0.0, 10.0]), "spawn_distance"),
    (dict(opponent="bt_easy", spawn_distance=[10.0]), "spawn_distance"),
    (dict(opponent="bt_easy", intel_ping_s=-1.0), "intel_ping_s"),
    (dict(opponent="bt_easy", intel_ping_s=math.inf), "intel_ping_s"),
    (dict(opponent="bt_easy", penalty_scale=1.5), "penalty_scale"),
    (dict(opponent="bt_easy", penalty_scale=-0.1), "penalty_scale"),
    (dict(opponent="bt_easy", reaction_s=-1.0), "reaction_s"),
    (dict(opponent="bt_easy", aim_error_deg=-2.0), "aim_error_deg"),
    (dict(opponent="bt_easy", aim_error_deg=math.nan), "aim_error_deg"),
    (dict(opponent="random", reaction_s=1.0), "reaction_s"),
])
def test_a_bad_stage_is_a_config_error_naming_its_key(stage, key):
    stages = [CurriculumStage(opponent="bt_static"), CurriculumStage(**stage)]
    with pytest.raises(ConfigError, match=rf"^league\.curriculum\[1\]\.{key}="):
        check(config(curriculum=stages))


def test_a_bad_stage_from_the_command_line_and_a_bad_demotion_rate_name_their_key():
    with pytest.raises(ConfigError, match=r"^league\.curriculum\[2\]\.penalty_scale="):
        to_train_config(_compose("+experiment=quickstart", "league.curriculum.2.penalty_scale=2.0"))
    with pytest.raises(ConfigError, match=r"^league\.curriculum_demote_below="):
        check(config(curriculum_demote_below=1.5))
