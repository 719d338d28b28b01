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

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from envs.config import ArenaConfig, bad_value, make_config
from envs.spaces import HEAD_NAMES
from models.config import ModelConfig
from league.bt import load_level
from league.matchmaking import PFSP_WEIGHTINGS


class ConfigError(ValueError):
    """A config value the schema's types accept but the program cannot run with; the message names the key."""


@dataclass
class AlgoConfig:
    """Recurrent PPO with clipping (``conf/algo/*.yaml``): asynchronous with V-trace by default, or synchronous
    with GAE (``mode``; ``conf/algo/ppo.yaml``)."""

    gamma: float = 0.995  # discount per decision (10 Hz: a horizon of about 20 s)
    gae_lambda: float = 0.95  # GAE's bias/variance trade-off
    clip_epsilon: float = 0.2  # PPO's ratio clip
    entropy_coeff: float = 0.01  # base weight of the entropy bonus, per head (see entropy_head_coeffs)
    # Multipliers of entropy_coeff by head name (envs.spaces.HEAD_NAMES), 1 for a head not named: the bonus is
    # sum_h entropy_coeff * entropy_head_coeffs[h] * H_h, averaged over the learner's steps. A command-line
    # override merges into this dict (algo.entropy_head_coeffs.lean=2); set a head to 1.0 to drop its multiplier.
    entropy_head_coeffs: Dict[str, float] = field(default_factory=lambda: {"fire": 3.0})
    # Each head's entropy H_h divided by log(its legal values at that step), 0 where only one is legal: every head's
    # bonus is on the same 0..1 scale, so a 2-value head (fire) is not drowned out by 17-value ones (motion)
    entropy_normalized: bool = True
    critic_coeff: float = 0.5  # weight of the value loss
    loss_critic_type: str = "smooth_l1"  # value loss: l1, l2 or smooth_l1
    # passes over each batch; one in async mode: with collection running alongside, the learner is the
    # bottleneck, and a second pass over older data buys less than a fresh batch (conf/algo/ppo.yaml: 2)
    epochs: int = 1
    minibatch_size: int = 2048  # learner steps per minibatch, in whole sequences
    sequence_length: int = 32  # steps per training sequence; the LSTM restarts from the stored state at its start
    # Advantage standardisation over the learner's steps: minibatch (each minibatch's valid steps, as CleanRL,
    # SB3 and Sample Factory do), batch (the whole batch, once) or none
    advantage_norm: str = "minibatch"
    # Divide rewards by a running std of the discounted return (Gymnasium's NormalizeReward, SB3's VecNormalize),
    # so the critic regresses returns of order 1 (league.train.ppo.ReturnNormalizer, saved in checkpoints)
    normalize_returns: bool = True
    lr: float = 3.0e-4  # Adam's learning rate at the start
    lr_schedule: str = "linear"  # constant, linear or cosine, from lr to lr_final over total_frames
    lr_final: float = 3.0e-5
    adam_eps: float = 1.0e-5
    max_grad_norm: float = 0.5  # gradient clipping by global norm
    shared_trunk: bool = True  # the critic reads the actor's LSTM features (one trunk pass); false: its own pass
    # async (IMPALA-style): collection runs ahead of learning on the previous weights and V-trace corrects
    # the gap (league.train.ppo); sync: on-policy PPO with GAE, collection waits for learning. Async with two
    # niced workers (CollectorConfig) learned as fast as sync on the paper's map on 2 cores, collecting 1.4-1.5
    # times the frames (README, "Which mode learns fastest")
    mode: str = "async"
    vtrace_rho_clip: float = 1.0  # V-trace's clip of the importance weight in the TD target (rho bar)
    vtrace_c_clip: float = 1.0  # ... and in the trace (c bar)
    # V-trace's lambda: each trace weight is lambda * min(c bar, pi/mu), so that on policy the value targets
    # are the TD(lambda) returns GAE gives with gae_lambda = lambda; 1: IMPALA's, the lambda = 1 returns of
    # 5-minute matches, which the critic fitted poorly on the paper's map (1% against bt_easy after 25
    # minutes of selfplay, against 63.5% with 0.95)
    vtrace_lambda: float = 0.95


