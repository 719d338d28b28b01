"""The training program: ``python -m league.run [+experiment=NAME] [scale=smoke] [group=option] [key=value]``.

Hydra composes ``conf/config.yaml`` (schema ``league.train.config.TrainConfig``)
and runs in the run directory ``outputs/<experiment>/<date>_<time>``: it holds
``config.yaml`` (the resolved config), ``tensorboard/``, ``checkpoints/`` and
what the league writes. ``resume=RUN_DIR`` continues that run with its own
``config.yaml``; overrides on a resume command line must agree with it, except
the budget (``collector.total_frames``, ``time_limit_minutes``), which a resume
may change. ``--help`` is a short usage (``league.cli.train_usage``); the
command line's keys are checked against the schema before hydra makes a run
directory, and a config error found after it removes the directory again. The
run ends by printing its directory and the commands that go on from it.
"""

from __future__ import annotations

import dataclasses
import logging
import shutil
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from league.cli import check_train_overrides, live_console, next_commands, shown_path, train_usage

if TYPE_CHECKING:  # imported where used: --help and a misspelt key answer before the schema's arena (numba) loads
    from league.train.config import TrainConfig

log = logging.getLogger("league.run")
CONFIG_FILE = "config.yaml"
# What a resume may change: the run's budget. Everything else is the run's own.
BUDGET_KEYS = ("collector.total_frames", "time_limit_minutes")
# What hydra writes into a fresh run directory before the program starts (removed on a config error).
HYDRA_FILES = {".hydra", "run.log", CONFIG_FILE}

# hydra.run.dir: the run to resume, else a fresh directory (conf/config.yaml).
OmegaConf.register_new_resolver("resume_or", lambda resume, fresh: resume if resume else fresh, replace=True)


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    keys = sorted(set(a) | set(b))
    out = []
    for key in keys:
        if isinstance(a.get(key), dict) and isinstance(b.get(key), dict):
            out += _differences(a[key], b[key], f"{prefix}{key}.")
        elif a.get(key) != b.get(key):
            out.append(f"{prefix}{key}: run has {b.get(key)!r}, command line gives {a.get(key)!r}")
    return out


def run_config(cfg: DictConfig, run_dir: Path) -> TrainConfig:
    """The checked config of this run: the composed one, or on resume the run's saved one."""
    from league.train.config import ConfigError, check, to_train_config

    # a resume's command line is checked against the run's own config, not alone
    config = to_train_config(cfg, checked=cfg.get("resume") is None)
    saved_file = run_dir / CONFIG_FILE
    if config.resume is None:
        saved_file.write_text(OmegaConf.to_yaml(OmegaConf.structured(config)))
        return config
    if not saved_file.is_file():
        raise ConfigError(f"resume={config.resume!r}: {saved_file} not found; is it a run directory?")
    saved = to_train_config(OmegaConf.load(saved_file))
    saved.resume = config.resume
    overrides = [o for o in HydraConfig.get().overrides.task if not o.startswith("resume=")]
    budget = {key for key in (o.split("=", 1)[0].lstrip("+") for o in overrides) if key in BUDGET_KEYS}
    overrides = [o for o in overrides if o.split("=", 1)[0].lstrip("+") not in BUDGET_KEYS]
    if overrides:
        given = OmegaConf.to_container(OmegaConf.structured(config))
        kept = OmegaConf.to_container(OmegaConf.structured(saved))
        differences = []
        for override in overrides:  # only what the command line names: a key, a group, or everything
            path = override.split("=", 1)[0].lstrip("+~").split(".")
            if path[0] == "experiment":
                path = []
            a, b = given, kept
            for key in path:
                a, b = a.get(key) if isinstance(a, dict) else None, b.get(key) if isinstance(b, dict) else None
            prefix = ".".join(path)
            if isinstance(a, dict) and isinstance(b, dict):
                differences += _differences(a, b, f"{prefix}." if prefix else "")
            elif a != b:
                differences.append(f"{prefix}: run has {b!r}, command line gives {a!r}")
        if differences:
            raise ConfigError("resume continues a run with its own config; these overrides would change it: "
                              + "; ".join(differences))
    if budget:  # a resume may raise (or lower) the run's budget: its saved config takes the new one
        if "collector.total_frames" in budget:
            saved.collector.total_frames = config.collector.total_frames
        if "time_limit_minutes" in budget:
            saved.time_limit_minutes = config.time_limit_minutes
        check(saved)
        saved_file.write_text(OmegaConf.to_yaml(OmegaConf.structured(dataclasses.replace(saved, resume=None))))
    return saved


