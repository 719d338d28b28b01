"""Checkpoints of a run: written atomically, read without unpickling code.

A checkpoint is one ``torch.save`` of a plain dict (tensors, numbers,
strings, lists and dicts only), so :func:`read_checkpoint` loads it with
``torch.load(weights_only=True)``: opening a checkpoint never executes code
from the file. It is written to a temp file in the same directory, flushed to
disk and renamed over its name (``os.replace``), so a kill at any moment
leaves either the old set of checkpoints or the new one, never a partial
file under a checkpoint's name. Names carry the update count
(``update-00000042.pt``); the newest ``keep`` are kept.

:func:`load_latest` tries the newest first; a checkpoint that cannot be read
(truncated, corrupt, not ours) is reported and the one before it is used.
"""

from __future__ import annotations

import logging
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

import torch

FORMAT = 1  # layout version of the saved dict
REQUIRED = ("format", "networks", "learner", "counters", "rng")
log = logging.getLogger(__name__)


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used; the message says why."""


def checkpoint_path(directory: Path, updates: int) -> Path:
    return directory / f"update-{updates:08d}.pt"


def list_checkpoints(directory: Path) -> list[Path]:
    """The run's checkpoints, oldest first."""
    return sorted(directory.glob("update-*.pt"))


def save_checkpoint(directory: Path, state: dict[str, Any], updates: int, keep: int) -> Path:
    """Write ``state`` as the checkpoint of ``updates`` atomically; delete all but the newest ``keep``."""
    directory.mkdir(parents=True, exist_ok=True)
    for leftover in directory.glob("update-*.pt.*.tmp"):  # a write killed half-way (the run is the only writer)
        leftover.unlink(missing_ok=True)
    path = checkpoint_path(directory, updates)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save({"format": FORMAT, **state}, f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide the run's checkpoints from its other readers
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    for old in list_checkpoints(directory)[:-keep]:
        old.unlink(missing_ok=True)
    return path


def read_checkpoint(path: Path) -> dict[str, Any]:
    """The dict saved in ``path``; :class:`CheckpointError` if it is unreadable or not a checkpoint."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, OSError) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(f"checkpoint {path} is unreadable ({reason})") from None
    if not isinstance(state, dict) or any(key not in state for key in REQUIRED):
        raise CheckpointError(f"checkpoint {path} is not a training checkpoint (needs keys {list(REQUIRED)})")
    if state["format"] != FORMAT:
        raise CheckpointError(f"checkpoint {path} has format {state['format']!r}; this code reads {FORMAT}")
    return state


def latest_update(directory: Path) -> int:
    """The update count of the checkpoint :func:`load_latest` restores (0: none): where a resumed run
    restarts, which the league needs before training starts."""
    restored = load_latest(directory)
    return 0 if restored is None else int(restored[0]["counters"]["updates"])


def load_latest(directory: Path) -> tuple[dict[str, Any], Path] | None:
    """The newest readable checkpoint and its path, or None if the run has none.

    Each unreadable one on the way is logged with the reason, and the next
    older one is tried; if none can be read, CheckpointError lists them."""
    paths = list_checkpoints(directory)
    failures = []
    for path in reversed(paths):
        try:
            state = read_checkpoint(path)
        except CheckpointError as err:
            log.error("%s; falling back to the previous checkpoint", err)
            failures.append(str(err))
            continue
        return state, path
    if failures:
        raise CheckpointError("no readable checkpoint: " + "; ".join(failures))
    return None
