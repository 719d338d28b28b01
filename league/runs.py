"""Training runs on disk, and the trained weights in them.

A run directory holds ``config.yaml`` (the resolved training config), ``checkpoints/update-*.pt``
and, in a league run, ``snapshots/*.pt``. Trained weights can be named by any of the three:
:func:`find_weights` takes a run directory (its newest readable checkpoint), a checkpoint or a
snapshot, and says which run they belong to, so that whatever is made from them (a ``policy:``
player, ``init_from=``, an export) uses that run's network sizes and plays in that run's arena.
Every file is read with ``torch.load(weights_only=True)``: naming weights never runs code.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

CONFIG_FILE = "config.yaml"
WEIGHTS_DIRS = ("checkpoints", "snapshots")  # where a run keeps weights files


class RunError(ValueError):
    """A path that names no run or no weights; the message says what was expected."""


def run_config(run_dir: str | Path):
    """The training config a run directory saved (``config.yaml``), checked."""
    from omegaconf import OmegaConf

    from league.train.config import to_train_config

    run_dir = Path(run_dir)
    if not (run_dir / CONFIG_FILE).is_file():
        raise RunError(f"{run_dir} is not a training run: it has no {CONFIG_FILE}")
    return to_train_config(OmegaConf.load(run_dir / CONFIG_FILE))


def owning_run(path: str | Path) -> Path | None:
    """The run directory that ``path`` (a run, or a weights file in its checkpoints/ or snapshots/) belongs to."""
    path = Path(path)
    if path.is_dir():
        return path if (path / CONFIG_FILE).is_file() else None
    if path.parent.name in WEIGHTS_DIRS and (path.parent.parent / CONFIG_FILE).is_file():
        return path.parent.parent
    return None


@dataclass(frozen=True)
class Weights:
    """A weights file (a snapshot or a training checkpoint) and the run it belongs to, if any."""

    path: Path
    run_dir: Path | None

    def config(self):
        """The run's training config, or None for a file of no run."""
        return None if self.run_dir is None else run_config(self.run_dir)

    def model_config(self, preset: str | None = None):
        """The network sizes: ``preset`` of conf/model when given, else the run's, else the default."""
        from models.config import load_model_config

        config = None if preset else self.config()
        return config.model if config is not None else load_model_config(preset or "default")


def newest_checkpoint(run_dir: Path) -> Path:
    """The newest readable checkpoint of a run (an unreadable newer one is reported and passed over)."""
    from league.train.checkpoints import load_latest

    latest = load_latest(run_dir / "checkpoints")
    if latest is None:
        raise RunError(f"{run_dir} has no checkpoints yet")
    return latest[1]


def find_weights(path: str | Path) -> Weights:
    """The weights that ``path`` names: a run directory's newest checkpoint, a checkpoint or a snapshot."""
    path = Path(path)
    if path.is_dir():
        if owning_run(path) is None:
            raise RunError(f"{path} is not a training run (it has no {CONFIG_FILE}); expected a run directory, "
                           "a checkpoint (RUN/checkpoints/update-*.pt) or a snapshot (RUN/snapshots/*.pt)")
        return Weights(newest_checkpoint(path), path)
    if not path.is_file():
        raise RunError(f"{path}: no such file or run directory; expected a run directory, a checkpoint "
                       "(RUN/checkpoints/update-*.pt) or a snapshot (RUN/snapshots/*.pt)")
    return Weights(path, owning_run(path))
