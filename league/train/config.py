"""The typed schema of the training program's config (``conf/``).

Hydra composes ``conf/config.yaml`` onto :class:`TrainConfig`, registered in
hydra's ``ConfigStore`` as ``train_schema``: every group is typed by its
dataclass (``env`` by ``envs.config.ArenaConfig``, ``model`` by
``models.config.ModelConfig``, the others below), so a misspelt key or a
value of the wrong type stops the run at start with hydra's message naming
the key. :func:`to_train_config` then turns the composed config into these
dataclasses and checks what types cannot say (ranges, names of opponents,
files), raising :class:`ConfigError` naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from envs.config import ArenaConfig, make_config
from models.config import ModelConfig
from league.bt import load_level
from league.elo import BT_ANCHORS
from league.matchmaking import OpponentMix
from league.train.opponents import OPPONENT_KINDS, SOURCES


class ConfigError(ValueError):
    """A config value the schema's types accept but the program cannot run with; the message names the key."""


@dataclass
class AlgoConfig:
    """Recurrent PPO with clipping and GAE (``conf/algo/*.yaml``)."""

    gamma: float = 0.995  # discount per decision (10 Hz: a horizon of about 20 s)
    gae_lambda: float = 0.95  # GAE's bias/variance trade-off
    clip_epsilon: float = 0.2  # PPO's ratio clip
    entropy_coeff: float = 0.01  # weight of the entropy bonus (sum over the nine heads)
    critic_coeff: float = 0.5  # weight of the value loss
    loss_critic_type: str = "smooth_l1"  # value loss: l1, l2 or smooth_l1
    epochs: int = 2  # passes over each batch
    minibatch_size: int = 2048  # learner steps per minibatch, in whole sequences
    sequence_length: int = 32  # steps per training sequence; the LSTM restarts from the stored state at its start
    normalize_advantage: bool = True  # standardise advantages over each batch's learner steps
    lr: float = 3.0e-4  # Adam's learning rate at the start
    lr_schedule: str = "linear"  # constant, linear or cosine, from lr to lr_final over total_frames
    lr_final: float = 3.0e-5
    adam_eps: float = 1.0e-5
    max_grad_norm: float = 0.5  # gradient clipping by global norm
    shared_trunk: bool = True  # the critic reads the actor's LSTM features (one trunk pass); false: its own pass
    # sync: on-policy PPO, collection waits for learning; async (IMPALA-style): collection runs ahead of
    # learning on the previous weights and V-trace corrects the gap (league.train.ppo)
    mode: str = "sync"
    vtrace_rho_clip: float = 1.0  # V-trace's clip of the importance weight in the TD target (rho bar)
    vtrace_c_clip: float = 1.0  # ... and in the trace (c bar)


@dataclass
class CollectorConfig:
    """How matches are played for training (``conf/collector/*.yaml``)."""

    workers: int = 2  # collector worker processes (TorchRL, synchronous); 0 collects in the learner process
    lanes: int = 16  # matches each worker plays side by side (one batched env)
    steps_per_batch: int = 128  # steps of every lane per batch (TrainConfig.frames_per_batch)
    total_frames: int = 200_000_000  # env steps (frames) of the whole run; a frame is one step of one match
    # process: worker processes on this machine; ray: TorchRL's RayCollector, one Ray actor per worker
    backend: str = "process"
    # ray: the cluster to join ("auto": the one this machine belongs to, "ray://HOST:10001": a remote
    # head); null starts a local Ray instance of ray_num_cpus CPUs for the run and stops it at the end
    ray_address: Optional[str] = None
    ray_num_cpus: int = 0  # CPUs of the local Ray instance; 0: every core of this machine
    ray_cpus_per_worker: float = 1.0  # CPUs Ray reserves for each worker


@dataclass
class OpponentEntry:
    """One kind of opponent and how often it is drawn."""

    kind: str = "mirror"  # mirror (the learner on both seats), random, bt or snapshot
    name: str = ""  # bt: a level of conf/bt/ (bt_easy, ...); snapshot: a policy weights file
    weight: float = 1.0  # relative frequency of this opponent


