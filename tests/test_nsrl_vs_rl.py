"""The nsrl_vs_rl experiment (league/experiments/nsrl_vs_rl.py): two arms trained one after the
other, each a normal resumable run, then measured; a resume continues the arm in progress."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import league.experiments.nsrl_vs_rl as experiment
from league.train.checkpoints import list_checkpoints, read_checkpoint
from league.train.config import ConfigError, register_schema, to_train_config
from league.train.loop import Counters

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ("winrate.png", "coverage.png", "bullets.png")
register_schema()
OmegaConf.register_new_resolver("resume_or", lambda resume, fresh: resume if resume else fresh, replace=True)
# smaller than scale=smoke: two updates of 256 frames per arm, short matches, in the test's process
TINY = ["collector.workers=0", "collector.total_frames=512", "env.max_steps=60", "paper.eval_matches=4",
        "paper.eval_lanes=4", "paper.coverage_matches=2", "paper.coverage_max_steps=60", "paper.range_episodes=1",
        "paper.range_steps=30", "logger.progress_bar=false", "logger.tensorboard=false"]


def _config(*overrides: str):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return to_train_config(compose(config_name="config",
                                       overrides=["+experiment=nsrl_vs_rl", "scale=smoke", *overrides]))


def _frames(arm_dir: Path) -> int:
    return read_checkpoint(list_checkpoints(arm_dir / "checkpoints")[-1])["counters"]["frames"]


def test_the_arms_differ_only_in_the_nsrl_rules():
    config = _config()
    nsrl, rl = experiment.arm_config_of(config, "nsrl"), experiment.arm_config_of(config, "rl")
    assert (nsrl.env.nsrl.navmesh, nsrl.env.nsrl.shooting_rules) == (True, True)
    assert (rl.env.nsrl.navmesh, rl.env.nsrl.shooting_rules) == (False, False)
    rl.env.nsrl = nsrl.env.nsrl
    assert rl.env == nsrl.env and rl.league == nsrl.league and rl.collector == nsrl.collector
    assert rl.seed == nsrl.seed and rl.model == nsrl.model and rl.algo == nsrl.algo
    assert experiment._opponent_level(rl) == "bt_easy"  # the last stage of the ladder both arms climb
    assert [stage.opponent for stage in rl.league.curriculum][::8] == ["bt_static", "bt_easy"]
    assert experiment._opponent_level(_config("league=bt_easy")) == "bt_easy"  # or one fixed level


def test_a_timed_arm_keeps_its_curve_points_by_the_clock_and_its_final_weights(tmp_path):
    """Under time_limit_minutes the curve's snapshots are taken as the minutes pass, the last from
    the arm's final checkpoint; a resumed arm drops what the killed session took after its checkpoint."""
    config = _config("time_limit_minutes=10", "paper.curve_points=4", "collector.total_frames=1000000000")
    networks = experiment.build_policy(config.model).networks
    take = experiment._snapshotter(config, tmp_path)
    (tmp_path / "snapshots").mkdir()
    fpb = config.frames_per_batch
    for update, seconds in enumerate([0, 100, 160, 200, 299, 310, 450, 599], start=1):
        take(networks, Counters(frames=update * fpb, updates=update, seconds=seconds))
    assert [f // fpb for f, _ in experiment.snapshots(tmp_path)] == [3, 6, 7]  # 150 s, 300 s, 450 s passed
    take = experiment._snapshotter(config, tmp_path)  # resumed from the checkpoint at update 5
    for update, seconds in [(6, 290), (7, 320), (8, 460)]:
        take(networks, Counters(frames=update * fpb, updates=update, seconds=seconds))
    assert [f // fpb for f, _ in experiment.snapshots(tmp_path)] == [3, 7, 8]


def test_an_opponent_that_is_not_one_bt_level_is_a_config_error(caplog):
    config = _config("league=mixed")
    with pytest.raises(ConfigError, match="nsrl_vs_rl expects league.source=fixed with one opponent of kind bt"):
        experiment.run(config, Path("/nonexistent"))


@pytest.fixture(scope="module")
def resumed_run(tmp_path_factory):
    """A tiny run stopped after the second arm's first update, then resumed to the end:
    (run directory, config, the nsrl arm's checkpoints when stopped, frames of both when stopped,
    figures present when stopped, the resumed run's results)."""
    run_dir = tmp_path_factory.mktemp("nsrl_vs_rl")
    config = _config(*TINY)
    stop = threading.Event()
    snapshotter = experiment._snapshotter

    def stop_in_the_rl_arm(arm_config, arm_dir):
        take = snapshotter(arm_config, arm_dir)

        def on_update(networks, counters):
            take(networks, counters)
            if arm_dir.name == "rl":  # like a SIGTERM after the second arm's first update
                stop.set()
        return on_update

    experiment._snapshotter = stop_in_the_rl_arm
    try:
        stopped = experiment.run(config, run_dir, stop)
    finally:
        experiment._snapshotter = snapshotter
    assert stopped is None
    frames = (_frames(run_dir / "nsrl"), _frames(run_dir / "rl"))
    checkpoints = list_checkpoints(run_dir / "nsrl" / "checkpoints")
    figures = [name for name in FIGURES if (run_dir / name).exists()]
    results = experiment.run(config, run_dir, threading.Event())
    return run_dir, config, checkpoints, frames, figures, results


def test_a_stopped_run_resumes_the_arm_in_progress_then_measures(resumed_run):
    run_dir, config, nsrl_checkpoints, frames_when_stopped, figures_when_stopped, results = resumed_run
    assert frames_when_stopped == (512, 256) and figures_when_stopped == []
    assert list_checkpoints(run_dir / "nsrl" / "checkpoints") == nsrl_checkpoints  # not trained again
    assert _frames(run_dir / "rl") == 512
    for arm in ("nsrl", "rl"):
        assert [f for f, _ in experiment.snapshots(run_dir / arm)] == [0, 256, 512]
        assert [c["frames"] for c in results["arms"][arm]["winrate"]] == [0, 256, 512]
        assert all(c["matches"] == 4 for c in results["arms"][arm]["winrate"])
        assert results["arms"][arm]["coverage"]["matches"] == 2
        assert set(results["arms"][arm]["range"]) == {"10", "40"}
    for name in FIGURES:
        assert (run_dir / name).stat().st_size > 10_000
    assert json.loads((run_dir / "results.json").read_text())["arms"]["rl"]["rules"] is False
    assert "| win rate, trained |" in (run_dir / "results.md").read_text()


def test_measuring_the_arms_in_two_processes_gives_the_same_numbers(resumed_run):
    run_dir, config, _, _, _, results = resumed_run
    rounds = {arm: json.loads((run_dir / arm / "measurements" / "range.json").read_text())["rounds"]
              for arm in ("nsrl", "rl")}
    for arm in ("nsrl", "rl"):
        shutil.rmtree(run_dir / arm / "measurements")
    config.collector.workers = 2  # two cores for training: both arms are measured side by side
    again = experiment.measure_arms(config, run_dir, "bt_easy", threading.Event())
    for arm in ("nsrl", "rl"):
        assert [c["wins"] for c in again[arm]["curve"]] == [c["wins"] for c in results["arms"][arm]["winrate"]]
        assert [c["mean_length"] for c in again[arm]["curve"]] == [
            c["mean_length"] for c in results["arms"][arm]["winrate"]]
        assert again[arm]["coverage"]["steps"] == results["arms"][arm]["coverage"]["steps"]
        assert again[arm]["range"]["rounds"] == rounds[arm]


@pytest.mark.slow
def test_a_smoke_run_writes_the_three_figures_the_results_and_tensorboard_images(tmp_path):
    run_dir = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "league.run", "+experiment=nsrl_vs_rl", "scale=smoke",
                             f"hydra.run.dir={run_dir}"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:]
    for name in FIGURES:
        assert (run_dir / name).stat().st_size > 10_000
    results = json.loads((run_dir / "results.json").read_text())
    assert set(results["arms"]) == {"nsrl", "rl"} and results["budget"] == "2,560 frames per arm"
    assert all(results["arms"][arm]["frames"] == 2560 for arm in ("nsrl", "rl"))
    for arm in ("nsrl", "rl"):  # each arm is a normal run: python -m league.evaluate RUN_DIR/ARM works on it
        assert (run_dir / arm / "config.yaml").is_file() and _frames(run_dir / arm) == 2560
    events = EventAccumulator(str(run_dir / "tensorboard"))
    events.Reload()
    assert {f"nsrl_vs_rl/{n}" for n in ("winrate", "coverage", "bullets")} <= set(events.Tags()["images"])
    assert "nsrl_vs_rl/win_rate_nsrl" in events.Tags()["scalars"]