@dataclass
class CollectorConfig:
    """How matches are played for training (``conf/collector/*.yaml``)."""

    # collector worker processes (TorchRL); 0 collects in the learner process (algo.mode=sync only). Two, with
    # algo.mode=async: the learner runs on one core and they share both (worker_nice)
    workers: int = 2
    lanes: int = 32  # matches each worker plays side by side (one batched env); an async batch is one worker's
    steps_per_batch: int = 128  # steps of every lane per batch (TrainConfig.frames_per_batch)
    # added to the niceness of each worker process (process backend): with more workers than the cores
    # the learner leaves free, the learner then runs first and the workers take the time it waits
    worker_nice: int = 10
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
class CurriculumStage:
    """One stage of the league's curriculum (``league.curriculum``): the opponent of its training and
    evaluation matches and the conditions they are played in."""

    opponent: str  # a BT level of conf/bt/ (bt_static, bt_easy, bt_medium, bt_hard) or random
    spawn_distance: Optional[List[float]] = None  # [min, max] metres between the spawn points; null: the arena's
    intel_ping_s: float = 0.0  # the opponent's position is revealed to both sides every this many seconds; 0: never
    penalty_scale: float = 1.0  # times the human-like penalty reward terms; 0: off, phased in as the agent wins
    reaction_s: Optional[float] = None  # overrides the BT level's knob of that name (league.bt.levels.BTLevel)
    aim_error_deg: Optional[float] = None  # ... and this one; null: the level's own
    floor: bool = False  # once reached, the curriculum never goes back below this stage


@dataclass
class LeagueConfig:
    """Who the learner plays (``conf/league/*.yaml``): a fixed mix of opponents (source fixed) or
    matchmaking over the run's league store (source league: the shares, PFSP and curriculum keys below)."""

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
    # curriculum (source league): the BT share plays one stage's opponent at a time, in its conditions, in
    # this order, moving up when the learner's win rate on evaluation matches of the stage reaches
    # curriculum_threshold and down when it falls below curriculum_demote_below
    curriculum: List[CurriculumStage] = field(default_factory=list)  # e.g. [{opponent: bt_easy}, ...]; []: none
    curriculum_threshold: float = 0.7  # evaluation win rate (wins / matches) that moves the stage up
    curriculum_demote_below: float = 0.0  # evaluation win rate below which it moves down (to its floor); 0: never
    # share of the current stage's matches played at the last floor stage below it instead (its opponent, in
    # its conditions), so that moving on does not unlearn it (matchmaking.review_stage); 0: none
    curriculum_review: float = 0.0
    eval_every: int = 50  # updates between evaluation rounds of the current stage ...
    min_evaluations: int = 4  # ... fewer when the run is short: at least this many rounds per run
    eval_matches: int = 32  # matches per evaluation round (recorded with purpose eval)
    eval_replays: int = 3  # evaluation rounds whose replays a run keeps (RUN_DIR/replays, league.watch); 0: none
    # ratings (source league): every new snapshot plays this many matches against each BT level (0: none)
    snapshot_eval_matches: int = 16
    # matches per pair of BT levels played once per run before training, in its arena: the levels' ratings
    # around the one anchored level (league.elo.ANCHOR); 0: the fixed anchors of league.elo.BT_ANCHORS
    calibration_matches: int = 32
    # calibration results shared by runs of one arena, BT code and setting (a file per key); null: none
    calibration_cache: Optional[str] = "~/.cache/arena-league/calibration"
    pfsp_decay: float = 0.99  # PFSP's win rates: each older match against an opponent weighs this much less


@dataclass
class LoggerConfig:
    """What the run writes besides the weights (``conf/logger/*.yaml``)."""

    tensorboard: bool = True  # scalars under RUN_DIR/tensorboard
    progress_bar: bool = True  # a live bar on a terminal (a line per update elsewhere)
    console_every: int = 10  # updates between console lines when there is no terminal
    checkpoint_seconds: float = 600.0  # seconds between checkpoints (and one at exit)
    keep_checkpoints: int = 3  # newest checkpoints kept; older ones are deleted
    video_every: int = 50  # updates between evaluation clips in tensorboard (a league run's rounds); 0: none