@dataclass
class LeagueConfig:
    """Who the learner plays (``conf/league/*.yaml``); the league issue adds matchmaking here."""

    source: str = "fixed"  # the OpponentSource class in league.train.opponents.SOURCES
    opponents: List[OpponentEntry] = field(default_factory=lambda: [OpponentEntry()])
    regions: Optional[List[int]] = None  # spawn regions drawn uniformly per match; null: the env config's
    # the env's NSRL rules (env.nsrl) apply to the opponent too; false: to the learner's seat only, so that a
    # BT opponent plays the same whether the learner has the rules or not (nsrl_vs_rl)
    opponent_nsrl: bool = True
    # source league (league.train.opponents.LeagueSource): matchmaking over RUN_DIR/league.db
    store: Optional[str] = None  # the league database; league/run.py sets it to RUN_DIR/league.db
    latest_self: float = 0.35  # share of mirror matches against the current weights
    snapshots: float = 0.45  # share of matches against past snapshots (PFSP)
    bt: float = 0.2  # share of matches against the BT levels (PFSP)
    pfsp_weighting: str = "hard"  # league.matchmaking.PFSP_WEIGHTINGS: hard, variance, linear, uniform
    region_mode: str = "hard"  # hard: regions where the learner wins least more often; uniform
    snapshot_every: int = 100  # updates between snapshots of the learner (source league) ...
    min_snapshots: int = 4  # ... fewer when the run is short: at least this many snapshots per run
    # fixed-BT curriculum (source league): the BT share plays one level at a time, in this order, moving
    # up when the learner's win rate on evaluation matches against it reaches curriculum_threshold
    curriculum: List[str] = field(default_factory=list)  # BT levels, e.g. [bt_easy, bt_medium, bt_hard]; []: none
    curriculum_threshold: float = 0.7  # evaluation win rate (wins / matches) that moves the level up
    eval_every: int = 50  # updates between evaluation rounds against the current level ...
    min_evaluations: int = 4  # ... fewer when the run is short: at least this many rounds per run
    eval_matches: int = 32  # matches per evaluation round (recorded with purpose eval)


@dataclass
class LoggerConfig:
    """What the run writes besides the weights (``conf/logger/*.yaml``)."""

    tensorboard: bool = True  # scalars under RUN_DIR/tensorboard
    progress_bar: bool = True  # a live bar on a terminal (a line per update elsewhere)
    console_every: int = 10  # updates between console lines when there is no terminal
    checkpoint_seconds: float = 600.0  # seconds between checkpoints (and one at exit)
    keep_checkpoints: int = 3  # newest checkpoints kept; older ones are deleted


@dataclass
class PaperConfig:
    """Measurements of the paper's experiments (``+experiment=nsrl_vs_rl``, ``league/experiments/``);
    unused by plain training runs. Sizes shrink with ``scale`` like the rest."""

    curve_points: int = 6  # snapshots of each arm, evenly over training, in the win-rate curve (plus the start)
    eval_matches: int = 64  # evaluation matches against the BT per point of the curve
    eval_lanes: int = 16  # evaluation matches played side by side (one policy batch)
    coverage_matches: int = 32  # matches with spawns anywhere on the map for the heat maps
    coverage_max_steps: int = 3000  # their timeout in decisions (3000: 5 minutes)
    range_distances: List[float] = field(default_factory=lambda: [10.0, 25.0, 50.0])  # metres to the target
    range_episodes: int = 4  # shooting-range episodes per distance
    range_steps: int = 200  # decisions per shooting-range episode


