"""Players: whatever drives one side of a match, behind one protocol.

A player acts from its own observation only: ``act(observation)`` returns
the nine heads (int64, ``envs.spaces.HEAD_NAMES`` order) and ``reset(seed)``
starts a match, after which everything the player does follows from the seed
and the observations. The match runner, evaluation and the league build
players through factories (no-argument callables), so a run can make fresh
ones wherever it plays.

    make_player_factory("random")     RandomPlayer
    make_player_factory("bt_hard")    BTPlayer of a level in conf/bt/
    make_player_factory("policy:PATH[@small]")  PolicyPlayer of trained weights: a run directory (its
                                               newest checkpoint), a checkpoint or a snapshot, with
                                               the run's network sizes (or the named model preset)
    make_player_factory("onnx:FILE")  OnnxPlayer of a model exported by ``python -m league.export``

Policy and ONNX players sample their actions (each from its own seed); a
``:greedy`` suffix (``policy:PATH@small:greedy``, ``onnx:FILE:greedy``)
makes them decode the most likely action instead.
"""

from __future__ import annotations

from typing import Callable, Protocol, runtime_checkable

import numpy as np

from envs.actions import random_legal_actions
from league.bt import LEVEL_NAMES, BTLevel, ExpertTree, load_level


@runtime_checkable
class Player(Protocol):
    """One side of a match. A player may also carry a ``name`` for the match
    records (the runner falls back to its class name)."""

    def reset(self, seed: int | None) -> None:
        """Start a match; all the player's randomness comes from seed."""

    def act(self, observation: dict) -> np.ndarray:
        """The nine heads for this observation (one agent's dict of envs.spaces.OBSERVATION_KEYS)."""


PlayerFactory = Callable[[], Player]


class RandomPlayer:
    """Uniformly random legal values of every head (``envs.actions.random_legal_actions``)."""

    name = "random"

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: dict) -> np.ndarray:
        return random_legal_actions(self.rng, observation["head_masks"][None])[0]


class BTPlayer:
    """A behaviour tree of one level (``league.bt``) as a player."""

    def __init__(self, level: BTLevel | str, decision_hz: float = 10.0):
        self.level = load_level(level) if isinstance(level, str) else level
        self.name = self.level.name
        self.tree = ExpertTree(self.level, decision_hz)

    def reset(self, seed: int | None) -> None:
        self.tree.reset(seed)

    def act(self, observation: dict) -> np.ndarray:
        return self.tree.tick(observation)

    @property
    def active_branch(self) -> str:
        """The tree's top-level choice on the last tick (e.g. "Chase")."""
        return self.tree.active_branch


GREEDY_SUFFIX = ":greedy"


def _greedy(rest: str) -> tuple[str, bool]:
    return (rest[:-len(GREEDY_SUFFIX)], True) if rest.endswith(GREEDY_SUFFIX) else (rest, False)


def make_player_factory(spec: str) -> PlayerFactory:
    """A factory of players from a name: ``random``, a BT level (``bt_easy``, ...),
    ``policy:<run dir|checkpoint|snapshot>[@<model preset>][:greedy]`` or ``onnx:<exported .onnx file>[:greedy]``."""
    if spec == "random":
        return RandomPlayer
    if spec.startswith("policy:"):
        # policy:<run dir|checkpoint|snapshot>[@<model preset of conf/model>][:greedy]; the weights load
        # once, each player keeps its own recurrent state (zeroed at every match)
        from league.runs import find_weights
        from league.train.opponents import FrozenPolicy, PolicyPlayer

        path, preset, greedy = _policy_spec(spec)
        weights = find_weights(path)
        frozen = FrozenPolicy(weights.model_config(preset), weights.path, greedy=greedy)
        return lambda: PolicyPlayer(frozen)
    if spec.startswith("onnx:"):
        # onnx:<file>[:greedy]: one onnxruntime session, each player keeps its own recurrent state
        from league.onnx_player import OnnxPlayer, OnnxPolicy

        path, greedy = _greedy(spec[len("onnx:"):])
        session = OnnxPolicy(path)
        return lambda: OnnxPlayer(session, greedy=greedy)
    if spec in LEVEL_NAMES or spec.endswith(".yaml"):
        level = load_level(spec)
        return lambda: BTPlayer(level)
    from league.cli import did_you_mean

    raise ValueError(f"unknown player {spec!r}{did_you_mean(spec, PLAYER_NAMES)}; expected {PLAYER_CHOICES}")


PLAYER_NAMES = ("random", *LEVEL_NAMES)
PLAYER_CHOICES = (f"{', '.join(PLAYER_NAMES)}, a level .yaml file, 'policy:<run dir|checkpoint|snapshot>"
                  "[@<model preset>][:greedy]' or 'onnx:<exported .onnx>[:greedy]'")


def _policy_spec(spec: str) -> tuple[str, str | None, bool]:
    """``policy:PATH[@preset][:greedy]`` as (path, preset or None, greedy)."""
    rest, greedy = _greedy(spec[len("policy:"):])
    path, _, preset = rest.partition("@")
    return path, preset or None, greedy


def player_arena(spec: str):
    """The arena (``envs.ArenaConfig``) that a ``policy:`` player's run trained in: its map, timeout and
    rules, where it plays unless told otherwise; None for other players and for weights of no run."""
    if not spec.startswith("policy:"):
        return None
    from league.runs import owning_run, run_config

    run_dir = owning_run(_policy_spec(spec)[0])
    return None if run_dir is None else run_config(run_dir).env
