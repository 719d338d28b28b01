"""The PettingZoo ``ParallelEnv`` over ``ArenaCore``: names in, slices out."""

from __future__ import annotations

import functools
import math
import warnings
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from envs import spaces as sp
from envs.actions import in_range
from envs.arena_map import DEFAULT_CELL_SIZE, ArenaMap, generate_map, load_map
from envs.settled import generate_settled_map
from envs.config import ArenaConfig, make_config
from envs.combat import shots_and_hits
from envs.sim import NUM_AGENTS, PART_NAMES, S_HEALTH, S_MAG, ArenaCore

AGENTS = ("player_0", "player_1")
# reset(options=...) keys; the last three change one match only (a curriculum's stage).
RESET_OPTIONS = ("region", "spawn", "nsrl_agents", "depth_agents", "spawn_distance", "intel_ping_s",
                 "penalty_scale")
# What info[agent] holds each step (all fixed-shape numbers so TorchRL can spec them).
INFO_KEYS = {
    "reward_terms": "the step's weighted reward terms, envs.sim.REWARD_TERMS order; they sum to the reward",
    "position": "x, y, z of the agent's feet, metres",
    "health": "health left",
    "ammo": "rounds in the magazine",
    "region": "spawn region of the match, 0-7",
    "shots": "(MAX_SHOTS_PER_STEP, 8) rounds fired this step, envs.sim.SHOT_FIELDS columns; rows past num_shots are 0",
    "num_shots": "rounds fired this step",
    "hits": "rounds that hit the opponent's head, torso, legs this step",
    "kill": "this agent killed the opponent this step",
    "winner": "index of the winning agent once the match is decided, else -1",
}


