"""The scenarios of the paper's measurements, and the recorder that plays them.

* **coverage**: the arena as trained, but both combatants spawn anywhere on the
  map (``spawn_area="map"``) and the timeout is long: where does a player go?
* **shooting range**: a flat, open field of the map's size (``terrain="flat"``);
  the player stands at its centre facing a ``bt_static`` target ``distance``
  metres east. Nobody can die (health is unlimited), so every round fired in an
  episode is measured, not only those before a kill.

:func:`record` plays a list of matches (``league.match.MatchSpec``) of a player against
an opponent through the match runner, several side by side (policy players of one
network act in one batch), and keeps the outcome of each, the player's position at
every step and every round it fired.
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
from league.match import A, MatchResults, MatchSpec, play_matches
from league.players import PlayerFactory

# Health of both sides on the range: no round can kill, so episodes last their full length.
RANGE_HEALTH = 1.0e12
# Columns of a recorded round: the shooter's eye, where the round stopped, the body part it hit
# (-1: none) and the target's torso centre when it was fired (what the shooting rule aims at first).
SHOT_COLUMNS = ("origin_x", "origin_y", "origin_z", "impact_x", "impact_y", "impact_z", "part",
                "target_x", "target_y", "target_z")


@dataclass
class Recording:
    """What :func:`record` saw, one entry per match in the order given."""

    results: MatchResults  # outcomes, from the player's side (player A)
    positions: list[np.ndarray]  # (steps + 1, 2): the player's x, y at reset and after every step
    shots: list[np.ndarray]  # (rounds, len(SHOT_COLUMNS)): every round the player fired


def coverage_arena(arena: ArenaConfig, max_steps: int) -> ArenaConfig:
    """The arena as trained with spawns anywhere on the map and a timeout of ``max_steps``."""
    return make_config(arena, spawn_area="map", max_steps=max_steps)


def coverage_episodes(matches: int, seed: int) -> list[MatchSpec]:
    """``matches`` coverage matches, the player's spawn slot alternating."""
    return [MatchSpec(seed=seed + i, side_a=i % 2) for i in range(matches)]


def range_arena(arena: ArenaConfig, steps: int) -> ArenaConfig:
    """The shooting range: the arena's rules on a flat open field of its size, episodes of ``steps``
    decisions, nobody able to die."""
    return make_config(arena, terrain="flat", max_steps=steps,
                       combatant={"max_health": RANGE_HEALTH})


def range_episodes(arena: ArenaConfig, distances: Sequence[float], episodes: int, seed: int) -> list[MatchSpec]:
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
            spawn = [shooter, target] if slot == 0 else [target, shooter]  # (player_0's, player_1's)
            out.append(MatchSpec(seed=seed + len(out), side_a=slot, options={"spawn": spawn}))
    return out


def range_distance(spec: MatchSpec) -> float:
    """The metres between the player and the target of a range episode."""
    (x0, y0, _), (x1, y1, _) = spec.options["spawn"]
    return float(round(math.hypot(x1 - x0, y1 - y0), 6))


def record(make_player: PlayerFactory, make_opponent: PlayerFactory, arena: ArenaConfig,
           episodes: Sequence[MatchSpec], lanes: int = 16, replays: str | Path | None = None,
           opponent_nsrl: bool = False) -> Recording:
    """Play every match, ``lanes`` at a time (``league.match.play_matches``), and record it (see
    :class:`Recording`): a pure function of the factories, the arena config and the matches (and ``lanes``).
    ``opponent_nsrl``: whether a scripted opponent gets the arena's NSRL rules too (by default the rules
    are the measured player's alone: the opponent plays the same in every arm). ``replays``: a folder to
    save each match's replay in (``docs/replays.md``)."""
    if not episodes:
        raise ValueError("record: no episodes to play")
    positions: list[np.ndarray | None] = [None] * len(episodes)
    shots: list[np.ndarray | None] = [None] * len(episodes)
    track: dict[int, tuple[list, list]] = {}  # lane -> (positions, rounds) of its match so far
    parts = np.empty((3, 5))

    def on_start(pool, lane: int, infos: dict) -> None:
        me = pool.playing[lane].agents[A]
        track[lane] = ([infos[me]["position"][:2].copy()], [])

    def on_step(pool, lane: int, infos: dict) -> None:
        playing = pool.playing[lane]
        me, them = playing.agents
        moved, rounds = track[lane]
        info = infos[me]
        moved.append(info["position"][:2].copy())
        n = info["num_shots"]
        if n:  # where the target's torso was when the rounds were fired
            sim.body_parts(pool.arenas[lane].core.state, AGENTS.index(them), parts)
            torso = (parts[sim.PART_TORSO, 0], parts[sim.PART_TORSO, 1],
                     0.5 * (parts[sim.PART_TORSO, 2] + parts[sim.PART_TORSO, 3]))
            rounds.extend((*row[:7], *torso) for row in info["shots"][:n])
        if playing.outcome is not None:
            positions[playing.index] = np.array(moved, np.float64)
            shots[playing.index] = np.array(rounds, np.float64).reshape(-1, len(SHOT_COLUMNS))

    results = play_matches(make_player, make_opponent, specs=list(episodes), arena=arena, lanes=lanes,
                           opponent_nsrl=opponent_nsrl, replays=replays, on_start=on_start, on_step=on_step)
    return Recording(results, positions, shots)


def with_rules(arena: ArenaConfig, on: bool) -> ArenaConfig:
    """The arena with both NSRL rules (navmesh and shooting) on, or both off (pure RL)."""
    nsrl = dataclasses.replace(arena.nsrl, navmesh=on, shooting_rules=on)
    return dataclasses.replace(arena, nsrl=nsrl).validate()