def _stop_after_this_update(stop: threading.Event):
    """SIGTERM and a first Ctrl-C end the run after the update in progress; a second Ctrl-C at once."""

    def handler(signum, frame):
        if stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        log.warning("signal %d: stopping after this update (Ctrl-C again to stop at once)", signum)
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def _remove_fresh_run_dir(run_dir: Path) -> None:
    """Remove a run directory that holds only what hydra wrote at start (a run refused by its config), and
    its experiment's directory of ``outputs/`` if that is left empty."""
    if not run_dir.is_dir() or not {p.name for p in run_dir.iterdir()} <= HYDRA_FILES:
        return
    shutil.rmtree(run_dir, ignore_errors=True)
    try:
        run_dir.parent.rmdir()  # outputs/<experiment>/, when this was its only run
    except OSError:
        pass


def _initial_weights(config: TrainConfig) -> None:
    """Check that ``init_from`` names weights that fit the run's network (ConfigError otherwise)."""
    from league.runs import RunError, find_weights
    from models.policy import build_policy
    from models.snapshots import SnapshotError, load_policy_weights

    try:
        load_policy_weights(build_policy(config.model).networks, find_weights(config.init_from).path)
    except (RunError, SnapshotError) as err:
        from league.train.config import ConfigError

        raise ConfigError(f"init_from={config.init_from!r}: {err}") from None


def _compile_kernels(console) -> None:
    """Compile the arena's kernels here, once, before the collector's workers start and load them from the
    cache; said and shown only when there is something to compile (``envs.kernels``)."""
    from envs.kernels import COMPILE_NOTE, compile_kernels, kernels_are_cached

    if kernels_are_cached():
        return
    start = time.monotonic()
    log.info("%s", COMPILE_NOTE)
    if console is None:
        compile_kernels()
    else:
        from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        with Progress(SpinnerColumn(), TextColumn("compiling the arena's kernels"),
                      TextColumn("{task.completed} functions compiled"), TimeElapsedColumn(), console=console,
                      transient=True) as progress:
            task = progress.add_task("compile", total=None)
            compile_kernels(lambda count: progress.update(task, completed=count))
    log.info("compiled the arena's kernels in %.0f s; later runs load them from the cache", time.monotonic() - start)


def _finished(config: TrainConfig, run_dir: Path):
    """The counters of a run whose budget is spent (frames or minutes), else None."""
    from league.train.checkpoints import load_latest

    latest = load_latest(run_dir / "checkpoints")
    if latest is None:
        return None
    counters = latest[0]["counters"]
    minutes = config.time_limit_minutes
    if counters["frames"] >= config.collector.total_frames or (minutes and counters["seconds"] >= 60 * minutes):
        return counters
    return None


def _extension(config: TrainConfig, frames: int) -> str:
    """The override that gives a run whose budget is spent as much again."""
    if frames < config.collector.total_frames:  # ended by its time limit
        return f"time_limit_minutes={2 * config.time_limit_minutes:g}"
    return f"collector.total_frames={2 * config.collector.total_frames}"


