"""Checkpoints (league/train/checkpoints.py): atomic writes, weights-only reads,
pruning, and falling back past a corrupt newest checkpoint."""

from __future__ import annotations

import logging
import os

import pytest
import torch

from league.train.checkpoints import (
    CheckpointError, list_checkpoints, load_latest, read_checkpoint, save_checkpoint,
)


def _state(value: float) -> dict:
    return {"networks": {"w": torch.full((3,), value)}, "learner": {"optimizer": {"state": {}, "param_groups": []}},
            "counters": {"frames": int(value), "updates": int(value)}, "rng": {"torch": torch.get_rng_state()}}


class _Code:
    """Only unpickling code could rebuild this."""


def test_a_checkpoint_round_trips_through_a_weights_only_load(tmp_path):
    path = save_checkpoint(tmp_path, _state(4.0), updates=4, keep=3)
    assert path.name == "update-00000004.pt"
    state = torch.load(path, weights_only=True)
    assert torch.equal(state["networks"]["w"], torch.full((3,), 4.0))
    assert state["counters"] == {"frames": 4, "updates": 4}


def test_only_the_newest_checkpoints_are_kept_and_no_temp_file_is_left(tmp_path):
    for updates in range(1, 6):
        save_checkpoint(tmp_path, _state(float(updates)), updates=updates, keep=2)
    assert [p.name for p in list_checkpoints(tmp_path)] == ["update-00000004.pt", "update-00000005.pt"]
    assert sorted(os.listdir(tmp_path)) == ["update-00000004.pt", "update-00000005.pt"]


def test_a_failed_write_leaves_the_previous_checkpoints_untouched(tmp_path):
    save_checkpoint(tmp_path, _state(1.0), updates=1, keep=3)
    with pytest.raises(Exception):
        save_checkpoint(tmp_path, {"networks": lambda: None}, updates=2, keep=3)  # not picklable
    assert sorted(os.listdir(tmp_path)) == ["update-00000001.pt"]


def test_a_corrupt_newest_checkpoint_is_reported_and_the_previous_one_is_used(tmp_path, caplog):
    save_checkpoint(tmp_path, _state(1.0), updates=1, keep=3)
    newest = save_checkpoint(tmp_path, _state(2.0), updates=2, keep=3)
    newest.write_bytes(newest.read_bytes()[:100])  # truncated
    with caplog.at_level(logging.ERROR):
        state, path = load_latest(tmp_path)
    assert path.name == "update-00000001.pt" and state["counters"]["updates"] == 1
    assert "update-00000002.pt is unreadable" in caplog.text and "falling back" in caplog.text


def test_a_checkpoint_holding_code_is_refused(tmp_path):
    path = tmp_path / "update-00000001.pt"
    torch.save({**_state(1.0), "format": 1, "extra": _Code()}, path)
    with pytest.raises(CheckpointError, match="unreadable"):
        read_checkpoint(path)


def test_a_file_that_is_not_a_training_checkpoint_is_refused(tmp_path):
    path = tmp_path / "update-00000001.pt"
    torch.save({"w": torch.zeros(1)}, path)
    with pytest.raises(CheckpointError, match="not a training checkpoint"):
        read_checkpoint(path)


def test_no_readable_checkpoint_at_all_is_an_error_listing_them(tmp_path):
    (tmp_path / "update-00000001.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="no readable checkpoint"):
        load_latest(tmp_path)
    assert load_latest(tmp_path / "empty") is None


def test_a_temp_file_left_by_a_write_killed_half_way_is_removed_at_the_next_save(tmp_path):
    leftover = tmp_path / "update-00000003.pt.abc123.tmp"
    leftover.write_bytes(b"\0" * 1000)
    save_checkpoint(tmp_path, {"networks": {}, "learner": {}, "counters": {}, "rng": {}}, 4, keep=3)
    assert not leftover.exists() and [p.name for p in tmp_path.iterdir()] == ["update-00000004.pt"]


def test_every_session_of_a_run_seeds_its_workers_apart(tmp_path):
    from league.train.loop import collection_seed, next_session

    sessions = [next_session(tmp_path) for _ in range(3)]  # a fresh run, then two resumes
    assert sessions == [0, 1, 2] and len((tmp_path / "sessions").read_text().splitlines()) == 3
    assert collection_seed(7, 4, 0) == 7 + 7919 * 4  # a fresh run's seeds are those of before
    seeds = {collection_seed(7, u, s) for u in range(200) for s in range(5)}
    assert len(seeds) == 1000  # two resumes from one checkpoint never share a seed
