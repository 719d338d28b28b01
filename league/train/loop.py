"""The training loop: collect a batch of matches, learn from it, log, checkpoint.

Read top to bottom, :func:`train` is the whole algorithm:

    restore the newest checkpoint of the run directory (on resume), else load init_from's weights (if any)
    loop until collector.total_frames:
        collect     a batch of [lanes, steps] matches, the opponents inside the workers
                    (algo.mode=async: the workers go on collecting while the learner learns)
        prepare     rewards over the running return std, GAE (async: V-trace) and the learner's sequences
                    (league.train.ppo.learner_sequences)
        learn       PPO epochs over minibatches of whole sequences
        sync        the new weights to the collector's workers
        log         tensorboard scalars, console progress, finished matches
        checkpoint  every logger.checkpoint_seconds (flushing the log first)
    checkpoint at exit (also when asked to stop: see ``stop``; the last update's weights then stay here)
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import torch

from league.train.checkpoints import list_checkpoints, load_latest, save_checkpoint
from league.train.collection import batches, make_collector
from league.train.config import TrainConfig
from league.train.metrics import TrainingMatch, Speed, TrainingLog, finished_matches
from league.train.ppo import PPOLearner, learner_sequences
from models.policy import build_policy

log = logging.getLogger(__name__)


@dataclass
class Counters:
    """Where a run stands; saved in every checkpoint."""

    frames: int = 0  # env steps collected (one step of one match)
    updates: int = 0  # PPO updates done (one per batch)
    samples: int = 0  # learner steps trained on
    matches: int = 0  # training matches finished
    seconds: float = 0.0  # wall time spent in the loop, over every session of the run


class TrainingRun:
    """A run's policy, learner and counters, and their checkpoint state."""

    def __init__(self, config: TrainConfig):
        self.config = config
        torch.manual_seed(config.seed)
        self.policy = build_policy(config.model)
        self.device = torch.device(config.device)
        if self.device.type == "cpu":
            self.acting = self.policy  # collection reads the learner's own CPU weights
        else:
            self.acting = build_policy(config.model)  # a CPU copy for collection, refreshed after each update
            self.policy.networks.to(self.device)
        self.actor = self.acting.acting()
        self.learner = PPOLearner(self.policy, config.algo, torch.Generator().manual_seed(config.seed))
        self.counters = Counters()

    def state_dict(self) -> dict:
        return {"networks": {k: v.cpu() for k, v in self.policy.networks.state_dict().items()},
                "learner": self.learner.state_dict(), "counters": asdict(self.counters),
                "rng": {"torch": torch.get_rng_state()}}

    def load_state_dict(self, state: dict) -> None:
        self.policy.networks.load_state_dict(state["networks"])
        self.learner.load_state_dict(state["learner"])
        self.counters = Counters(**state["counters"])
        torch.set_rng_state(state["rng"]["torch"])
        self.sync_acting_weights()

    def sync_acting_weights(self) -> None:
        if self.acting is not self.policy:
            self.acting.networks.load_state_dict(self.policy.networks.state_dict())


@contextlib.contextmanager
def _threads(count: int):
    """Run the block with ``count`` torch threads."""
    before = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def policy_lag(data, pushed: int) -> float:
    """Updates between the weights that acted a batch and the learner's, averaged over its frames.

    ``pushed``: weight updates sent to the workers so far; a frame's ``"policy_version"`` counts those
    its worker had applied. No tag (collection in the learner process): no lag.
    """
    version = data.get("policy_version", None)
    return 0.0 if version is None else float(pushed - version.double().mean())


SESSION_SEED = 1_000_003  # apart from 7919 * updates for any run shorter than 126 updates per session


def collection_seed(seed: int, updates: int, session: int) -> int:
    """The collector's seed of a session of the run that starts at ``updates`` (session 0: a fresh run)."""
    return seed + 7919 * updates + SESSION_SEED * session


def next_session(run_dir: Path) -> int:
    """How many sessions of the run started before this one (``RUN_DIR/sessions``, a line each), and
    count this one."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / "sessions"
    earlier = len(path.read_text().splitlines()) if path.is_file() else 0
    with open(path, "a") as f:
        f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')}\n")
    return earlier


def _shutdown(collector) -> None:
    """Stop the collector's workers; ones already gone (a Ctrl-C reaches them too) are no error."""
    try:
        collector.shutdown()
    except Exception as err:  # noqa: BLE001 - any failure here must not hide the run's own outcome
        log.warning("collector shutdown: %s", err)