@dataclass
class PaperConfig:
    """Measurements of the paper's experiments (``+experiment=nsrl_vs_rl``, ``league/experiments/``);
    unused by plain training runs. Sizes shrink with ``scale`` like the rest."""

    curve_points: int = 6  # snapshots of each arm, evenly over training, in the win-rate curve (plus the start)
    eval_matches: int = 64  # evaluation matches against the BT per point of the curve
    eval_lanes: int = 16  # evaluation matches played side by side (one policy batch)
    replays: bool = False  # keep the curve's evaluation matches as replays (ARM/measurements/replays-<frames>/)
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
    # Stop (with a checkpoint) once the training loop has run this many minutes over all sessions of the
    # run, whatever collector.total_frames says; 0: no limit. benchmarks/learning.py measures by it.
    time_limit_minutes: float = 0.0
    resume: Optional[str] = None  # a run directory to continue (its own config is used)
    # Trained weights to start a new run from (ML-Agents' --initialize-from): a run directory (its newest
    # checkpoint), a checkpoint or a snapshot of the same network sizes; the optimizer and counters start fresh
    init_from: Optional[str] = None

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
        raise ConfigError(bad_value(key, value, expected))


def to_train_config(cfg: DictConfig | dict, checked: bool = True) -> TrainConfig:
    """The composed config as a checked :class:`TrainConfig`; a bad value raises ConfigError naming its key.
    ``checked=False`` leaves out the range checks (a resume's command line, checked against its run's config)."""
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
    league["curriculum"] = [CurriculumStage(**stage) for stage in league["curriculum"]]
    config = TrainConfig(env=arena, model=model, algo=AlgoConfig(**values.pop("algo")),
                         collector=CollectorConfig(**values.pop("collector")), league=LeagueConfig(**league),
                         logger=LoggerConfig(**values.pop("logger")), paper=PaperConfig(**values.pop("paper")),
                         **values)
    if checked:
        check(config)
    return config


