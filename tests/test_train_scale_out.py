"""Scaling out (league/train/collection.py): the asynchronous mode end to end,
killed and resumed, and the Ray backend on a local 2-CPU cluster that the run
starts and stops, recording its matches in the league store."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import time

import pytest

from league.train.checkpoints import list_checkpoints, read_checkpoint

# The program in a subprocess, as tests/test_train_run.py runs it.
from test_train_run import ROOT, SMOKE_BATCH, SMOKE_FRAMES, _command, _run, _scalars


def test_an_async_run_logs_policy_lag_and_resumes_after_a_kill(tmp_path):
    run_dir = tmp_path / "run"
    first = subprocess.Popen(_command("+experiment=smoke", "algo=impala", "model=small", "logger.checkpoint_seconds=1",
                                      f"hydra.run.dir={run_dir}"), cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 180
    while not list_checkpoints(run_dir / "checkpoints") and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(first.pid, signal.SIGKILL)  # the learner and its worker, collecting ahead
    first.wait()
    saved = read_checkpoint(list_checkpoints(run_dir / "checkpoints")[-1])["counters"]
    assert 0 < saved["frames"] < SMOKE_FRAMES

    code, output = _run(f"resume={run_dir}")
    assert code == 0, output[-3000:]
    assert f"at {saved['frames']} frames, update {saved['updates']}" in output
    updates = _scalars(run_dir, "progress/updates")
    assert [s for s, _ in updates] == list(range(SMOKE_BATCH, SMOKE_FRAMES + 1, SMOKE_BATCH))
    lag = [v for _, v in _scalars(run_dir, "speed/policy_lag")]
    assert len(lag) == SMOKE_FRAMES // SMOKE_BATCH and all(v >= 0 for v in lag)
    # The worker collects while the learner learns: some batches were acted by older weights.
    assert max(lag) > 0


def _raylets() -> int:
    found = subprocess.run(["pgrep", "-f", "ray/core/src/ray/raylet"], stdout=subprocess.PIPE, text=True)
    return len(found.stdout.split())


def test_async_workers_run_at_the_niceness_asked_and_the_learner_at_its_own():
    """collector.worker_nice lowers the workers' priority only: two async workers then take the cycles the
    learner leaves (README, "Speed"), and the learner is never slowed by them."""
    from envs import make_config
    from league.train.collection import make_collector
    from league.train.config import AlgoConfig, CollectorConfig, TrainConfig
    from models.config import load_model_config
    from models.policy import build_policy

    config = TrainConfig(env=make_config(map_size=(200.0, 160.0), max_steps=20), model=load_model_config("small"),
                         algo=AlgoConfig(mode="async"),
                         collector=CollectorConfig(workers=2, lanes=2, steps_per_batch=8, worker_nice=3))
    learner_nice = os.getpriority(os.PRIO_PROCESS, 0)
    collector = make_collector(config, build_policy(config.model).acting(), seed=0)
    try:
        assert next(iter(collector)).numel() == 2 * 8
        workers = [process.pid for process in collector.procs]
        assert len(workers) == 2
        assert [os.getpriority(os.PRIO_PROCESS, pid) for pid in workers] == [learner_nice + 3] * 2
        assert os.getpriority(os.PRIO_PROCESS, 0) == learner_nice
    finally:
        collector.shutdown()


def test_a_ray_run_on_a_local_cluster_records_its_matches_and_stops_the_cluster(tmp_path):
    pytest.importorskip("ray", reason="collector=ray needs Ray: pip install -e '.[ray]'")
    run_dir = tmp_path / "run"
    before = _raylets()
    # the small arena: what is tested is the Ray backend, not the map (the paper's map doubled the time)
    code, output = _run("+experiment=selfplay", "scale=smoke", "env=small", "collector=ray", "collector.workers=2",
                        "collector.ray_num_cpus=2", f"hydra.run.dir={run_dir}")
    assert code == 0, output[-3000:]
    assert "Started a local Ray instance" in output
    final = read_checkpoint(list_checkpoints(run_dir / "checkpoints")[-1])["counters"]
    assert final["frames"] == SMOKE_FRAMES and final["matches"] > 0
    with sqlite3.connect(run_dir / "league.db") as db:
        recorded = db.execute("SELECT COUNT(*) FROM matches").fetchone()[0]
    assert recorded > 0
    assert _raylets() == before  # the run's local cluster is gone
