"""The training program: ``python -m league.run [+experiment=NAME] [scale=smoke] [group=option] [key=value]``.

Hydra composes ``conf/config.yaml`` (schema ``league.train.config.TrainConfig``)
and runs in the run directory ``outputs/<experiment>/<date>_<time>``: it holds
``config.yaml`` (the resolved config), ``tensorboard/``, ``checkpoints/`` and
what the league writes. ``resume=RUN_DIR`` continues that run with its own
``config.yaml``; overrides on a resume command line must agree with it.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from league.train.config import ConfigError, TrainConfig, register_schema, to_train_config

log = logging.getLogger("league.run")
CONFIG_FILE = "config.yaml"

register_schema()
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
    config = to_train_config(cfg)
    saved_file = run_dir / CONFIG_FILE
    if config.resume is None:
        saved_file.write_text(OmegaConf.to_yaml(OmegaConf.structured(config)))
        return config
    if not saved_file.is_file():
        raise ConfigError(f"resume={config.resume!r}: {saved_file} not found; is it a run directory?")
    saved = to_train_config(OmegaConf.load(saved_file))
    saved.resume = config.resume
    overrides = [o for o in HydraConfig.get().overrides.task if not o.startswith("resume=")]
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


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from league.train.loop import train  # after hydra has parsed the command line: torch takes a while

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        config = run_config(cfg, run_dir)
    except ConfigError as err:
        log.error("config error: %s", err)
        sys.exit(2)
    stop = threading.Event()
    _stop_after_this_update(stop)
    log.info("run %s: experiment %s, scale %s", run_dir, config.experiment, config.scale)
    from league.experiments import driver_for
    driver = driver_for(config.experiment)
    if driver is not None:  # an experiment of several training runs and measurements (league/experiments/)
        driver(config, run_dir, stop=stop)
        return
    if config.league.source != "league":
        train(config, run_dir, resume=config.resume is not None, stop=stop)
        return
    from league.train.checkpoints import latest_update

    # a resume cuts the league back to the checkpoint it restarts from
    store = open_league(config, run_dir, latest_update(run_dir / "checkpoints") if config.resume else None)
    try:
        on_update, on_matches = league_hooks(config, run_dir, store)
        train(config, run_dir, resume=config.resume is not None, stop=stop, on_matches=on_matches,
              on_update=on_update)
    finally:
        store.close()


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