def _check_stage(stage: CurriculumStage, key: str) -> None:
    """One curriculum stage: its opponent, conditions and knob overrides."""
    from league.matchmaking import RANDOM_OPPONENT, STAGE_KNOBS  # torch: see check()

    def finite(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    if stage.opponent != RANDOM_OPPONENT:
        try:
            base = load_level(stage.opponent)
        except ValueError as err:
            expected = f"{RANDOM_OPPONENT} or a BT level ({err})"
            raise ConfigError(bad_value(f"{key}.opponent", stage.opponent, expected)) from None
    d = stage.spawn_distance
    _need(d is None or (len(d) == 2 and all(finite(v) for v in d) and 0 < d[0] <= d[1]), f"{key}.spawn_distance",
          d, "null (the arena's) or [min, max] metres with 0 < min <= max")
    _need(finite(stage.intel_ping_s) and stage.intel_ping_s >= 0, f"{key}.intel_ping_s", stage.intel_ping_s,
          ">= 0 seconds (0: never)")
    _need(finite(stage.penalty_scale) and 0 <= stage.penalty_scale <= 1, f"{key}.penalty_scale", stage.penalty_scale,
          "in [0, 1]")
    for knob in STAGE_KNOBS:
        value = getattr(stage, knob)
        if value is None:
            continue
        _need(stage.opponent != RANDOM_OPPONENT, f"{key}.{knob}", value, f"null with opponent {RANDOM_OPPONENT}")
        _need(finite(value), f"{key}.{knob}", value, "a finite number or null (the level's own)")
        try:
            dataclasses.replace(base, **{knob: float(value)}).validate()
        except ValueError as err:
            raise ConfigError(bad_value(f"{key}.{knob}", value, f"a value the level accepts ({err})")) from None


def check(config: TrainConfig) -> None:
    """Ranges and names the types cannot express."""
    # Imported here, not at the top: the opponents module brings torch, and the schema alone (the training
    # program's check of its command line, its --help) should not wait for it.
    from league.matchmaking import OPPONENT_KINDS
    from league.train.opponents import SOURCES

    a, c, g, lg = config.algo, config.collector, config.league, config.logger
    for key in ("gamma", "gae_lambda"):
        _need(0.0 < getattr(a, key) <= 1.0, f"algo.{key}", getattr(a, key), "in (0, 1]")
    _need(a.clip_epsilon > 0, "algo.clip_epsilon", a.clip_epsilon, "> 0")
    _need(a.entropy_coeff >= 0, "algo.entropy_coeff", a.entropy_coeff, ">= 0")
    _need(set(a.entropy_head_coeffs) <= set(HEAD_NAMES) and all(v >= 0 for v in a.entropy_head_coeffs.values()),
          "algo.entropy_head_coeffs", a.entropy_head_coeffs, f"multipliers >= 0 of heads among {list(HEAD_NAMES)}")
    _need(a.advantage_norm in ("batch", "minibatch", "none"), "algo.advantage_norm", a.advantage_norm,
          "batch, minibatch or none")
    _need(a.loss_critic_type in ("l1", "l2", "smooth_l1"), "algo.loss_critic_type", a.loss_critic_type,
          "l1, l2 or smooth_l1")
    _need(a.epochs >= 1, "algo.epochs", a.epochs, ">= 1")
    _need(a.sequence_length >= 1, "algo.sequence_length", a.sequence_length, ">= 1")
    _need(a.minibatch_size >= a.sequence_length and a.minibatch_size % a.sequence_length == 0,
          "algo.minibatch_size", a.minibatch_size, f"a multiple of algo.sequence_length ({a.sequence_length})")
    _need(a.lr > 0, "algo.lr", a.lr, "> 0")
    _need(a.lr_final >= 0, "algo.lr_final", a.lr_final, ">= 0")
    _need(a.lr_schedule in ("constant", "linear", "cosine"), "algo.lr_schedule", a.lr_schedule,
          "constant, linear or cosine")
    _need(a.max_grad_norm > 0, "algo.max_grad_norm", a.max_grad_norm, "> 0")
    _need(a.mode in ("sync", "async"), "algo.mode", a.mode, "sync or async")
    for key in ("vtrace_rho_clip", "vtrace_c_clip"):
        _need(getattr(a, key) > 0, f"algo.{key}", getattr(a, key), "> 0")
    _need(0 < a.vtrace_lambda <= 1, "algo.vtrace_lambda", a.vtrace_lambda, "in (0, 1]")
    _need(a.mode == "sync" or c.workers >= 1, "collector.workers", c.workers,
          ">= 1 with algo.mode=async (collection runs ahead in worker processes; 0 needs algo=ppo)")
    _need(c.workers >= 0, "collector.workers", c.workers, ">= 0 (0: collect in the learner process)")
    _need(c.lanes >= 1, "collector.lanes", c.lanes, ">= 1")
    _need(c.steps_per_batch >= 1, "collector.steps_per_batch", c.steps_per_batch, ">= 1")
    _need(0 <= c.worker_nice <= 19, "collector.worker_nice", c.worker_nice, "in [0, 19] (a niceness increment)")
    _need(c.backend in ("process", "ray"), "collector.backend", c.backend, "process or ray")
    if c.backend == "ray":
        _need(c.workers >= 1, "collector.workers", c.workers, ">= 1 with collector.backend=ray")
        _need(c.ray_num_cpus >= 0, "collector.ray_num_cpus", c.ray_num_cpus, ">= 0 (0: every core)")
        _need(c.ray_cpus_per_worker > 0, "collector.ray_cpus_per_worker", c.ray_cpus_per_worker, "> 0")
        try:
            import ray  # noqa: F401 - an optional extra
        except ImportError:
            raise ConfigError(bad_value("collector.backend", c.backend, "Ray installed: pip install -e '.[ray]'")) \
                from None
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
                raise ConfigError(bad_value(f"{key}.name", entry.name, f"a BT level ({err})")) from None
        if entry.kind == "snapshot":
            _need(Path(entry.name).is_file(), f"{key}.name", entry.name, "an existing policy weights file")
    _need(g.region_mode in ("hard", "uniform"), "league.region_mode", g.region_mode, "hard or uniform")
    _need(g.snapshot_every >= 1, "league.snapshot_every", g.snapshot_every, ">= 1")
    _need(g.min_snapshots >= 0, "league.min_snapshots", g.min_snapshots, ">= 0")
    if g.curriculum:
        _need(g.source == "league", "league.curriculum", g.curriculum, "[] unless league.source=league")
        _need(g.bt > 0, "league.bt", g.bt, "> 0 with a curriculum (its share plays the current stage)")
    for i, stage in enumerate(g.curriculum):
        _check_stage(stage, f"league.curriculum[{i}]")
    _need(0.0 <= g.curriculum_threshold <= 1.0, "league.curriculum_threshold", g.curriculum_threshold, "in [0, 1]")
    _need(0.0 <= g.curriculum_demote_below <= 1.0, "league.curriculum_demote_below", g.curriculum_demote_below,
          "in [0, 1] (0: never)")
    _need(0.0 <= g.curriculum_review < 1.0, "league.curriculum_review", g.curriculum_review,
          "in [0, 1) (a share of the current stage's matches; 0: none)")
    _need(g.eval_every >= 1, "league.eval_every", g.eval_every, ">= 1")
    _need(g.min_evaluations >= 0, "league.min_evaluations", g.min_evaluations, ">= 0")
    _need(g.eval_matches >= 1, "league.eval_matches", g.eval_matches, ">= 1")
    _need(g.snapshot_eval_matches >= 0, "league.snapshot_eval_matches", g.snapshot_eval_matches, ">= 0 (0: none)")
    _need(g.calibration_matches >= 0, "league.calibration_matches", g.calibration_matches,
          ">= 0 (0: the fixed BT anchors)")
    _need(0 < g.pfsp_decay <= 1, "league.pfsp_decay", g.pfsp_decay, "in (0, 1] (1: lifetime win rates)")
    for key in ("latest_self", "snapshots", "bt"):
        _need(getattr(g, key) >= 0, f"league.{key}", getattr(g, key), ">= 0 (a share of the matches)")
    _need(g.latest_self + g.snapshots + g.bt > 0, "league.latest_self + snapshots + bt",
          g.latest_self + g.snapshots + g.bt, "> 0 (some matches to play)")
    _need(g.pfsp_weighting in PFSP_WEIGHTINGS, "league.pfsp_weighting", g.pfsp_weighting,
          f"one of {sorted(PFSP_WEIGHTINGS)}")
    if g.regions is not None:
        _need(len(g.regions) > 0 and all(0 <= r < 8 for r in g.regions), "league.regions", g.regions,
              "null or a non-empty list of spawn regions 0..7")
    _need(lg.checkpoint_seconds > 0, "logger.checkpoint_seconds", lg.checkpoint_seconds, "> 0")
    _need(lg.keep_checkpoints >= 2, "logger.keep_checkpoints", lg.keep_checkpoints,
          ">= 2 (a corrupt newest checkpoint falls back to the previous one)")
    _need(lg.console_every >= 1, "logger.console_every", lg.console_every, ">= 1")
    _need(lg.video_every >= 0, "logger.video_every", lg.video_every, ">= 0 (0: no clips)")
    _need(g.eval_replays >= 0, "league.eval_replays", g.eval_replays, ">= 0 (0: no replays)")
    pp = config.paper
    for key in ("curve_points", "eval_matches", "eval_lanes", "coverage_matches", "coverage_max_steps",
                "range_episodes", "range_steps"):
        _need(getattr(pp, key) >= 1, f"paper.{key}", getattr(pp, key), ">= 1")
    _need(len(pp.range_distances) > 0 and all(d > 0 for d in pp.range_distances), "paper.range_distances",
          pp.range_distances, "a non-empty list of distances > 0 metres")
    _need(config.init_from is None or Path(config.init_from).exists(), "init_from", config.init_from,
          "null, a run directory, a checkpoint or a snapshot file")
    _need(config.threads >= 0, "threads", config.threads, ">= 0")
    _need(config.time_limit_minutes >= 0, "time_limit_minutes", config.time_limit_minutes, ">= 0 (0: no limit)")
    _need(config.device == "cpu" or config.device.startswith("cuda"), "device", config.device,
          "cpu, cuda or cuda:N")
    if config.device.startswith("cuda"):
        import torch

        _need(torch.cuda.is_available(), "device", config.device,
              "a CUDA device, but torch sees none here (device=cpu trains on the CPU)")