def train(config: TrainConfig, run_dir: Path, resume: bool = False,
          on_matches: Callable[[list[TrainingMatch]], dict[str, float] | None] | None = None,
          stop: threading.Event | None = None,
          on_update: Callable[[torch.nn.Module, Counters], None] | None = None) -> Counters:
    """Train until ``collector.total_frames``; with ``resume``, continue from the run's newest checkpoint.

    ``on_matches`` receives each batch's finished matches (the league
    records them) and may return scalars ``{tag: value}`` for tensorboard,
    written at the update's frames; ``on_update`` is called after each update, before
    ``on_matches``, with the policy's networks and the counters (the league
    takes snapshots). Setting ``stop`` (from a signal handler, say) ends the run
    after the update in progress, with a checkpoint. Returns the final counters.
    """
    stop = stop if stop is not None else threading.Event()
    checkpoints = run_dir / "checkpoints"
    if not resume and list_checkpoints(checkpoints):
        raise FileExistsError(f"{run_dir} already holds checkpoints: continue it with resume={run_dir}")
    learner_threads = config.threads or os.cpu_count() or 1
    torch.set_num_threads(learner_threads)
    run = TrainingRun(config)
    restored = load_latest(checkpoints) if resume else None
    if restored is not None:
        run.load_state_dict(restored[0])
        log.info("resumed from %s at %d frames, update %d", restored[1], run.counters.frames, run.counters.updates)
    elif resume:
        log.warning("%s has no checkpoint yet: starting the run from the beginning", checkpoints)
    if restored is None and config.init_from is not None:
        from league.runs import find_weights
        from models.snapshots import load_policy_weights

        weights = find_weights(config.init_from)
        load_policy_weights(run.policy.networks, weights.path)
        run.sync_acting_weights()
        log.info("weights from %s (init_from); optimizer and counters start fresh", weights.path)
    counters = run.counters
    total = config.collector.total_frames
    # Steps are frames; the checkpoint's own update logged at its frames, so purge only what came after.
    training_log = TrainingLog(run_dir, total, config.logger.tensorboard, config.logger.progress_bar,
                               config.logger.console_every, purge_step=counters.frames + 1 if restored else None,
                               start_frames=counters.frames)
    training_log.describe(config)
    # The workers are seeded by the update they start at and by the session (every start of the run
    # counts one), so two resumes from one checkpoint never replay the same match seeds.
    start_updates = counters.updates
    collector = make_collector(config, run.actor, seed=collection_seed(config.seed, start_updates,
                                                                       next_session(run_dir)))
    collect_threads = 1 if config.collector.workers == 0 else learner_threads
    synchronous = config.algo.mode == "sync"
    pushed = 0  # weight updates sent to this collector's workers (their "policy_version" counts the same)
    last_saved, last_save_time = counters.updates, time.monotonic()
    try:
        stream = batches(collector)
        time_limit_s = 60.0 * config.time_limit_minutes or float("inf")
        while counters.frames < total and counters.seconds < time_limit_s and not stop.is_set():
            start = time.perf_counter()
            try:
                with _threads(collect_threads):
                    data = next(stream)
            except RuntimeError:
                if stop.is_set():  # a Ctrl-C reaches the collector's workers too: they are gone
                    break
                raise
            collected = time.perf_counter()
            # Async batches were acted by older weights: V-trace re-scores them with the learner's policy.
            sequences = learner_sequences(data, run.acting if synchronous else run.policy, config.algo,
                                          returns=run.learner.returns)  # scales the rewards (normalize_returns)
            stats = run.learner.update(sequences, progress=counters.frames / total)
            run.sync_acting_weights()
            lag = policy_lag(data, pushed)
            # Not when stopping: a Ctrl-C has reached the workers too, and each dead one would be waited for
            # (TorchRL's weight-sync timeout, 60 s a worker); the run ends after this update anyway.
            if config.collector.workers > 0 and not stop.is_set():
                collector.update_policy_weights_(run.actor)
                pushed += 1
            learned = time.perf_counter()
            frames = data.numel()
            # acted by the weights of update start_updates + the tag (workers), or by the current ones
            matches = finished_matches(data, version=counters.updates, version_offset=start_updates)
            counters.frames += frames
            counters.updates += 1
            counters.samples += stats.samples
            counters.matches += len(matches)
            speed = Speed(collect=frames / (collected - start), learn=frames / (learned - collected),
                          total=frames / (learned - start))
            training_log.update(counters.frames, counters.updates, stats, speed, matches)
            training_log.scalar("speed/policy_lag", lag, counters.frames)
            if on_update is not None:
                on_update(run.policy.networks, counters)
            if on_matches is not None:
                for tag, value in (on_matches(matches) or {}).items():
                    training_log.scalar(tag, value, counters.frames)
            counters.seconds += time.perf_counter() - start  # the league's hooks (evaluation rounds) included
            if time.monotonic() - last_save_time >= config.logger.checkpoint_seconds:
                training_log.flush()
                save_checkpoint(checkpoints, run.state_dict(), counters.updates, config.logger.keep_checkpoints)
                last_saved, last_save_time = counters.updates, time.monotonic()
    finally:
        if counters.updates > last_saved:
            training_log.flush()
            path = save_checkpoint(checkpoints, run.state_dict(), counters.updates, config.logger.keep_checkpoints)
            log.info("checkpoint %s at %d frames", path, counters.frames)
        training_log.close()
        _shutdown(collector)
    if stop.is_set():
        log.warning("stopped at %d frames, update %d", counters.frames, counters.updates)
        return counters
    log.info("done: %d frames, %d updates, %d matches in %.0f s", counters.frames, counters.updates,
             counters.matches, counters.seconds)
    return counters
