"""The scenarios of the paper's measurements, and the recorder that plays them.

* **coverage**: the arena as trained, but both combatants spawn anywhere on the
  map (``spawn_area="map"``) and the timeout is long: where does a player go?
* **shooting range**: a flat, open field of the map's size (``terrain="flat"``);
  the player stands at its centre facing a ``bt_static`` target ``distance``
  metres east. Nobody can die (health is unlimited), so every round fired in an
  episode is measured, not only those before a kill.

:func:`record` plays a list of :class:`Episode` of a player against an opponent,
several side by side (policy players of one network act in one batch), and keeps
the outcome of each, the player's position at every step and every round it fired.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from envs import AGENTS, ArenaConfig, make_config
from envs import sim
from envs.parallel_env import ArenaParallelEnv, build_map
from league.match import DRAW, MatchRecord, MatchResults, player_seed
from league.players import PlayerFactory
from league.train.opponents import act_all

# Health of both sides on the range: no round can kill, so episodes last their full length.
RANGE_HEALTH = 1.0e12
# Columns of a recorded round: the shooter's eye, where the round stopped, the body part it hit
# (-1: none) and the target's torso centre when it was fired (what the shooting rule aims at first).
SHOT_COLUMNS = ("origin_x", "origin_y", "origin_z", "impact_x", "impact_y", "impact_z", "part",
                "target_x", "target_y", "target_z")


@dataclass(frozen=True)
class Episode:
    """One match to play: its seed, the player's spawn slot, and where the two spawn."""

    seed: int
    learner_slot: int = 0  # the player's agent index (player_0 or player_1)
    region: int | None = None  # spawn region 0-7; None: the arena config's
    spawn: tuple | None = None  # ((x, y, yaw) of player_0, of player_1); None: the arena spawns them
    distance: float = 0.0  # range episodes: metres from the player to the target


@dataclass
class Recording:
    """What :func:`record` saw, one entry per episode in the order given."""

    results: MatchResults  # outcomes, from the player's side (player A)
    positions: list[np.ndarray]  # (steps + 1, 2): the player's x, y at reset and after every step
    shots: list[np.ndarray]  # (rounds, len(SHOT_COLUMNS)): every round the player fired


def coverage_arena(arena: ArenaConfig, max_steps: int) -> ArenaConfig:
    """The arena as trained with spawns anywhere on the map and a timeout of ``max_steps``."""
    return make_config(arena, spawn_area="map", max_steps=max_steps)


def coverage_episodes(matches: int, seed: int) -> list[Episode]:
    """``matches`` coverage matches, the player's spawn slot alternating."""
    return [Episode(seed=seed + i, learner_slot=i % 2) for i in range(matches)]


def range_arena(arena: ArenaConfig, steps: int) -> ArenaConfig:
    """The shooting range: the arena's rules on a flat open field of its size, episodes of ``steps``
    decisions, nobody able to die."""
    return make_config(arena, terrain="flat", max_steps=steps,
                       combatant={"max_health": RANGE_HEALTH})


def range_episodes(arena: ArenaConfig, distances: Sequence[float], episodes: int, seed: int) -> list[Episode]:
    """``episodes`` range episodes per distance: the player at the field's centre facing east, the
    target ``distance`` metres east of it facing the player; the player's spawn slot alternates."""
    width, height = arena.map_size
    x, y = width / 2, height / 2
    room = width / 2 - 5.0  # the target keeps clear of the blocked margin along the map's edge
    out = []
    for distance in distances:
        if not 0 < distance <= room:
            raise ValueError(f"paper.range_distances: {distance:g} m does not fit a {width:g} m wide map; "
                             f"expected distances in (0, {room:g}] m")
        shooter, target = (x, y, 0.0), (x + distance, y, math.pi)
        for k in range(episodes):
            slot = k % 2
            spawn = (shooter, target) if slot == 0 else (target, shooter)
            out.append(Episode(seed=seed + len(out), learner_slot=slot, spawn=spawn, distance=float(distance)))
    return out


@dataclass
class _Lane:
    """One episode in progress."""

    env: ArenaParallelEnv
    index: int = -1  # the episode's index in the list; -1: the lane is idle
    episode: Episode | None = None
    observations: dict | None = None
    positions: list | None = None
    shots: list | None = None
    fired: list | None = None  # rounds fired by (player, opponent)
    hits: list | None = None
    recorder: object = None  # league.replay.ReplayRecorder, when the episodes' replays are kept


