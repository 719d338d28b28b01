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

import os
from pathlib import Path
from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np
import torch

from envs.actions import random_legal_actions
from envs.spaces import arena_scales
from league.bt import LEVEL_NAMES, BTLevel, ExpertTree, load_level
from models.config import ModelConfig
from models.export import INPUTS as ONNX_INPUTS, NOISE_SHAPE, step_session
from models.heads import gumbel_noise
from models.policy import PolicyStep, build_policy
from models.snapshots import load_policy_weights


@runtime_checkable
class Player(Protocol):
    """One side of a match. A player may also carry a ``name`` for the match
    records (the runner falls back to its class name), ``learned = False``
    when it is scripted (``league.match.nsrl_agents``), ``reads_depth = False``
    when it never looks at the depth image (the arena then skips rendering it,
    ``league.match.depth_agents``), and ``play_in(arena)``,
    which the runner calls before each match with the arena's config (a BT
    decodes its observation with that arena's scales). Players that carry a
    ``batch_key`` act through their class's ``act_batch(players, observations)``,
    all those of one key in one call (``act_all``: one forward pass of a network
    for every lane)."""

    def reset(self, seed: int | None) -> None:
        """Start a match; all the player's randomness comes from seed."""

    def act(self, observation: dict) -> np.ndarray:
        """The nine heads for this observation (one agent's dict of envs.spaces.OBSERVATION_KEYS)."""


PlayerFactory = Callable[[], Player]


class RandomPlayer:
    """Uniformly random legal values of every head (``envs.actions.random_legal_actions``)."""

    name = "random"
    learned = False  # scripted: the arena's NSRL rules reach it only with opponent_nsrl (league.match.nsrl_agents)
    reads_depth = False  # the arena skips its depth image (league.match.depth_agents)

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: dict) -> np.ndarray:
        return random_legal_actions(self.rng, observation["head_masks"][None])[0]


class BTPlayer:
    """A behaviour tree of one level (``league.bt``) as a player."""

    learned = False  # scripted: the arena's NSRL rules reach it only with opponent_nsrl (league.match.nsrl_agents)
    reads_depth = False  # it reads the lidar and the vectors, never the depth image (league.bt.percept)

    def __init__(self, level: BTLevel | str, decision_hz: float = 10.0):
        self.level = load_level(level) if isinstance(level, str) else level
        self.name = self.level.name
        self.tree = ExpertTree(self.level, decision_hz)

    def play_in(self, arena) -> None:
        """The arena (``envs.ArenaConfig``) of the matches to come: its observations' scales (the runner
        tells every player that has this method, before each match)."""
        self.tree.ctx.scales = arena_scales(arena)

    def reset(self, seed: int | None) -> None:
        self.tree.reset(seed)

    def act(self, observation: dict) -> np.ndarray:
        return self.tree.tick(observation)

    @property
    def active_branch(self) -> str:
        """The tree's top-level choice on the last tick (e.g. "Chase")."""
        return self.tree.active_branch


