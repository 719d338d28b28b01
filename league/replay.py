"""Replays: everything needed to draw a match, in one compressed ``.npz`` file.

    from league.replay import Replay
    replay = Replay.load("match.npz")
    replay.agents[t, a, replay.field("health")]   # agent a's health at frame t
    replay.time(t)                                 # seconds into the match

A replay has ``T + 1`` frames for a match of ``T`` decisions: frame 0 is the
state after the reset, frame ``t`` the state after the ``t``-th decision,
made with ``actions[t - 1]``. Agents are indexed by spawn slot (``player_0``,
``player_1``), never by player. The layout of every array, and what the match
metadata holds, is in ``docs/replays.md``.

``ReplayRecorder`` is what the match runner (``league.match``) feeds while it
plays; ``resimulate`` plays a replay's actions again from its seed and
returns the replay the arena gives, which equals the original (a test).
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from envs import spaces as sp
from envs.sim import (S_ADS, S_AIRBORNE, S_ALIVE, S_HEALTH, S_LEAN, S_MAG, S_NAV_I, S_NAV_N, S_NAV_RUNNING,
                      S_PITCH, S_POSTURE, S_RELOAD_LEFT, S_RESERVE, S_VISIBLE, S_X, S_Y, S_YAW, S_Z, SHOT_FIELDS)

FORMAT = "arena-league-replay"
VERSION = 1

# Per frame and agent: AGENT_FIELDS[i] is column i of ``Replay.agents``, taken from the core's state column.
AGENT_COLUMNS = {
    "x": S_X, "y": S_Y, "z": S_Z,  # feet, metres
    "yaw": S_YAW, "pitch": S_PITCH,  # view, radians (yaw counter-clockwise from +x)
    "posture": S_POSTURE,  # 0 stand, 1 crouch, 2 prone
    "airborne": S_AIRBORNE,  # 1 in the air (a jump)
    "lean": S_LEAN,  # the lean head's value: 0 none, 1 left, 2 right
    "ads": S_ADS,  # 1 aiming down sights
    "health": S_HEALTH, "mag": S_MAG, "reserve": S_RESERVE,
    "reload_left": S_RELOAD_LEFT,  # seconds of reload to go, 0 when not reloading
    "alive": S_ALIVE,
    "sees_other": S_VISIBLE,  # 1 when this agent sees any part of the other
    "nav_running": S_NAV_RUNNING,  # 1 while a navmesh path is followed
    "nav_next": S_NAV_I,  # index of the next corner of that path
}
AGENT_FIELDS = tuple(AGENT_COLUMNS)
_STATE_COLUMNS = np.array(list(AGENT_COLUMNS.values()))
# Shot rows: the frame the shot belongs to, the agent that fired, then the core's SHOT_FIELDS.
SHOT_COLUMNS = ("frame", "agent") + SHOT_FIELDS
# Depth images are kept in 64 levels (1.6 m steps at the default 100 m range): a 5-minute match's images
# take a megabyte where 256 levels would take two.
DEPTH_LEVELS = 63
ARRAYS = ("agents", "actions", "shots", "path_corners", "path_start", "path_id", "branch", "depth")


class ReplayError(ValueError):
    """A replay file that is missing, not a replay, or from an unknown version."""


@dataclass
class Replay:
    """One match, frame by frame (see the module docstring and ``docs/replays.md``)."""

    meta: dict[str, Any]
    agents: np.ndarray  # (T + 1, 2, len(AGENT_FIELDS)) float32
    actions: np.ndarray  # (T, 2, NUM_HEADS) int8: the nine heads chosen at each decision
    shots: np.ndarray  # (N, len(SHOT_COLUMNS)) float32, one row per round fired
    path_corners: np.ndarray  # (K, 2) float32: every navmesh path followed, one after another
    path_start: np.ndarray  # (P + 1,) int32: path p's corners are path_corners[path_start[p]:path_start[p + 1]]
    path_id: np.ndarray  # (T + 1, 2) int16: the path followed at each frame, -1 none
    branch: np.ndarray  # (T + 1, 2) int8: index into meta["branches"] of a behaviour tree's branch, -1 none
    depth: np.ndarray  # (T + 1, 2, H, W) uint8: each side's depth image, 0 near .. DEPTH_LEVELS at depth_range

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def dt(self) -> float:
        return 1.0 / float(self.meta["config"]["decision_hz"])

    def time(self, frame: int) -> float:
        return frame * self.dt

    @staticmethod
    def field(name: str) -> int:
        return AGENT_FIELDS.index(name)

    def shots_at(self, frame: int) -> np.ndarray:
        """The rounds fired in the decision that led to this frame."""
        lo, hi = np.searchsorted(self.shots[:, 0], [frame, frame + 1])
        return self.shots[lo:hi]

    def path(self, frame: int, agent: int) -> np.ndarray:
        """The corners still ahead on the path agent follows at this frame, (n, 2); empty when none."""
        p = int(self.path_id[frame, agent])
        if p < 0:
            return np.zeros((0, 2), np.float32)
        corners = self.path_corners[self.path_start[p]:self.path_start[p + 1]]
        return corners[int(self.agents[frame, agent, self.field("nav_next")]):]

    def branch_name(self, frame: int, agent: int) -> str | None:
        b = int(self.branch[frame, agent])
        return None if b < 0 else self.meta["branches"][b]

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = json.dumps({"format": FORMAT, "version": VERSION, **self.meta})
        np.savez_compressed(path, meta=np.array(meta), **{k: getattr(self, k) for k in ARRAYS})
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Replay":
        """The replay in a file, or a ReplayError that says in one line what is wrong with it."""
        path = Path(path)
        if not path.is_file():
            raise ReplayError(f"{path}: no such replay file")
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                arrays = {k: data[k] for k in ARRAYS}
        except KeyError as e:
            raise ReplayError(f"{path}: not a replay (no {e.args[0]!r} array)") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as e:
            raise ReplayError(f"{path}: not a replay or damaged ({type(e).__name__}: {e})") from None
        if meta.get("format") != FORMAT:
            raise ReplayError(f"{path}: not a replay (format {meta.get('format')!r}, expected {FORMAT!r})")
        if meta.get("version") != VERSION:
            raise ReplayError(f"{path}: replay version {meta.get('version')!r}; this code reads version {VERSION}")
        if meta.get("agent_fields") != list(AGENT_FIELDS):
            raise ReplayError(f"{path}: its agent fields {meta.get('agent_fields')} differ from {list(AGENT_FIELDS)}")
        meta = {k: v for k, v in meta.items() if k not in ("format", "version")}
        return cls(meta=meta, **arrays)


class ReplayRecorder:
    """Collects one match's frames while it is played; ``finish`` gives the ``Replay``.

    Made right after the env's reset (frame 0); ``record`` after every step, with
    the actions just taken and the players (a player's ``active_branch`` is kept
    when it has one); ``finish`` once the match is over."""

    def __init__(self, env, seed: int, reset_options: dict, players: tuple[str, str], index: int = 0):
        self.env = env
        core = env.core
        config = dataclasses.asdict(core.config)
        config["render_mode"] = None
        self.meta: dict[str, Any] = {
            "config": config,
            "map": {"file": core.config.map_file, "seed": core.config.map_seed,
                    "size": [core.map.width, core.map.height], "terrain": core.config.terrain,
                    "content_hash": core.map.content_hash()},
            "seed": int(seed), "reset_options": reset_options, "region": core.region,
            "players": list(players), "index": int(index),
            "agent_fields": list(AGENT_FIELDS), "shot_columns": list(SHOT_COLUMNS),
            "head_names": list(sp.HEAD_NAMES), "depth_levels": DEPTH_LEVELS,
        }
        self._agents = [core.state[:, _STATE_COLUMNS].astype(np.float32)]
        self._depth = [_depth_bytes(core.depth)]
        self._actions: list[np.ndarray] = []
        self._shots: list[np.ndarray] = []
        self._paths: list[np.ndarray] = []
        self._current_path = [-1, -1]
        self._path_id = [self._follow_paths()]
        self._branches: list[str] = []
        self._branch = [(-1, -1)]

    @property
    def steps(self) -> int:
        return len(self._actions)

    def record(self, actions: np.ndarray, players=(None, None)) -> None:
        """One decision: ``actions`` (2, NUM_HEADS) by agent, and the players by agent."""
        core = self.env.core
        frame = len(self._agents)
        self._actions.append(np.asarray(actions, dtype=np.int8))
        self._agents.append(core.state[:, _STATE_COLUMNS].astype(np.float32))
        self._depth.append(_depth_bytes(core.depth))
        for a in range(2):
            n = int(core.n_shots[a])
            if n:
                rows = np.empty((n, len(SHOT_COLUMNS)), np.float32)
                rows[:, 0], rows[:, 1], rows[:, 2:] = frame, a, core.shots[a, :n]
                self._shots.append(rows)
        self._path_id.append(self._follow_paths())
        self._branch.append(tuple(self._branch_index(getattr(p, "active_branch", None)) for p in players))

    def finish(self, winner: int | None) -> Replay:
        """``winner``: the agent that won, or None for a draw."""
        meta = {**self.meta, "steps": len(self._actions), "winner_agent": -1 if winner is None else int(winner),
                "branches": list(self._branches)}
        meta["outcome"] = "draw" if winner is None else f"{meta['players'][winner]} (player_{winner}) won"
        starts = np.cumsum([0] + [len(p) for p in self._paths]).astype(np.int32)
        corners = np.concatenate(self._paths).astype(np.float32) if self._paths else np.zeros((0, 2), np.float32)
        shots = (np.concatenate(self._shots) if self._shots else np.zeros((0, len(SHOT_COLUMNS)), np.float32))
        actions = (np.stack(self._actions) if self._actions else np.zeros((0, 2, sp.NUM_HEADS), np.int8))
        return Replay(meta=meta, agents=np.stack(self._agents), actions=actions, shots=shots,
                      path_corners=corners, path_start=starts, path_id=np.array(self._path_id, np.int16),
                      branch=np.array(self._branch, np.int8), depth=np.stack(self._depth))

    def _follow_paths(self) -> tuple[int, int]:
        """The path each agent follows now, adding it to the table when it is new."""
        core = self.env.core
        ids = []
        for a in range(2):
            if core.state[a, S_NAV_RUNNING] <= 0:
                ids.append(-1)
                continue
            corners = core.nav_path[a, :int(core.state[a, S_NAV_N])].astype(np.float32)
            p = self._current_path[a]
            if p < 0 or not np.array_equal(self._paths[p], corners):
                self._paths.append(corners)
                p = len(self._paths) - 1
            self._current_path[a] = p
            ids.append(p)
        return tuple(ids)

    def _branch_index(self, name: str | None) -> int:
        if name is None:
            return -1
        if name not in self._branches:
            self._branches.append(name)
        return self._branches.index(name)


def _depth_bytes(depth: np.ndarray) -> np.ndarray:
    return np.round(np.clip(depth, 0.0, 1.0) * DEPTH_LEVELS).astype(np.uint8)


def arena_map_for(replay: Replay):
    """The replay's map, built again from its config (a generated map) or read from its file."""
    from envs import make_config
    from envs.parallel_env import build_map

    map_file = replay.meta["map"]["file"]
    if map_file and not Path(map_file).is_file():
        raise ReplayError(f"the replay's map file {map_file} is missing")
    arena_map = build_map(make_config(replay.meta["config"]))
    if arena_map.content_hash() != replay.meta["map"]["content_hash"]:
        raise ReplayError("the replay's map differs from the one its config builds now (a changed map file or "
                          "map generator)")
    return arena_map


def arena_for(replay: Replay):
    """A fresh env in the replay's arena: its config and map."""
    from envs import parallel_env

    return parallel_env(config=replay.meta["config"], arena_map=arena_map_for(replay))


def resimulate(replay: Replay) -> Replay:
    """Play the replay's actions again from its seed and reset options: the replay the arena gives now."""
    env = arena_for(replay)
    env.reset(seed=replay.meta["seed"], options=replay.meta["reset_options"])
    recorder = ReplayRecorder(env, replay.meta["seed"], replay.meta["reset_options"],
                              tuple(replay.meta["players"]), replay.meta["index"])
    for actions in replay.actions.astype(np.int64):
        if not env.agents:
            raise ReplayError(f"the match ended after {recorder.steps} steps, before the replay's "
                              f"{replay.steps}: the arena no longer plays this match the same way")
        env.step({agent: actions[i] for i, agent in enumerate(env.possible_agents)})
        recorder.record(actions)
    return recorder.finish(env.core.winner())
