"""Policy weights on disk: a plain state dict of tensors, read with
``torch.load(..., weights_only=True)``, so that loading a snapshot never runs
code from the file.

Save ``policy.networks`` (:class:`models.policy.PolicyNetworks`): its keys
are stable names (``encoder.depth.convs.0.weight``), not the TorchRL
wrappers' paths. A training checkpoint (``league.train.checkpoints``) holds
the same state dict under ``"networks"``, so it reads as a snapshot too. The layout tables of the heads are not state and are not
saved: they come from the code that loads the snapshot.
"""

from __future__ import annotations

import os
import pickle
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path

import torch
from torch import nn


class SnapshotError(ValueError):
    """A policy snapshot that cannot be loaded into the given network; the message says why."""


def save_policy_weights(module: nn.Module, path: str | os.PathLike) -> None:
    """Write ``module.state_dict()`` to ``path`` atomically and durably (fsynced before it is renamed
    into place: a partial file never replaces a good one)."""
    path = Path(path)
    state = {key: value.detach().cpu().clone() for key, value in module.state_dict().items()}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())  # on disk before its name: a crash never leaves a truncated snapshot
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def unreadable_reason(path: str | os.PathLike) -> str | None:
    """Why the file at ``path`` cannot be a snapshot, checked cheaply (it exists and is a whole torch zip
    archive: a truncated write lacks the archive's directory at its end); None when it looks whole."""
    try:
        with zipfile.ZipFile(path):
            return None
    except (OSError, zipfile.BadZipFile) as err:
        return f"{path}: unreadable ({err})"


def read_policy_weights(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """The state dict in ``path``, checked to be a mapping of names to tensors."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise SnapshotError(f"policy snapshot {path}: no such file") from None
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as err:
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise SnapshotError(
            f"policy snapshot {path}: not a weights-only torch file ({first_line})"
        ) from None
    if not isinstance(state, Mapping):
        raise SnapshotError(f"policy snapshot {path}: holds a {type(state).__name__}, not a state dict")
    if "format" in state and isinstance(state.get("networks"), Mapping):  # a training checkpoint
        state = state["networks"]
    not_tensors = [str(k) for k, v in state.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if not_tensors:
        raise SnapshotError(f"policy snapshot {path}: not a state dict; entries that are not tensors: {not_tensors[:5]}")
    return dict(state)


def load_policy_weights(module: nn.Module, path: str | os.PathLike) -> None:
    """Load the snapshot at ``path`` into ``module``; a mismatch raises :class:`SnapshotError` naming it."""
    state = read_policy_weights(path)
    expected = module.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    shapes = [
        f"{key}: file {tuple(state[key].shape)}, network {tuple(value.shape)}"
        for key, value in expected.items()
        if key in state and state[key].shape != value.shape
    ]
    problems = []
    if missing:
        problems.append(f"missing keys {missing}")
    if unexpected:
        problems.append(f"unexpected keys {unexpected}")
    if shapes:
        problems.append("shape mismatches: " + "; ".join(shapes))
    if problems:
        raise SnapshotError(f"policy snapshot {path} does not fit this network (another model config?): "
                            + "; ".join(problems))
    module.load_state_dict(state)