def _print_closing_lines(config: TrainConfig, run_dir: Path, extension: str | None) -> None:
    if config.resume is None:  # a run like this one: its command line, less where it went and what it began from
        again = [o for o in HydraConfig.get().overrides.task
                 if o.split("=", 1)[0].lstrip("+~") not in ("hydra.run.dir", "init_from")]
    else:
        again = [] if config.experiment == "default" else [f"+experiment={config.experiment}"]
    for line in next_commands(run_dir, extension, again):
        print(line, flush=True)


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def _train_program(cfg: DictConfig) -> None:
    from league.train.config import ConfigError  # loaded by main() already; here to keep this module's top light

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        config = run_config(cfg, run_dir)
        if config.init_from is not None and config.resume is None:
            _initial_weights(config)
    except ConfigError as err:
        log.error("config error: %s", err)
        if cfg.get("resume") is None:
            _remove_fresh_run_dir(run_dir)
        sys.exit(2)
    from league.experiments import driver_for
    driver = driver_for(config.experiment)
    if config.resume is not None and driver is None:
        spent = _finished(config, run_dir)
        if spent is not None:
            log.info("%s is finished: %d frames, %d updates (collector.total_frames=%d, time_limit_minutes=%g); "
                     "to train on, raise its budget", shown_path(run_dir), spent["frames"], spent["updates"],
                     config.collector.total_frames, config.time_limit_minutes)
            _print_closing_lines(config, run_dir, _extension(config, spent["frames"]))
            return
    console = live_console() if config.logger.progress_bar else None
    stop = threading.Event()
    _stop_after_this_update(stop)
    log.info("run %s: experiment %s, scale %s", shown_path(run_dir), config.experiment, config.scale)
    _compile_kernels(console)
    if driver is not None:  # an experiment of several training runs and measurements (league/experiments/)
        try:
            driver(config, run_dir, stop=stop)
        except ConfigError as err:
            log.error("config error: %s", err)
            sys.exit(2)
        _print_closing_lines(config, run_dir, None if stop.is_set() else "")
        return
    counters = train_run(config, run_dir, resume=config.resume is not None, stop=stop)
    _print_closing_lines(config, run_dir, None if stop.is_set() else _extension(config, counters.frames))


def train_run(config: TrainConfig, run_dir: Path, *, resume: bool, stop: threading.Event, on_update=None):
    """``train()``, in a league when ``league.source=league``: its store RUN_DIR/league.db (a resume cuts
    it back to the checkpoint it restarts from) and its hooks, then ``on_update`` (an experiment's own)."""
    from league.train.checkpoints import latest_update
    from league.train.loop import train

    if config.league.source != "league":
        return train(config, run_dir, resume=resume, stop=stop, on_update=on_update)
    store = open_league(config, run_dir, latest_update(run_dir / "checkpoints") if resume else None)
    try:
        league_update, on_matches = league_hooks(config, run_dir, store)

        def both(networks, counters) -> None:
            league_update(networks, counters)
            if on_update is not None:
                on_update(networks, counters)

        return train(config, run_dir, resume=resume, stop=stop, on_matches=on_matches, on_update=both)
    finally:
        store.close()


def main() -> None:
    """``python -m league.run``: a short ``--help``; the command line's keys and groups checked against the
    schema before hydra makes a run directory; then the training program."""
    arguments = sys.argv[1:]
    if "--help" in arguments or "-h" in arguments:
        print(train_usage())
        return
    problem = check_train_overrides(arguments)
    if problem is not None:
        print(f"config error: {problem}", file=sys.stderr)
        sys.exit(2)
    from league.train.config import register_schema

    register_schema()
    _train_program()


def open_league(config: TrainConfig, run_dir: Path, resume_at: int | None = None):
    """The run's league store (RUN_DIR/league.db, kept on resume, cut back to the checkpoint's update
    ``resume_at``); see ``league.manager.open_league``."""
    from league.manager import open_league as open_store

    return open_store(config, run_dir, resume_at)


def league_hooks(config: TrainConfig, run_dir: Path, store, evaluator=None):
    """``train()``'s ``on_update`` and ``on_matches`` for a league run: snapshots, curriculum evaluation
    rounds, every match into the store, the league published between batches, tensorboard scalars
    (``league.manager.LeagueManager``)."""
    from league.manager import LeagueManager

    manager = LeagueManager(config, run_dir, store, evaluator)
    return manager.on_update, manager.on_matches


if __name__ == "__main__":
    main()
