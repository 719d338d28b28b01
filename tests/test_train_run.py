"""The training program end to end (league/run.py): ``python -m league.run`` in a
subprocess at smoke scale: a finished run, a killed and resumed one, config errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from league.train.checkpoints import list_checkpoints, read_checkpoint
from models.config import load_model_config
from models.policy import build_policy

ROOT = Path(__file__).resolve().parents[1]
SMOKE_FRAMES, SMOKE_BATCH = 2560, 256  # conf/scale/smoke.yaml: 1 worker x 4 lanes x 64 steps
# The scalars of the issue, by tensorboard tag (per-head entropies, every reward term, ...).
REQUIRED_TAGS = (
    ["loss/loss_objective", "loss/loss_critic", "loss/loss_entropy", "loss/kl_approx", "loss/clip_fraction",
     "loss/explained_variance", "loss/grad_norm", "loss/learning_rate", "entropy/total",
     "speed/frames_per_s_collect", "speed/frames_per_s_learn", "speed/frames_per_s_total",
     "episode/return", "episode/length", "result/win_rate_mirror", "result/draw_rate_mirror",
     "result/loss_rate_mirror", "behaviour/navmesh_use", "behaviour/shots_per_match", "behaviour/hit_rate"]
    + [f"entropy/{h}" for h in ("fire", "gun_yaw", "gun_pitch", "move_type", "path_type", "motion", "posture",
                                "lean", "special")]
    + [f"episode/reward_{t}" for t in ("win", "lose", "draw", "navigation", "hit_dealt", "hit_taken",
                                       "blind_fire", "jitter", "posture_spam", "exposed_under_fire")])


def _command(*overrides: str) -> list[str]:
    return [sys.executable, "-m", "league.run", *overrides]


def _run(*overrides: str, timeout: float = 240) -> tuple[int, str]:
    """Exit code and everything printed (hydra logs to stdout, errors go to stderr)."""
    result = subprocess.run(_command(*overrides), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, timeout=timeout)
    return result.returncode, result.stdout


def _scalars(run_dir: Path, tag: str) -> list[tuple[int, float]]:
    events = EventAccumulator(str(run_dir / "tensorboard"))
    events.Reload()
    return [(e.step, e.value) for e in events.Scalars(tag)]


def test_the_smoke_experiment_runs_to_the_end_with_tensorboard_its_config_and_hparams_and_a_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    code, output = _run("+experiment=smoke", f"hydra.run.dir={run_dir}")
    assert code == 0, output[-3000:]
    events = EventAccumulator(str(run_dir / "tensorboard"))
    events.Reload()
    missing = sorted(set(REQUIRED_TAGS) - set(events.Tags()["scalars"]))
    assert not missing, missing
    config_text = events.Tensors("config/text_summary")[0].tensor_proto.string_val[0].decode()
    assert "    collector:\n      workers: 1\n      lanes: 4\n" in config_text  # the run's config, as a code block
    hparams = events.PluginTagToContent("hparams")
    assert {"_hparams_/experiment", "_hparams_/session_start_info"} <= set(hparams)
    assert b"hparams/win_rate_mirror" in hparams["_hparams_/experiment"]  # final win rates are its metrics
    assert b"clip_epsilon" in hparams["_hparams_/session_start_info"]
    assert [s for s, _ in _scalars(run_dir, "progress/updates")][-1] == SMOKE_FRAMES
    state = read_checkpoint(list_checkpoints(run_dir / "checkpoints")[-1])
    assert state["counters"]["frames"] == SMOKE_FRAMES
    assert (run_dir / "config.yaml").is_file()


def test_a_killed_run_resumes_past_a_corrupt_checkpoint_with_no_step_lost_or_repeated(tmp_path):
    run_dir = tmp_path / "run"
    checkpoints = run_dir / "checkpoints"
    # a checkpoint after nearly every update, so two exist well before the last of the ten however fast the
    # machine runs (with one a second, a fast hour finished the run first)
    first = subprocess.Popen(_command("+experiment=smoke", "model=small", "logger.checkpoint_seconds=0.05",
                                      f"hydra.run.dir={run_dir}"), cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 180
    while len(list_checkpoints(checkpoints)) < 2 and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(first.pid, signal.SIGKILL)  # the learner and its collector worker, mid-run
    first.wait()
    saved = list_checkpoints(checkpoints)
    assert len(saved) >= 2 and read_checkpoint(saved[-1])["counters"]["frames"] < SMOKE_FRAMES
    fallback = read_checkpoint(saved[-2])["counters"]
    saved[-1].write_bytes(saved[-1].read_bytes()[:1000])  # the newest checkpoint is corrupt

    code, output = _run(f"resume={run_dir}")
    assert code == 0, output[-3000:]
    assert f"{saved[-1].name} is unreadable" in output and "falling back" in output
    assert f"resumed from {saved[-2]} at {fallback['frames']} frames, update {fallback['updates']}" in output
    updates = _scalars(run_dir, "progress/updates")
    assert [s for s, _ in updates] == list(range(SMOKE_BATCH, SMOKE_FRAMES + 1, SMOKE_BATCH))
    assert [v for _, v in updates] == list(range(1, SMOKE_FRAMES // SMOKE_BATCH + 1))
    final = read_checkpoint(list_checkpoints(checkpoints)[-1])
    assert final["counters"]["frames"] == SMOKE_FRAMES and final["counters"]["updates"] == 10
    build_policy(load_model_config("small")).networks.load_state_dict(final["networks"])

    code, output = _run(f"resume={run_dir}", "collector.lanes=8")
    assert code != 0
    assert "collector.lanes: run has 4, command line gives 8" in output


def test_sigterm_to_the_whole_process_group_stops_within_seconds_with_a_checkpoint(tmp_path):
    """As a Ctrl-C, ``kill -TERM -PGID`` or a job scheduler does: the workers die with the learner's update
    in progress (8 epochs make that the likely moment), and the learner must not wait for them."""
    run_dir, log = tmp_path / "run", tmp_path / "out.txt"
    with log.open("w") as out:
        run = subprocess.Popen(_command("+experiment=smoke", "model=small", "collector.workers=2", "algo.epochs=8",
                                        f"hydra.run.dir={run_dir}"), cwd=ROOT, stdout=out, stderr=subprocess.STDOUT,
                               start_new_session=True)
        deadline = time.monotonic() + 120
        while "update 2," not in log.read_text() and run.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(0.5)
        os.killpg(run.pid, signal.SIGTERM)
        start = time.monotonic()
        assert run.wait(timeout=60) == 0
        assert time.monotonic() - start < 20
    output = log.read_text()
    assert "stopping after this update" in output and "stopped at" in output and "did not acknowledge" not in output
    assert f"python -m league.run resume={run_dir}   # continue where it stopped" in output
    last = read_checkpoint(list_checkpoints(run_dir / "checkpoints")[-1])["counters"]
    assert 2 <= last["updates"] < SMOKE_FRAMES // (2 * SMOKE_BATCH)  # two workers: batches of 512
    assert _scalars(run_dir, "progress/updates")[-1] == (last["frames"], float(last["updates"]))


@pytest.mark.parametrize("override,message", [
    ("algo.clip_epsilom=0.1", "algo has no key `clip_epsilom` (did you mean `clip_epsilon`?)"),
    ("collector.lanes=many", "full_key: collector.lanes"),
])
def test_a_bad_key_or_type_stops_the_run_at_start_naming_it(tmp_path, override, message):
    code, output = _run("+experiment=smoke", override, f"hydra.run.dir={tmp_path / 'run'}", timeout=60)
    assert code != 0
    assert message in output
    assert not (tmp_path / "run" / "checkpoints").exists()


@pytest.mark.slow
def test_a_worker_that_fails_at_start_ends_the_run_with_its_error_never_a_hang(tmp_path):
    # a truncated snapshot as a fixed opponent: the worker raises while building its env; the run used to
    # print the traceback and never exit (the weight scheme's queues deadlocked at interpreter exit)
    good = tmp_path / "good.pt"
    from models.snapshots import save_policy_weights

    save_policy_weights(build_policy(load_model_config("default")).networks, good)
    bad = tmp_path / "snap-7.pt"
    bad.write_bytes(good.read_bytes()[:4096])
    code, out = _run("scale=smoke", "logger.progress_bar=false", f"hydra.run.dir={tmp_path / 'run'}",
                     f"league.opponents=[{{kind: snapshot, name: {bad}, weight: 1.0}}]", timeout=180)
    assert code != 0 and f"policy snapshot {bad}" in out