@functools.lru_cache(maxsize=8)
def _cached_map(width: float, height: float, seed: int, density: float, terrain: str = "generated",
                knobs: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> ArenaMap:
    # Generating the full map takes a moment; vectorised and test envs share it.
    if terrain == "settled":
        settlements, woods, relief = knobs
        return generate_settled_map(width=width, height=height, seed=seed, obstacle_density=density,
                                    settlements=settlements, woods=woods, relief=relief)
    return generate_map(width=width, height=height, seed=seed, obstacle_density=density)


@functools.lru_cache(maxsize=4)
def _flat_map(width: float, height: float) -> ArenaMap:
    cs = DEFAULT_CELL_SIZE
    ground = np.zeros((int(round(height / cs)), int(round(width / cs))), np.float32)
    return ArenaMap.from_arrays(width, height, cs, ground, np.zeros((0, 7), np.float32))


def build_map(config: ArenaConfig) -> ArenaMap:
    if config.map_file:
        return load_map(config.map_file)
    w, h = config.map_size
    if config.terrain == "flat":
        return _flat_map(float(w), float(h))
    return _cached_map(float(w), float(h), int(config.map_seed), float(config.obstacle_density), config.terrain,
                       (float(config.settlements), float(config.woods), float(config.relief)))


class ArenaParallelEnv(ParallelEnv):
    """Two combatants, ``player_0`` and ``player_1``, on one map.

    Actions: ``MultiDiscrete`` of the nine heads in ``envs.spaces.HEAD_NAMES``
    order. Observations: a dict of ``envs.spaces.OBSERVATION_KEYS``; the legal
    values of every head are ``head_masks``. ``reset(options={"region": k})``
    spawns in region k (0-7); ``options={"spawn": [(x0, y0), (x1, y1)]}`` puts
    the agents at given points, facing a random way or, as (x, y, yaw), a given
    one (scenarios such as a shooting range); ``options={"nsrl_agents":
    ["player_0"]}`` applies the config's NSRL rules to those agents only (an
    opponent that plays the same whether or not the learner has the rules);
    ``options={"depth_agents": ["player_0"]}`` renders the depth image of those
    agents only, the others' reading zeros (for a player that never looks at it:
    it is two thirds of an agent's perception).
    For one match, ``"spawn_distance": (min, max)`` metres, ``"intel_ping_s"``
    (each side learns where the other stands every that many seconds; 0 never)
    and ``"penalty_scale"`` (times the human-like penalties' weights, in [0, 1])
    override the config: a curriculum's stage sets them.
    """

    metadata = {"name": "arena_v0", "render_modes": ["rgb_array"], "render_fps": 10, "is_parallelizable": True}

    def __init__(self, config: ArenaConfig | None = None, arena_map: ArenaMap | None = None, **overrides: Any):
        self.config = make_config(config, **overrides)
        self.render_mode = self.config.render_mode
        self.arena_map = arena_map if arena_map is not None else build_map(self.config)
        self.core = ArenaCore(self.config, self.arena_map)
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.observation_spaces = {a: sp.observation_space() for a in self.possible_agents}
        self.action_spaces = {a: sp.action_space() for a in self.possible_agents}
        self._np_random = np.random.default_rng()
        self._actions = np.zeros((NUM_AGENTS, sp.NUM_HEADS), dtype=np.int64)
        self._sizes = np.array(sp.HEAD_SIZES, dtype=np.int64)
        self._staged = np.zeros_like(self._actions)
        self._last_agents: list[str] = []  # the agents of the last reset or step (observations(), infos())
        self._live = frozenset(self.possible_agents)  # who acts in a step: an episode runs with both or ends

    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        # Everything is checked before anything changes: a reset that raises leaves the running episode, the
        # random generator and ``agents`` exactly as they were.
        if seed is not None and not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
                                     and seed >= 0):
            raise ValueError(f"reset: seed={seed!r}, expected a non-negative integer or None")
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset: options={options!r}, expected a dict of option -> value "
                             f"(known: {', '.join(RESET_OPTIONS)}) or None")
        options = dict(options or {})
        region = options.pop("region", self.config.region)
        spawn = options.pop("spawn", None)
        nsrl_agents = options.pop("nsrl_agents", self.possible_agents)
        depth_agents = options.pop("depth_agents", self.possible_agents)
        spawn_distance = options.pop("spawn_distance", None)
        intel_ping_s = options.pop("intel_ping_s", None)
        penalty_scale = options.pop("penalty_scale", 1.0)
        if options:
            # Not an error: PettingZoo's own API test passes options of its own.
            warnings.warn(f"reset: ignoring unknown option(s) {sorted(options)}; known: {', '.join(RESET_OPTIONS)}",
                          stacklevel=2)
        if spawn_distance is not None:
            try:
                lo, hi = (float(v) for v in spawn_distance)
            except (TypeError, ValueError):
                lo = hi = math.nan
            if not (0 < lo <= hi < math.inf):
                raise ValueError(f"reset: spawn_distance={spawn_distance!r}, expected (min, max) metres with "
                                 f"0 < min <= max")
            spawn_distance = (lo, hi)
        if intel_ping_s is not None and not (_is_number(intel_ping_s) and 0 <= intel_ping_s < math.inf):
            raise ValueError(f"reset: intel_ping_s={intel_ping_s!r}, expected seconds >= 0 (0: never) or None")
        if not (_is_number(penalty_scale) and 0 <= penalty_scale <= 1):
            raise ValueError(f"reset: penalty_scale={penalty_scale!r}, expected a number in [0, 1]")
        self._check_agents("nsrl_agents", nsrl_agents, "those the config's NSRL rules apply to")
        self._check_agents("depth_agents", depth_agents, "those whose depth image is rendered")
        # a bool is an int to Python, but region=True is a mistake, not region 1
        if region is not None and not (isinstance(region, (int, np.integer)) and not isinstance(region, (bool, np.bool_))
                                       and 0 <= region < 8):
            raise ValueError(f"reset: region={region!r}, expected a spawn region 0..7 (an integer) or None")
        if spawn is not None:
            try:
                points = np.asarray(spawn, dtype=np.float64)
            except (TypeError, ValueError):
                points = np.zeros(0)
            if points.shape not in ((NUM_AGENTS, 2), (NUM_AGENTS, 3)) or not np.isfinite(points).all():
                raise ValueError(f"reset: spawn={spawn!r}, expected two finite (x, y) points in metres, "
                                 f"or (x, y, yaw) with yaw in radians")
            spawn = points
        # a new seed's generator is adopted only once the core has reset with it
        rng = np.random.default_rng(seed) if seed is not None else self._np_random
        self.core.reset(rng, None if region is None else int(region), spawn,
                        nsrl=[a in nsrl_agents for a in self.possible_agents],
                        depth=[a in depth_agents for a in self.possible_agents], spawn_distance=spawn_distance,
                        intel_ping_s=intel_ping_s, penalty_scale=float(penalty_scale))
        self._np_random = rng
        self.agents = self._last_agents = list(self.possible_agents)
        return self._observations(self.agents), self._infos(None, self.agents)

    def _check_agents(self, option: str, agents: Any, meaning: str) -> None:
        if (isinstance(agents, (str, bytes)) or not isinstance(agents, (list, tuple, set, frozenset))
                or not all(isinstance(a, str) for a in agents) or not set(agents) <= set(self.possible_agents)):
            raise ValueError(f"reset: {option}={agents!r}, expected a list of agents from {self.possible_agents} "
                             f"({meaning})")

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        self._validate(actions)
        core = self.core
        names = self.agents
        self._advance(self._actions)
        return (
            self._observations(names),
            dict(zip(names, core.rewards.tolist())),
            dict.fromkeys(names, core.terminated),
            dict.fromkeys(names, core.truncated),
            self._infos(core.winner(), names),
        )

    def step_array(self, actions: np.ndarray) -> None:
        """``step`` for a runner that reads the core's arrays (``league.match``): both agents' actions as one
        ``(2, NUM_HEADS)`` integer array in ``possible_agents`` order, checked as ``step`` checks them, and
        no dicts built. ``observations()`` and ``infos()`` give what ``step`` would have returned."""
        if not self.agents:
            raise RuntimeError("step_array() called on a finished episode; call reset() first")
        # the fast path takes the caller's array as it is: int64, C order (the kernels' one compiled layout)
        if not (isinstance(actions, np.ndarray) and actions.dtype == np.int64 and actions.shape == self._actions.shape
                and actions.flags.c_contiguous and in_range(actions, self._sizes)):
            try:
                by_agent = {agent: actions[i] for i, agent in enumerate(self.possible_agents)}
            except (TypeError, IndexError, KeyError):
                raise ValueError(f"step_array: actions {actions!r}, expected a ({NUM_AGENTS}, {sp.NUM_HEADS}) integer "
                                 f"array, one row per agent in order {self.possible_agents}") from None
            self._validate(by_agent)
            actions = self._actions
        self._advance(actions)

    def _advance(self, actions: np.ndarray) -> None:
        """Step the core with checked actions; an episode that ends leaves ``agents`` empty."""
        core = self.core
        core.step(actions)
        self._last_agents = self.agents
        if core.terminated or core.truncated:
            self.agents = []

    def observations(self) -> dict[str, dict[str, np.ndarray]]:
        """The observations of the last reset or step, by agent, as fresh arrays."""
        return self._observations(self._last_agents)

    def infos(self) -> dict[str, dict[str, Any]]:
        """The infos of the last reset or step, by agent (``INFO_KEYS``)."""
        return self._infos(self.core.winner(), self._last_agents)

    def _validate(self, actions: dict[str, Any]) -> None:
        """Copy the actions into the buffer, or raise ValueError and change nothing."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        if actions.keys() != self._live:
            unknown = sorted(map(str, set(actions) - set(self.agents)))
            if unknown:
                raise ValueError(f"actions for unknown agent(s) {unknown}; live agents: {self.agents}")
            missing = [a for a in self.agents if a not in actions]
            raise ValueError(f"no action for agent(s) {missing}; every live agent acts each step")
        staged = self._staged
        fast = True
        for i, agent in enumerate(self.possible_agents):
            action = actions[agent]
            if isinstance(action, np.ndarray) and action.dtype.kind in "iu" and action.shape == self._sizes.shape:
                staged[i] = action
            else:
                fast = False
                staged[i] = self._parse(agent, action)
        if fast and not in_range(staged, self._sizes):  # fast path: both agents in one check
            for i, agent in enumerate(self.possible_agents):
                self._parse(agent, actions[agent])  # raises, naming the agent and the head
        self._actions[:] = staged

    def _parse(self, agent: str, action: Any) -> np.ndarray:
        try:
            arr = np.asarray(action)
        except (TypeError, ValueError) as e:  # a ragged list: numpy's message alone does not say whose
            raise ValueError(f"{agent}: action {action!r} is not an array of {sp.NUM_HEADS} integers ({e}); "
                             f"expected one value per head in order {', '.join(sp.HEAD_NAMES)}") from None
        if arr.shape != (sp.NUM_HEADS,):
            raise ValueError(f"{agent}: action has shape {arr.shape}, expected ({sp.NUM_HEADS},): one value per "
                             f"head in order {', '.join(sp.HEAD_NAMES)}")
        if arr.dtype.kind not in "iuf" or arr.dtype == np.bool_:
            raise ValueError(f"{agent}: action has dtype {arr.dtype}, expected integers")
        if arr.dtype.kind == "f":
            if not np.all(np.isfinite(arr)):
                h = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise ValueError(f"{agent}: head {sp.HEAD_NAMES[h]!r} is {arr[h]}, expected an integer in "
                                 f"[0, {sp.HEAD_SIZES[h] - 1}]")
            if not np.all(arr == np.round(arr)):
                h = int(np.flatnonzero(arr != np.round(arr))[0])
                raise ValueError(f"{agent}: head {sp.HEAD_NAMES[h]!r} is {arr[h]}, expected an integer in "
                                 f"[0, {sp.HEAD_SIZES[h] - 1}]")
        ints = arr.astype(np.int64)
        bad = (ints < 0) | (ints >= self._sizes)
        if bad.any():
            h = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{agent}: head {sp.HEAD_NAMES[h]!r} is {arr[h]}, expected an integer in "
                             f"[0, {sp.HEAD_SIZES[h] - 1}] ({', '.join(sp.HEADS[h].values)})")
        return ints

    def _observations(self, agents: list[str]) -> dict[str, dict[str, np.ndarray]]:
        c = self.core
        # Fresh arrays: a caller keeping an observation must not see it change on the next step.
        parts = {"basic": c.basic.copy(), "opponent": c.opponent.copy(), "env": c.env.copy(),
                 "depth": c.depth.copy(), "lidar": c.lidar.copy(), "head_masks": c.masks.copy()}
        return {agent: {key: value[i] for key, value in parts.items()} for i, agent in enumerate(agents)}

    def _infos(self, winner: int | None, agents: list[str]) -> dict[str, dict[str, Any]]:
        """Per-step facts for measurement, by agent, as fixed-shape numbers (TorchRL turns every info key
        into a spec): see INFO_KEYS. Fresh arrays, each built once for both agents."""
        c = self.core
        counts = c.n_shots.tolist()
        shots = np.zeros(c.shots.shape, np.float32)
        hits = np.zeros((NUM_AGENTS, len(PART_NAMES)), np.int64)
        shots_and_hits(c.shots, c.n_shots, shots, hits)
        terms = c.reward_terms.astype(np.float32)
        positions = c.state[:, :3].astype(np.float32)
        health, ammo = c.state[:, S_HEALTH].tolist(), c.state[:, S_MAG].tolist()
        region, won = c.region, -1 if winner is None else winner
        return {agent: {
            "reward_terms": terms[i],
            "position": positions[i],
            "health": health[i],
            "ammo": int(ammo[i]),
            "region": region,
            "shots": shots[i],
            "num_shots": counts[i],
            "hits": hits[i],
            "kill": winner == i,
            "winner": won,
        } for i, agent in enumerate(agents)}

    def render(self):
        if self.render_mode is None:
            return None
        from envs.render import render_top_down
        return render_top_down(self.core)

    def close(self):
        pass

    @property
    def unwrapped(self):
        return self


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def parallel_env(**overrides: Any) -> ArenaParallelEnv:
    """The arena as a PettingZoo ``ParallelEnv``; keywords override ``ArenaConfig``."""
    return ArenaParallelEnv(**overrides)