def record(make_player: PlayerFactory, make_opponent: PlayerFactory, arena: ArenaConfig,
           episodes: Sequence[Episode], lanes: int = 16, replays: str | Path | None = None) -> Recording:
    """Play every episode, ``lanes`` at a time, and record it (see :class:`Recording`).

    Each match's players are fresh from the factories and reset with seeds drawn from the
    episode's seed (``league.match.player_seed``), so a recording is a pure function of the
    factories, the arena config and the episodes. ``replays``: a folder to save each episode's
    replay in (``episode_<index>_seed_<seed>.npz``, ``docs/replays.md``)."""
    if not episodes:
        raise ValueError("record: no episodes to play")
    arena_map = build_map(arena)
    pool = [_Lane(ArenaParallelEnv(arena, arena_map=arena_map)) for _ in range(min(lanes, len(episodes)))]
    players = [(make_player(), make_opponent()) for _ in pool]
    names = tuple(getattr(p, "name", type(p).__name__) for p in players[0])
    records: list[MatchRecord | None] = [None] * len(episodes)
    positions: list[np.ndarray | None] = [None] * len(episodes)
    shots: list[np.ndarray | None] = [None] * len(episodes)
    queue = iter(enumerate(episodes))
    parts = np.empty((3, 5))

    def start(k: int) -> None:
        lane, (player, opponent) = pool[k], players[k]
        index, episode = next(queue, (-1, None))
        lane.index, lane.episode = index, episode
        if episode is None:
            return
        player.reset(player_seed(episode.seed, 0))
        opponent.reset(player_seed(episode.seed, 1))
        # The arena's NSRL rules are the measured player's alone: the opponent plays the same in every arm.
        options = {"nsrl_agents": [AGENTS[episode.learner_slot]]}
        if episode.region is not None:
            options["region"] = episode.region
        if episode.spawn is not None:
            options["spawn"] = [tuple(p) for p in episode.spawn]
        lane.observations, infos = lane.env.reset(seed=episode.seed, options=options)
        lane.positions = [infos[AGENTS[episode.learner_slot]]["position"][:2].copy()]
        if replays is not None:
            from league.replay import ReplayRecorder

            by_agent = names if episode.learner_slot == 0 else names[::-1]
            lane.recorder = ReplayRecorder(lane.env, episode.seed, options, by_agent, index)
        lane.shots, lane.fired, lane.hits = [], [0, 0], [0, 0]

    for k in range(len(pool)):
        start(k)
    while True:
        active = [k for k, lane in enumerate(pool) if lane.episode is not None]
        if not active:
            break
        own = [AGENTS[pool[k].episode.learner_slot] for k in active]
        other = [AGENTS[1 - pool[k].episode.learner_slot] for k in active]
        acts = act_all([players[k][0] for k in active], [pool[k].observations[a] for k, a in zip(active, own)])
        replies = act_all([players[k][1] for k in active], [pool[k].observations[a] for k, a in zip(active, other)])
        for k, me, them, mine, theirs in zip(active, own, other, acts, replies):
            lane = pool[k]
            lane.observations, _, _, _, infos = lane.env.step({me: mine, them: theirs})
            if lane.recorder is not None:
                mover = {me: players[k][0], them: players[k][1]}
                lane.recorder.record(np.stack([mine if a == me else theirs for a in AGENTS]),
                                     tuple(mover[a] for a in AGENTS))
            info = infos[me]
            lane.positions.append(info["position"][:2].copy())
            n = info["num_shots"]
            if n:
                sim.body_parts(lane.env.core.state, AGENTS.index(them), parts)
                torso = (parts[sim.PART_TORSO, 0], parts[sim.PART_TORSO, 1],
                         0.5 * (parts[sim.PART_TORSO, 2] + parts[sim.PART_TORSO, 3]))
                for row in info["shots"][:n]:
                    lane.shots.append((*row[:7], *torso))
            for side, agent in enumerate((me, them)):
                lane.fired[side] += infos[agent]["num_shots"]
                lane.hits[side] += int(infos[agent]["hits"].sum())
            if not lane.env.agents:
                episode = lane.episode
                winner_agent = info["winner"]
                winner = DRAW if winner_agent < 0 else (0 if winner_agent == episode.learner_slot else 1)
                records[lane.index] = MatchRecord(
                    index=lane.index, seed=episode.seed, region=int(info["region"]), players=names,
                    side_a=episode.learner_slot, winner=winner, length=lane.env.core.step_count,
                    shots=tuple(lane.fired), hits=tuple(lane.hits))
                positions[lane.index] = np.array(lane.positions, np.float64)
                shots[lane.index] = np.array(lane.shots, np.float64).reshape(-1, len(SHOT_COLUMNS))
                if lane.recorder is not None:
                    Path(replays).mkdir(parents=True, exist_ok=True)
                    lane.recorder.finish(None if winner_agent < 0 else int(winner_agent)).save(
                        Path(replays) / f"episode_{lane.index:04d}_seed_{episode.seed}.npz")
                    lane.recorder = None
                start(k)
    return Recording(MatchResults(tuple(records)), positions, shots)


def with_rules(arena: ArenaConfig, on: bool) -> ArenaConfig:
    """The arena with both NSRL rules (navmesh and shooting) on, or both off (pure RL)."""
    nsrl = dataclasses.replace(arena.nsrl, navmesh=on, shooting_rules=on)
    return dataclasses.replace(arena, nsrl=nsrl).validate()