class FrozenPolicy:
    """The policy network with the weights of a snapshot file, acting without gradients.

    It acts through onnxruntime (``models.export.StepSession``, the step the collectors run and
    ``league.export`` writes), about three times faster than torch at a batch of a few dozen agents.
    Sampled actions take their Gumbel noise from the policy's own torch stream.

    ``refresh()`` reloads the file when it has changed since the last load:
    a league that rewrites a snapshot in place (atomically) swaps the weights
    every worker plays against at their next match.
    """

    def __init__(self, model: ModelConfig, path: str | os.PathLike | None, greedy: bool = False,
                 weights: dict[str, torch.Tensor] | None = None, name: str | None = None):
        """The weights of the file at ``path``, or (path None) the state dict ``weights`` of a network in
        memory (the learner's, in its evaluation rounds); ``name``: the players' (default: the file's)."""
        self.path = None if path is None else Path(path)
        self.name = name or (f"snapshot:{self.path.name}" if self.path is not None else "policy")
        with torch.random.fork_rng(devices=[]):  # building draws initial weights: the caller's stream is kept
            self.policy = build_policy(model)
        self.policy.networks.requires_grad_(False)
        self.greedy = greedy
        self._stamp: tuple[int, int] | None = None
        self.generator = torch.Generator().manual_seed(0)  # its own stream: the worker's is untouched
        self.step = PolicyStep(self.policy.networks)
        self.session = step_session(model)
        if weights is not None:
            self.policy.networks.load_state_dict(weights)
        self.refresh()

    def seed(self, seed: int) -> None:
        """Restart the stream the policy samples its actions from."""
        self.generator.manual_seed(int(seed))

    def refresh(self) -> None:
        if self.path is None:
            return
        stat = self.path.stat()
        stamp = (stat.st_mtime_ns, stat.st_size)
        if stamp != self._stamp:
            load_policy_weights(self.policy.networks, self.path)
            self._stamp = stamp

    @torch.no_grad()
    def act(self, observations: Sequence[dict], hidden: torch.Tensor, cell: torch.Tensor):
        """Actions for a batch of observations with their LSTM states; returns (actions, hidden, cell)."""
        n = len(observations)
        feed = {part: np.stack([o[part] for o in observations]).astype(np.float32, copy=False)
                for part in ONNX_INPUTS[:6]}
        if self.greedy:
            noise = np.zeros((n, *NOISE_SHAPE), np.float32)
        else:
            noise = gumbel_noise((n,), self.generator).numpy()
        feed.update(h=hidden.numpy(), c=cell.numpy(), noise=noise)
        action, _, _, h_out, c_out = self.session.run(self.step, feed)
        return action, torch.from_numpy(h_out), torch.from_numpy(c_out)


class PolicyPlayer:
    """A frozen policy as a player: its own LSTM state, zeroed at every match."""

    def __init__(self, frozen: FrozenPolicy):
        self.frozen = frozen
        self.name = frozen.name
        size = frozen.policy.config.lstm_size
        self.hidden = torch.zeros(size)
        self.cell = torch.zeros(size)

    def reset(self, seed: int | None) -> None:
        if seed is not None:
            self.frozen.seed(seed)
        self.hidden.zero_()
        self.cell.zero_()

    @property
    def batch_key(self) -> int:
        return id(self.frozen)

    @staticmethod
    def act_batch(players: Sequence[PolicyPlayer], observations: Sequence[dict]) -> list[np.ndarray]:
        """The actions of players of one frozen policy, in one forward pass; each keeps its own state."""
        hidden = torch.stack([p.hidden for p in players])
        cell = torch.stack([p.cell for p in players])
        actions, hidden, cell = players[0].frozen.act(observations, hidden, cell)
        for j, player in enumerate(players):
            player.hidden, player.cell = hidden[j], cell[j]
        return list(actions)

    def act(self, observation: dict) -> np.ndarray:
        return self.act_batch([self], [observation])[0]


def act_all(players: Sequence[Player], observations: Sequence[dict]) -> list[np.ndarray]:
    """Each player's action for its observation; players of one ``batch_key`` (policy players of one
    network, ONNX players of one model) act in one batch."""
    actions: list[np.ndarray | None] = [None] * len(players)
    groups: dict[tuple[type, int], list[int]] = {}
    for i, player in enumerate(players):
        key = getattr(player, "batch_key", None)
        if key is None:
            actions[i] = player.act(observations[i])
        else:
            groups.setdefault((type(player), key), []).append(i)
    for (kind, _), members in groups.items():
        acted = kind.act_batch([players[i] for i in members], [observations[i] for i in members])
        for i, action in zip(members, acted):
            actions[i] = action
    return actions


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


def player_run(spec: str):
    """The config (``league.train.config.TrainConfig``) of the run a ``policy:`` player's weights come from:
    the arena it trained in (map, timeout, rules; where it plays unless told otherwise) and its league's
    ``opponent_nsrl``; None for other players and for weights of no run."""
    if not spec.startswith("policy:"):
        return None
    from league.runs import owning_run, run_config

    run_dir = owning_run(_policy_spec(spec)[0])
    return None if run_dir is None else run_config(run_dir)