@dataclass
class TrainConfig:
    """The whole run: ``python -m league.run`` composes this."""

    env: ArenaConfig = field(default_factory=ArenaConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    league: LeagueConfig = field(default_factory=LeagueConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    paper: PaperConfig = field(default_factory=PaperConfig)
    experiment: str = "default"  # the experiment's name (set by conf/experiment/*.yaml)
    scale: str = "full"  # the scale preset's name (set by conf/scale/*.yaml)
    seed: int = 0  # seeds the network's initialisation, the minibatch order and every worker's matches
    device: str = "cpu"  # where the learner trains: cpu, cuda or cuda:N (collection always runs on the CPU)
    # Torch threads of the learner process; 0: one per CPU core. One by default: the network's ops are
    # small, and a second thread on a core another process uses slows PPO several times over.
    threads: int = 1
    resume: Optional[str] = None  # a run directory to continue (its own config is used)

    @property
    def frames_per_batch(self) -> int:
        """Frames of one update: every worker's lanes in sync mode; in async mode each batch is one
        worker's (the others go on collecting)."""
        c = self.collector
        workers = max(c.workers, 1) if self.algo.mode == "sync" else 1
        return workers * c.lanes * c.steps_per_batch


def register_schema() -> None:
    """Register ``train_schema`` (the base of ``conf/config.yaml``) in hydra's ConfigStore."""
    ConfigStore.instance().store(name="train_schema", node=TrainConfig)


def _need(ok: bool, key: str, value: Any, expected: str) -> None:
    if not ok:
        raise ConfigError(f"{key}={value!r}: expected {expected}")


def to_train_config(cfg: DictConfig | dict) -> TrainConfig:
    """The composed config as a checked :class:`TrainConfig`; a bad value raises ConfigError naming its key."""
    plain = cfg if isinstance(cfg, dict) else OmegaConf.to_container(cfg, resolve=True)
    try:  # hydra's "+key=value" adds keys past the schema: merging plain values onto it again catches them
        merged = OmegaConf.merge(OmegaConf.structured(TrainConfig), plain)
    except OmegaConfBaseException as err:
        raise ConfigError(" ".join(str(err).split())) from None
    values = OmegaConf.to_container(merged, resolve=True)
    try:
        arena = make_config(values.pop("env"))
        model = ModelConfig(**values.pop("model"))
    except ValueError as err:
        raise ConfigError(str(err)) from None
    league = values.pop("league")
    league["opponents"] = [OpponentEntry(**entry) for entry in league["opponents"]]
    config = TrainConfig(env=arena, model=model, algo=AlgoConfig(**values.pop("algo")),
                         collector=CollectorConfig(**values.pop("collector")), league=LeagueConfig(**league),
                         logger=LoggerConfig(**values.pop("logger")), paper=PaperConfig(**values.pop("paper")),
                         **values)
    check(config)
    return config


def check(config: TrainConfig) -> None:
    """Ranges and names the types cannot express."""
    a, c, g, lg = config.algo, config.collector, config.league, config.logger
    for key in ("gamma", "gae_lambda"):
        _need(0.0 < getattr(a, key) <= 1.0, f"algo.{key}", getattr(a, key), "in (0, 1]")
    _need(a.clip_epsilon > 0, "algo.clip_epsilon", a.clip_epsilon, "> 0")
    _need(a.loss_critic_type in ("l1", "l2", "smooth_l1"), "algo.loss_critic_type", a.loss_critic_type,
          "l1, l2 or smooth_l1")
    _need(a.epochs >= 1, "algo.epochs", a.epochs, ">= 1")
    _need(a.sequence_length >= 1, "algo.sequence_length", a.sequence_length, ">= 1")
    _need(a.minibatch_size >= a.sequence_length and a.minibatch_size % a.sequence_length == 0,
          "algo.minibatch_size", a.minibatch_size, f"a multiple of algo.sequence_length ({a.sequence_length})")
    _need(a.lr > 0 and a.lr_final >= 0, "algo.lr", (a.lr, a.lr_final), "lr > 0 and lr_final >= 0")
    _need(a.lr_schedule in ("constant", "linear", "cosine"), "algo.lr_schedule", a.lr_schedule,
          "constant, linear or cosine")
    _need(a.max_grad_norm > 0, "algo.max_grad_norm", a.max_grad_norm, "> 0")
    _need(a.mode in ("sync", "async"), "algo.mode", a.mode, "sync or async")
    _need(a.vtrace_rho_clip > 0 and a.vtrace_c_clip > 0, "algo.vtrace_rho_clip", (a.vtrace_rho_clip, a.vtrace_c_clip),
          "both V-trace clips > 0")
    _need(a.mode == "sync" or c.workers >= 1, "collector.workers", c.workers,
          ">= 1 with algo.mode=async (collection runs ahead in worker processes)")
    _need(c.workers >= 0, "collector.workers", c.workers, ">= 0 (0: collect in the learner process)")
    _need(c.lanes >= 1, "collector.lanes", c.lanes, ">= 1")
    _need(c.steps_per_batch >= 1, "collector.steps_per_batch", c.steps_per_batch, ">= 1")
    _need(c.backend in ("process", "ray"), "collector.backend", c.backend, "process or ray")
    if c.backend == "ray":
        _need(c.workers >= 1, "collector.workers", c.workers, ">= 1 with collector.backend=ray")
        _need(c.ray_num_cpus >= 0 and c.ray_cpus_per_worker > 0, "collector.ray_num_cpus",
              (c.ray_num_cpus, c.ray_cpus_per_worker), "ray_num_cpus >= 0 and ray_cpus_per_worker > 0")
        try:
            import ray  # noqa: F401 - an optional extra
        except ImportError:
            raise ConfigError("collector.backend='ray' needs Ray: pip install -e '.[ray]'") from None
    _need(c.total_frames >= config.frames_per_batch, "collector.total_frames", c.total_frames,
          f"at least one batch ({config.frames_per_batch} frames)")
    _need(g.source in SOURCES, "league.source", g.source, f"one of {sorted(SOURCES)}")
    _need(len(g.opponents) >= 1, "league.opponents", g.opponents, "at least one opponent")
    for i, entry in enumerate(g.opponents):
        key = f"league.opponents[{i}]"
        _need(entry.kind in OPPONENT_KINDS, f"{key}.kind", entry.kind, f"one of {list(OPPONENT_KINDS)}")
        _need(entry.weight > 0, f"{key}.weight", entry.weight, "> 0")
        if entry.kind == "bt":
            try:
                load_level(entry.name)
            except ValueError as err:
                raise ConfigError(f"{key}.name={entry.name!r}: {err}") from None
        if entry.kind == "snapshot":
            _need(Path(entry.name).is_file(), f"{key}.name", entry.name, "an existing policy weights file")
    _need(g.region_mode in ("hard", "uniform"), "league.region_mode", g.region_mode, "hard or uniform")
    _need(g.snapshot_every >= 1, "league.snapshot_every", g.snapshot_every, ">= 1")
    _need(g.min_snapshots >= 0, "league.min_snapshots", g.min_snapshots, ">= 0")
    if g.curriculum:
        _need(g.source == "league", "league.curriculum", g.curriculum, "[] unless league.source=league")
        _need(all(level in BT_ANCHORS for level in g.curriculum) and len(set(g.curriculum)) == len(g.curriculum),
              "league.curriculum", g.curriculum, f"distinct BT levels of the league, from {list(BT_ANCHORS)}")
        _need(g.bt > 0, "league.bt", g.bt, "> 0 with a curriculum (its share plays the current level)")
    _need(0.0 <= g.curriculum_threshold <= 1.0, "league.curriculum_threshold", g.curriculum_threshold, "in [0, 1]")
    _need(g.eval_every >= 1, "league.eval_every", g.eval_every, ">= 1")
    _need(g.min_evaluations >= 0, "league.min_evaluations", g.min_evaluations, ">= 0")
    _need(g.eval_matches >= 1, "league.eval_matches", g.eval_matches, ">= 1")
    try:
        OpponentMix(g.latest_self, g.snapshots, g.bt, g.pfsp_weighting)
    except ValueError as err:
        raise ConfigError(f"league mix: {err}") from None
    if g.regions is not None:
        _need(len(g.regions) > 0 and all(0 <= r < 8 for r in g.regions), "league.regions", g.regions,
              "null or a non-empty list of spawn regions 0..7")
    _need(lg.checkpoint_seconds > 0, "logger.checkpoint_seconds", lg.checkpoint_seconds, "> 0")
    _need(lg.keep_checkpoints >= 2, "logger.keep_checkpoints", lg.keep_checkpoints,
          ">= 2 (a corrupt newest checkpoint falls back to the previous one)")
    _need(lg.console_every >= 1, "logger.console_every", lg.console_every, ">= 1")
    pp = config.paper
    for key in ("curve_points", "eval_matches", "eval_lanes", "coverage_matches", "coverage_max_steps",
                "range_episodes", "range_steps"):
        _need(getattr(pp, key) >= 1, f"paper.{key}", getattr(pp, key), ">= 1")
    _need(len(pp.range_distances) > 0 and all(d > 0 for d in pp.range_distances), "paper.range_distances",
          pp.range_distances, "a non-empty list of distances > 0 metres")
    _need(config.threads >= 0, "threads", config.threads, ">= 0")
    _need(config.device == "cpu" or config.device.startswith("cuda"), "device", config.device,
          "cpu, cuda or cuda:N")
    if config.device.startswith("cuda"):
        import torch

        _need(torch.cuda.is_available(), "device", config.device,
              "a CUDA device, but torch sees none here (device=cpu trains on the CPU)")
