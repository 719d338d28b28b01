"""Training matches as one batched TorchRL env, seen from the learner's seat.

``MatchEnv`` is the TorchRL face of the match runner (``league.match.MatchLanes``):
``lanes`` matches side by side (batch size ``[lanes]``), the two players of a
match grouped as ``"player"`` with two **seats**, the runner's players A and B:

* seat 0 is always the learner (player A). It drives agent ``player_0`` and
  ``player_1`` in turn, match after match (and lane against lane), so the
  policy never learns one side of the spawn only;
* seat 1 is the opponent of the match (player B), chosen by the env's
  :class:`~league.train.opponents.OpponentSource` when the match starts. A
  ``league.players.Player`` opponent acts inside the runner from its own
  observation (the action the policy wrote for seat 1 is ignored); in mirror
  self-play the policy's seat-1 action is played and both seats are the
  learner. Which agents get the NSRL rules is the runner's
  ``league.match.nsrl_agents``, as in every other match.

``("player", "learner")`` marks the seats whose transitions train the
learner. The policy reads the same keys as over ``PettingZooWrapper``
(``("player", "observation", part)``, ``("player", "action")``), so
``models.policy`` works unchanged.

A match ends when one side dies or at the arena's timeout: both are outcomes
of the game (a timeout is a draw with its own reward, and the time left is
observed), so both set ``terminated``; nothing is ``truncated``.

Per match the env also reports, for logging and the league: the opponent's
kind and id, the spawn region, the learner's agent index (``learner_slot``), the reset seed, the
match length and, at the match's last step, the learner's ``outcome`` (``league.match``: 1 won, 0 draw,
-1 lost);
per seat, the running totals of return, each reward term, rounds fired, hits
and navmesh path choices.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Categorical, Composite, MultiCategorical, Unbounded
from torchrl.envs import EnvBase

from envs import ArenaConfig
from envs import spaces as sp
from envs.sim import REWARD_TERMS
from league.match import MatchLanes, MatchSpec
from league.matchmaking import LEARNER_NAME, MIRROR
from league.train.opponents import Matchup, OpponentSource

SEATS = 2  # seat 0: the learner; seat 1: its opponent
LEARNER, OPPONENT = 0, 1
# path_type value -> whether it asks for a navmesh path.
_IS_NAVMESH = np.isin(np.arange(sp.HEADS[sp.H_PATH_TYPE].size),
                      [sp.PATH_NAVMESH_TARGET, sp.PATH_NAVMESH_KEEP, sp.PATH_NAVMESH_COVER])
# Per-seat running totals of a match: name -> width.
SEAT_TOTALS = {"episode_return": 1, "episode_terms": len(REWARD_TERMS), "episode_shots": 1, "episode_hits": 1,
               "episode_navmesh": 1}
# Per-match facts at the root: int64 [lanes, 1] each.
MATCH_FACTS = ("opponent_kind", "opponent_id", "region", "learner_slot", "seed", "match_steps", "outcome")
_PARTS = ("basic", "opponent", "env", "depth", "lidar")
_SHAPES = {"basic": (sp.BASIC.size,), "opponent": (sp.OPPONENT.size,), "env": (sp.ENV.size,),
           "depth": sp.DEPTH_SHAPE, "lidar": sp.LIDAR_SHAPE}
# The depth image, four fifths of a step's bytes, is carried in half precision (a depth of up to
# 100 m to within a few cm): batches move through shared memory, or Ray's object store, at 60 %
# of the size. The encoder reads it as float32.
_DTYPES = {"depth": torch.float16}


@dataclass
class _Lane:
    """What the env keeps of one lane's match beside the runner's (``league.match.MatchLanes``)."""

    matchup: Matchup | None = None
    matches: int = 0  # matches started in this lane
    steps: int = 0
    outcome: int = 0  # the learner's, once over: WIN, DRAW or LOSS (league.match)


class MatchEnv(EnvBase):
    """``lanes`` training matches with the learner in seat 0 (see the module doc)."""

    def __init__(self, arena: ArenaConfig, lanes: int, opponents: OpponentSource, seed: int = 0,
                 opponent_nsrl: bool = True, replays: str | Path | None = None):
        super().__init__(batch_size=torch.Size([lanes]), device="cpu")
        self.opponents = opponents
        # the matches themselves: the learner is player A (seat 0, acted from outside), its opponent player B;
        # replays: a directory to save every finished match's replay in (evaluation rounds; never training)
        self.pool = MatchLanes(arena, lanes, opponent_nsrl=opponent_nsrl, replays=replays)
        self.started = 0  # matches started, over every lane (a replay's index)
        self.lanes = [_Lane() for _ in range(lanes)]
        self.rng = np.random.default_rng(seed)
        # Running totals of each lane's match: SEAT_TOTALS name -> [lanes, SEATS, width].
        self.totals = {name: np.zeros((lanes, SEATS, width), np.float32) for name, width in SEAT_TOTALS.items()}
        self._make_specs(lanes)

    def _make_specs(self, n: int) -> None:
        group = (n, SEATS)
        parts = {p: Unbounded(shape=(*group, *_SHAPES[p]), dtype=_DTYPES.get(p, torch.float32)) for p in _PARTS}
        parts[sp.OBSERVATION_KEYS[-1]] = Binary(n=sp.MASK_SIZE, shape=(*group, sp.MASK_SIZE), dtype=torch.int8)
        seat = {"observation": Composite(parts, shape=group),
                "learner": Categorical(2, shape=(*group, 1), dtype=torch.bool)}
        seat |= {name: Unbounded(shape=(*group, width)) for name, width in SEAT_TOTALS.items()}
        facts = {name: Unbounded(shape=(n, 1), dtype=torch.int64) for name in MATCH_FACTS}
        self.observation_spec = Composite(player=Composite(seat, shape=group), **facts, shape=(n,))
        self.action_spec = Composite(
            player=Composite(action=MultiCategorical(nvec=list(sp.HEAD_SIZES), shape=(*group, sp.NUM_HEADS),
                                                     dtype=torch.int64), shape=group), shape=(n,))
        self.reward_spec = Composite(player=Composite(reward=Unbounded(shape=(*group, 1)), shape=group), shape=(n,))
        flag = Categorical(2, shape=(n, 1), dtype=torch.bool)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(n,))

    def _set_seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    # -- matches ------------------------------------------------------------

    def _start_match(self, index: int) -> None:
        lane = self.lanes[index]
        lane.matchup = matchup = self.opponents(index, self.rng)
        side = (index + lane.matches) % 2  # the learner's agent: player_0 and player_1 in turn
        lane.matches += 1
        spec = MatchSpec(seed=int(self.rng.integers(2 ** 31 - 1)), region=matchup.region, side_a=side,
                         options=dict(matchup.options))  # a curriculum stage's conditions (spawn distance, pings...)
        opponent = LEARNER_NAME if matchup.player is None else getattr(matchup.player, "name", "opponent")
        self.pool.start(index, spec, (None, matchup.player), (LEARNER_NAME, opponent), self.started)
        self.started += 1
        for totals in self.totals.values():
            totals[index] = 0.0
        lane.steps = 0
        lane.outcome = 0

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        for index in range(len(self.lanes)):
            if reset is None or reset[index].any():
                self._start_match(index)
        return self._output(done=np.zeros(len(self.lanes), bool), rewards=None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        played = tensordict.get(("player", "action")).numpy().copy()
        lanes, pool = self.lanes, self.pool
        scripted = [i for i, lane in enumerate(lanes) if lane.matchup.player is not None]
        if scripted:  # the opponents the env holds act from their own observations (in one batch)
            played[scripted, OPPONENT] = pool.act(scripted)[scripted, OPPONENT]
        n = len(lanes)
        rewards = np.zeros((n, SEATS, 1), np.float32)
        step_totals = {name: np.zeros((n, SEATS, width), np.float32) for name, width in SEAT_TOTALS.items()}
        done = np.zeros(n, bool)
        # lanes of one spawn region one after another: their rays walk the same part of the map, which the
        # cache then still holds (collection 5% faster at 32 lanes; the order changes no lane's numbers)
        for i in sorted(range(n), key=lambda i: pool.playing[i].region):
            lane = lanes[i]
            fired, hits = pool.step(i, played[i])
            lane.steps += 1
            # the rest from the arena's arrays, by seat (the infos by agent would be built for this alone)
            core, order = pool.arenas[i].core, pool.playing[i].order
            rewards[i, :, 0] = core.rewards[order]
            step_totals["episode_terms"][i] = core.reward_terms[order]
            step_totals["episode_shots"][i, :, 0] = fired
            step_totals["episode_hits"][i, :, 0] = hits
            outcome = pool.outcome(i)
            if outcome is not None:
                done[i] = True
                lane.outcome = outcome.outcome
        step_totals["episode_return"] = rewards
        step_totals["episode_navmesh"] = _IS_NAVMESH[played[..., sp.H_PATH_TYPE]][..., None]
        for name, value in step_totals.items():
            self.totals[name] += value
        return self._output(done=done, rewards=rewards)

    # -- output -------------------------------------------------------------

    def _output(self, done: np.ndarray, rewards: np.ndarray | None) -> TensorDict:
        n = len(self.lanes)
        # every lane's observations straight from its core's arrays (rows by agent, named as the parts),
        # gathered by seat
        cores = [arena.core for arena in self.pool.arenas]
        by_seat = (np.arange(n)[:, None], np.stack([self.pool.playing[i].order for i in range(n)]))
        parts = {p: torch.from_numpy(np.stack([getattr(core, p) for core in cores])[by_seat]) for p in _PARTS}
        parts["depth"] = parts["depth"].to(torch.float16)  # (torch's cast: about 15 times numpy's)
        masks = np.stack([core.masks for core in cores])[by_seat]
        learner = np.ones((n, SEATS, 1), bool)
        facts = np.empty((len(MATCH_FACTS), n, 1), np.int64)
        for i, lane in enumerate(self.lanes):
            m, playing = lane.matchup, self.pool.playing[i]
            learner[i, OPPONENT] = m.kind == MIRROR
            facts[:, i, 0] = (m.kind, m.opponent_id, playing.region, playing.spec.side_a, playing.spec.seed,
                              lane.steps, lane.outcome)
        seat = {("observation", p): a for p, a in parts.items()}
        seat[("observation", "head_masks")] = torch.from_numpy(masks)
        seat["learner"] = torch.from_numpy(learner)
        seat |= {name: torch.from_numpy(a.copy()) for name, a in self.totals.items()}
        flags = torch.from_numpy(done).unsqueeze(-1)
        out = TensorDict({name: torch.from_numpy(facts[k]) for k, name in enumerate(MATCH_FACTS)}, batch_size=[n])
        out.set("player", TensorDict(seat, batch_size=[n, SEATS]))
        if rewards is not None:
            out.set(("player", "reward"), torch.from_numpy(rewards))
        out.set("done", flags)
        out.set("terminated", flags.clone())
        out.set("truncated", torch.zeros_like(flags))
        return out
