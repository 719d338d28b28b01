"""The simulation core: two combatants on a map, as arrays indexed by agent.

``ArenaCore`` knows nothing of PettingZoo. Its state is one float64 array
``state[agent, column]`` (the ``S_*`` columns of ``envs.layout``) plus a few
small arrays; ``step(actions)`` takes an int array ``(2, NUM_HEADS)`` and
writes the observation, mask, reward and event buffers in place. The hot work
is numba-compiled, one module per concern:

| module | what it holds |
| --- | --- |
| ``envs.layout`` | state columns, parameters, postures, body parts, reward terms, observation offsets |
| ``envs.body`` | ground height, where a body fits, the eye, body parts, rays against bodies |
| ``envs.dynamics`` | the step: decisions, movement and collision, navmesh steering, footsteps |
| ``envs.combat`` | spread, reloading, the shooting rule, a shot and its damage |
| ``envs.perception`` | visibility and memory of the opponent, the depth image, the lidar ring |
| ``envs.observation`` | the observation vectors, and the kernel that writes every observation |
| ``envs.masks`` | the legal values of every head |
| ``envs.rewards`` | the reward terms |

This module re-exports their names, so ``sim.S_X`` and ``sim.eye_position``
read as before.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numba import njit

from envs import spaces as sp
from envs.arena_map import ArenaMap, spawn_regions
from envs.config import ArenaConfig
from envs.layout import *  # noqa: F403 (re-exported: the state layout is every kernel's vocabulary)
from envs.navmesh import MAX_PATH_CORNERS, Navmesh
from envs.map_stats import reachable
from envs.raycast import NO_ROOFS, build_pyramid, line_of_sight  # noqa: F401 (line_of_sight re-exported)
# the kernel modules' names that the core and the rest of the project use as sim.<name>
from envs.body import (BODY_SEPARATION, PART_POINTS, _blocked_at, _wrap, body_fits, body_parts, eye_position, ground_at,
                       part_in_sight, part_point, ray_body)
from envs.combat import AIM_PRIORITY, _angle_to_target
from envs.dynamics import NAV_STALL_STEPS, step_kernel
from envs.observation import observe_kernel
from envs.perception import ROOM_ROOF_BELOW_M, indoor_spots, perceive_kernel, sense_kernel
from envs.rewards import _aim_angle, reward_kernel

# -- numba's cache knows only each function's own file ---------------------------
# A kernel inlines jitted functions of the other kernel modules and freezes constants of
# envs/spaces.py and envs/layout.py, but numba keys a cached function on its own source file only:
# a change to another module would leave stale compiled kernels in the cache. A stamp of all their
# sources next to the cache drops it when any of them changes.
KERNEL_SOURCES = ("spaces.py", "layout.py", "raycast.py", "body.py", "combat.py", "dynamics.py", "perception.py",
                  "observation.py", "masks.py", "rewards.py", "sim.py")


def _drop_stale_kernel_cache() -> None:
    import hashlib
    from pathlib import Path

    here = Path(__file__).resolve().parent
    digest = hashlib.sha256(b"".join((here / name).read_bytes() for name in KERNEL_SOURCES)).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "kernels.stamp"
    try:
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for path in cache.glob("*.nb[ic]"):
            path.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: numba falls back to compiling in memory anyway
        pass


_drop_stale_kernel_cache()

# A roof narrower than this (half its width, m) is a door's or a window's lintel, not a room to search.
ROOM_MIN_HALF_M = 1.5


@njit(cache=True)
def mark_visited_kernel(st, visits, x0, y0, w, h, rooms, room_visits):
    """Each agent has visited the search cell it stands in and the eight round
    it (it saw them on the way): visits is (agents, ny, nx) over cells w x h from (x0, y0). A room
    (``rooms``: rows of cx, cy, half_length, half_width, yaw) is visited only from inside: walls hide it
    from the cells round it."""
    ny, nx = visits.shape[1], visits.shape[2]
    for a in range(visits.shape[0]):
        x, y = st[a, S_X], st[a, S_Y]
        i, j = int(math.floor((x - x0) / w)), int(math.floor((y - y0) / h))
        for jj in range(max(j - 1, 0), min(j + 2, ny)):
            for ii in range(max(i - 1, 0), min(i + 2, nx)):
                visits[a, jj, ii] += 1
        for r in range(rooms.shape[0]):
            dx, dy = x - rooms[r, 0], y - rooms[r, 1]
            c, s = math.cos(rooms[r, 4]), math.sin(rooms[r, 4])
            if abs(dx * c + dy * s) <= rooms[r, 2] and abs(-dx * s + dy * c) <= rooms[r, 3]:
                room_visits[a, r] += 1


@njit(cache=True)
def navmesh_bookkeeping_kernel(st, world, actions, slice_steps, time_limit):
    """The per-step part of the navmesh rule, on the state: a running path ends when the opponent is in
    sight, after ``time_limit`` seconds or NAV_STALL_STEPS decisions without progress; on a slice step (every
    ``slice_steps`` decisions) a keep request resumes the kept path. Returns the agents (bit a set) whose
    request on this slice needs a new path, which the caller finds (``ArenaCore._navmesh_decisions``)."""
    t = world[W_TIME]
    on_slice = int(world[W_STEP]) % slice_steps == 0
    search = 0
    for a in range(NUM_AGENTS):
        if st[a, S_NSRL] == 0:
            # the rules do not apply to this agent: its path_type values are masked, and a masked value sent
            # anyway must not start a path (as the shooting rule checks S_NSRL too)
            st[a, S_NAV_RUNNING] = 0.0
            continue
        if st[a, S_NAV_RUNNING] > 0:
            moved = math.hypot(st[a, S_DISP_F], st[a, S_DISP_L]) > 0.05
            st[a, S_NAV_STALL] = 0.0 if moved else st[a, S_NAV_STALL] + 1
            if (st[a, S_VISIBLE] > 0 or t - st[a, S_NAV_T0] >= time_limit
                    or st[a, S_NAV_STALL] >= NAV_STALL_STEPS):
                st[a, S_NAV_RUNNING] = 0.0  # the fight takes over, the path took too long, or it is stuck
            continue
        request = actions[a, sp.H_PATH_TYPE]
        if not on_slice or request == sp.PATH_ATOMIC:
            continue
        if request == sp.PATH_NAVMESH_KEEP:
            if st[a, S_NAV_I] < st[a, S_NAV_N]:
                st[a, S_NAV_RUNNING], st[a, S_NAV_T0], st[a, S_NAV_STALL] = 1.0, t, 0.0
            continue
        search |= 1 << a
    return search


# A map's derived read-only grids (the rays' max-mipmap pyramid, the 2 m pooled grids), built once per
# map: arenas of one map side by side (a match runner's lanes) share them instead of each taking ~0.2 s.
_MAP_GRIDS: "weakref.WeakKeyDictionary[ArenaMap, tuple]" = weakref.WeakKeyDictionary()
# ... and its navmesh search areas (ArenaCore._search_area), by area: read-only too
_SEARCH_AREAS: "weakref.WeakKeyDictionary[ArenaMap, dict]" = weakref.WeakKeyDictionary()


def _map_grids(arena_map: ArenaMap) -> tuple:
    """(pyramid tops, pyramid levels, obstacle height 2 m, ground 2 m, not spawnable, indoor cover spots) of the
    map, cached per map object. Spawnable cells are the walkable ones of the map's largest connected piece: a
    match never starts in a pocket the other side cannot reach (a hilltop ringed by cliffs)."""
    grids = _MAP_GRIDS.get(arena_map)
    if grids is None:
        tops, levels = build_pyramid(arena_map.top, arena_map.ceiling)
        # (left writeable: numba compiles read-only arrays as another type; nothing writes them)
        no_spawn = ~reachable(arena_map)
        indoor = indoor_spots(arena_map.roofs, arena_map.blocked, no_spawn, arena_map.cell_size)
        grids = (tops, levels, *_pool_local_grids(arena_map.top, arena_map.ground, 4), no_spawn, indoor)
        _MAP_GRIDS[arena_map] = grids
    return grids


def search_rooms(roofs: np.ndarray, spots: np.ndarray, area: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The rooms of a search area (``x0, y0, x1, y1``): roofs low enough to stand under
    (``perception.ROOM_ROOF_BELOW_M``) and wide enough for a body, with their centre in the area and a
    spot to crouch in (``spots``, ``perception.indoor_spots``). Returns (rooms (R, 5): cx, cy,
    half_length, half_width, yaw; goals (R, 2): the spot nearest each room's centre)."""
    x0, y0, x1, y1 = area
    rooms, goals = [], []
    for cx, cy, hl, hw, yaw, bottom, _ in np.asarray(roofs, np.float64).reshape(-1, 7):
        if bottom >= ROOM_ROOF_BELOW_M or min(hl, hw) < ROOM_MIN_HALF_M or not (x0 <= cx < x1 and y0 <= cy < y1):
            continue
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = spots[:, 0] - cx, spots[:, 1] - cy
        inside = (np.abs(dx * c + dy * s) <= hl) & (np.abs(-dx * s + dy * c) <= hw)
        if inside.any():
            nearest = np.flatnonzero(inside)[np.argmin(np.hypot(dx, dy)[inside])]
            rooms.append((cx, cy, hl, hw, yaw))
            goals.append(spots[nearest])
    return np.array(rooms, np.float64).reshape(-1, 5), np.array(goals, np.float64).reshape(-1, 2)


class ArenaCore:
    """Two combatants on one map; arrays in, arrays out."""

    def __init__(self, config: ArenaConfig, arena_map: ArenaMap):
        self.config = config
        self.map = arena_map
        cs = arena_map.cell_size
        self.cell_size = cs
        (self.tops, self.levels, self.obstacle_height_2m, self.ground_2m, self._no_spawn,
         self.indoor_spots) = _map_grids(arena_map)
        # the roof grid, or for a map without roofs the one-cell NO_ROOFS that lets the walks skip it
        self.ceiling = arena_map.ceiling if len(arena_map.roofs) else NO_ROOFS
        self.regions = spawn_regions(arena_map.width, arena_map.height)
        self.params = self._params(config, arena_map)
        self.base_reward_weights = np.array([getattr(config.rewards, n) for n in REWARD_TERMS], dtype=np.float64)
        self.reward_weights = self.base_reward_weights.copy()  # this match's (reset's penalty_scale)
        self.spawn_distance = config.spawn_distance  # this match's (reset's spawn_distance)
        self.intel_ping_s = config.intel_ping_s  # this match's (reset's intel_ping_s)

        n = NUM_AGENTS
        self.state = np.zeros((n, NUM_STATE))
        self.world = np.zeros(NUM_WORLD)
        self.track = np.zeros((n, TRACK_LEN, 3))
        self.prev_action = np.zeros((n, sp.NUM_HEADS), dtype=np.int64)
        self.basic = np.zeros((n, sp.BASIC.size), np.float32)
        self.opponent = np.zeros((n, sp.OPPONENT.size), np.float32)
        self.env = np.zeros((n, sp.ENV.size), np.float32)
        self.depth = np.zeros((n,) + sp.DEPTH_SHAPE, np.float32)
        # whose depth image is rendered (reset's ``depth``): two thirds of an agent's perception, and a scripted
        # player never reads it; an agent without one reads zeros
        self.depth_on = np.ones(n, np.bool_)
        self.lidar = np.zeros((n,) + sp.LIDAR_SHAPE, np.float32)
        self.masks = np.ones((n, sp.MASK_SIZE), np.int8)
        self.reward_terms = np.zeros((n, len(REWARD_TERMS)))
        self.shots = np.zeros((n, MAX_SHOTS_PER_STEP, NUM_SHOT_FIELDS))
        self.n_shots = np.zeros(n, dtype=np.int64)
        self.jitter = np.zeros(n, dtype=np.bool_)
        # per-ray lidar results (distance, kind, obstacle height) reused by the env vector
        self.lidar_kind = np.zeros((n, sp.LIDAR_RAYS), dtype=np.int64)
        self.lidar_dist_height = np.zeros((n, 2, sp.LIDAR_RAYS))
        column_angles = 0.5 * math.radians(config.view_fov_deg) * (1.0 - (2.0 * np.arange(DEPTH_W) + 1.0) / DEPTH_W)
        self.column_dirs = np.stack([np.cos(column_angles), np.sin(column_angles)], axis=1)
        self.nav_path = np.zeros((n, MAX_PATH_CORNERS, 2))
        # navmesh search over this match's search area (the spawn region, or the map), a grid of cells:
        # their centres (ny, nx, 2), which are walkable, and each agent's visits (n, ny, nx)
        self._search_key = None  # (x0, y0, nx, ny) of the grid below, reused while the area stays
        self._search_centres = np.zeros((0, 0, 2))
        self._search_walkable = np.zeros((0, 0), dtype=bool)
        self._search_visits = np.zeros((n, 0, 0), dtype=np.int64)
        # ... and its rooms, searched from inside: (R, 5) cx, cy, half_length, half_width, yaw, each room's
        # goal (a spot to crouch in, R x 2) and each agent's visits (n, R)
        self._search_rooms = np.zeros((0, 5))
        self._search_room_goals = np.zeros((0, 2))
        self._search_room_visits = np.zeros((n, 0), dtype=np.int64)
        self.navmesh = Navmesh.for_map(arena_map) if config.nsrl.navmesh else None
        self.terminated = False
        self.truncated = False
        self.rng = np.random.default_rng()

    @staticmethod
    def _params(c: ArenaConfig, m: ArenaMap) -> np.ndarray:
        p = np.zeros(NUM_PARAMS)
        cb, rf = c.combatant, c.rifle
        p[P_DT], p[P_SUBSTEPS] = c.dt, c.physics_substeps
        p[P_MAX_HEALTH], p[P_DMG_HEAD], p[P_DMG_TORSO], p[P_DMG_LEGS] = (
            cb.max_health, cb.damage_head, cb.damage_torso, cb.damage_legs)
        p[P_WALK], p[P_RUN], p[P_SPRINT] = cb.walk_speed, cb.run_speed, cb.sprint_speed
        p[P_CROUCH_F], p[P_PRONE_F], p[P_ADS_F] = cb.crouch_speed_factor, cb.prone_speed_factor, cb.ads_speed_factor
        p[P_JUMP_V], p[P_GRAVITY], p[P_PITCH_LIMIT] = cb.jump_speed, cb.gravity, math.radians(cb.pitch_limit_deg)
        p[P_MAG], p[P_RESERVE], p[P_ROUND_PERIOD] = rf.magazine, rf.reserve, 60.0 / rf.rounds_per_minute
        p[P_RELOAD_S], p[P_RANGE] = rf.reload_seconds, rf.range
        p[P_SPREAD], p[P_SPREAD_SPEED] = rf.spread_deg, rf.spread_per_speed_deg
        p[P_SPREAD_CROUCH], p[P_SPREAD_PRONE], p[P_SPREAD_ADS], p[P_SPREAD_AIR] = (
            rf.spread_crouch_factor, rf.spread_prone_factor, rf.spread_ads_factor, rf.spread_airborne_deg)
        p[P_RECOIL_P], p[P_RECOIL_Y], p[P_RECOIL_RECOVERY] = rf.recoil_pitch_deg, rf.recoil_yaw_deg, rf.recoil_recovery_per_s
        p[P_HEAR_R], p[P_HEAR_ERR] = rf.hearing_radius, rf.hearing_error
        p[P_FOV], p[P_VFOV] = math.radians(c.view_fov_deg), math.radians(c.depth_vfov_deg)
        p[P_VIEW_RANGE], p[P_DEPTH_RANGE], p[P_LIDAR_RANGE] = c.view_range, c.depth_range, c.lidar_range
        p[P_MAP_W], p[P_MAP_H] = m.width, m.height
        p[P_MAX_TOP] = float(max(m.top.max(), m.ceiling[1].max()))
        p[P_AIR_TIME] = 2.0 * cb.jump_speed / cb.gravity
        ns = c.nsrl
        p[P_NAVMESH], p[P_RULES] = float(ns.navmesh), float(ns.shooting_rules)
        p[P_SLICE], p[P_NAV_LIMIT] = ns.navmesh_slice_steps, ns.navmesh_time_limit_s
        p[P_CONF_ANGLE], p[P_BURST_GAP] = ns.confidence_angle_deg, ns.burst_gap_s
        p[P_CONF_SPREAD] = float(ns.confidence_follows_spread)
        p[P_TRUE_TARGET] = float(ns.navmesh_true_target)
        p[P_ENGAGE_ANGLE] = math.radians(ns.engage_angle_deg)
        p[P_RELOAD_BELOW] = rf.reload_below_fraction
        p[P_STEP_WALK], p[P_STEP_RUN], p[P_STEP_SPRINT] = cb.footsteps_walk_m, cb.footsteps_run_m, cb.footsteps_sprint_m
        p[P_STEP_CROUCH_F], p[P_STEP_PRONE_F] = cb.footsteps_crouch_factor, cb.footsteps_prone_factor
        p[P_SEARCH] = float(ns.navmesh_search)
        return p

    # -- episode ---------------------------------------------------------------

    def reset(self, rng: np.random.Generator, region: int | None = None, spawn=None,
              nsrl=(True, True), spawn_distance=None, intel_ping_s: float | None = None,
              penalty_scale: float = 1.0, depth=(True, True)) -> None:
        """Spawn both agents in one region, out of each other's sight; or, for a
        scenario, at ``spawn = ((x0, y0), (x1, y1))`` (or with a third value, yaw) as given.
        ``nsrl[a]``: the config's NSRL rules (navmesh paths, rule-based shooting) apply to agent a.
        For this match only (a curriculum's stage): ``spawn_distance`` (min, max) metres instead of the
        config's, ``intel_ping_s`` instead of ``config.intel_ping_s``, and ``penalty_scale`` times the
        weights of the human-like penalties (``HUMAN_LIKE_TERMS``). ``depth[a]``: agent a's depth image is
        rendered; without it the image reads zeros (for a player that does not look at it)."""
        # Everything that can fail comes first, and the generator's state is put back if it does: a reset
        # that raises leaves the running episode and the random stream exactly as they were.
        if spawn is not None:
            for point in spawn:
                if _blocked_at(self.map.blocked, self.cell_size, point[0], point[1]):
                    raise ValueError(f"reset: spawn point ({point[0]:g}, {point[1]:g}) is inside an obstacle or off "
                                     f"the walkable map")
        spawn_distance = tuple(spawn_distance) if spawn_distance is not None else self.config.spawn_distance
        saved = rng.bit_generator.state
        try:
            if region is None:
                region = int(rng.integers(len(self.regions)))
            yaws = rng.uniform(-math.pi, math.pi, NUM_AGENTS)
            if spawn is None:
                (x0, y0), (x1, y1) = self._spawn_pair(rng, region, spawn_distance)
            else:
                (x0, y0), (x1, y1) = spawn[0][:2], spawn[1][:2]
                if len(spawn[0]) == 3:
                    yaws = np.array([spawn[0][2], spawn[1][2]])
        except BaseException:
            rng.bit_generator.state = saved
            raise
        self.rng = rng
        self.spawn_distance = spawn_distance
        self.intel_ping_s = self.config.intel_ping_s if intel_ping_s is None else float(intel_ping_s)
        self.reward_weights = self.base_reward_weights.copy()
        self.reward_weights[list(HUMAN_LIKE_TERMS)] *= penalty_scale
        st = self.state
        st[:] = 0.0
        self.world[:] = 0.0
        self.world[W_FIGHT_START] = -1.0
        self.world[W_REGION] = region
        self.track[:] = 0.0
        self.track[:, :, 2] = NEVER
        self.depth_on[:] = [bool(d) for d in depth]
        self.depth[~self.depth_on] = 0.0
        for a in range(NUM_AGENTS):
            st[a, S_HEALTH] = self.config.combatant.max_health
            st[a, S_MAG] = self.config.rifle.magazine
            st[a, S_RESERVE] = self.config.rifle.reserve
            st[a, S_ALIVE] = 1.0
            st[a, S_NSRL] = float(bool(nsrl[a]))
            st[a, S_AIM_PREV] = -1.0
            for c in (S_LAST_HIT_TAKEN_T, S_LAST_SHOT_T, S_LAST_POSTURE_T, S_SEEN_T, S_HEARD_T, S_INCOMING_T,
                      S_TRACK_T, S_BURST_T):
                st[a, c] = NEVER
        for a, (x, y) in enumerate(((x0, y0), (x1, y1))):
            st[a, S_X], st[a, S_Y] = x, y
            st[a, S_Z] = ground_at(self.map.ground, self.cell_size, x, y)
            st[a, S_YAW] = yaws[a]
            st[a, S_SPREAD] = self.config.rifle.spread_deg
        st[:, S_DIST_PREV] = math.hypot(x1 - x0, y1 - y0)
        st[:, S_PREV_X], st[:, S_PREV_Y] = st[:, S_X], st[:, S_Y]
        self.prev_action[:] = sp.NOOP_ACTION
        self.terminated = self.truncated = False
        self.reward_terms[:] = 0.0
        self.n_shots[:] = 0
        self._start_search(region)
        perceive_kernel(st, self.world, self.params, self.map.top, self.ceiling, self.cell_size, self.track)
        self._observe()

    def _spawn_pair(self, rng: np.random.Generator, region: int, spawn_distance):
        if self.config.spawn_area == "map":
            x0r, y0r, x1r, y1r = 0.0, 0.0, self.map.width, self.map.height
        else:
            x0r, y0r, x1r, y1r = self.regions[region]
        lo, hi = spawn_distance
        m, cs = self.map, self.cell_size
        for _ in range(4000):
            xa, ya = rng.uniform(x0r, x1r), rng.uniform(y0r, y1r)
            if _blocked_at(self._no_spawn, cs, xa, ya):
                continue
            d, ang = rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)
            xb, yb = xa + d * math.cos(ang), ya + d * math.sin(ang)
            if not (x0r <= xb <= x1r and y0r <= yb <= y1r) or _blocked_at(self._no_spawn, cs, xb, yb):
                continue
            if not self._mutually_hidden(xa, ya, xb, yb):
                continue
            return (xa, ya), (xb, yb)
        raise RuntimeError(
            f"no spawn pair {lo:g}-{hi:g} m apart with blocked line of sight found in region {region} "
            f"({x0r:g}..{x1r:g} x {y0r:g}..{y1r:g} m); the map has too little cover there or the region is "
            f"smaller than spawn_distance")

    def _mutually_hidden(self, xa, ya, xb, yb) -> bool:
        """No standing eye sees any surface point (``part_point``) of a standing body part of the other:
        the points the observation's "visible" traces to."""
        m, cs = self.map, self.cell_size
        za, zb = ground_at(m.ground, cs, xa, ya), ground_at(m.ground, cs, xb, yb)
        parts = np.empty((3, 5))
        for (ex, ey, ez), (tx, ty, tz) in (((xa, ya, za), (xb, yb, zb)), ((xb, yb, zb), (xa, ya, za))):
            eye = ez + EYE_HEIGHT[ST_STAND]
            for k in range(3):  # standing, no lean: the parts stand on the feet's axis whatever the yaw
                parts[k] = tx, ty, tz + PARTS[ST_STAND, k, 0], tz + PARTS[ST_STAND, k, 1], PARTS[ST_STAND, k, 2]
            for k in range(3):
                if part_in_sight(m.top, self.ceiling, cs, ex, ey, eye, parts, k):
                    return False
        return True

    def place(self, a: int, x: float, y: float, yaw: float = 0.0, pitch: float = 0.0,
              posture: int = ST_STAND) -> None:
        """Put agent a at (x, y) on the ground, facing yaw (radians), and refresh
        what both agents perceive: for scenarios (shooting range, tests)."""
        if _blocked_at(self.map.blocked, self.cell_size, x, y):
            raise ValueError(f"place: ({x:g}, {y:g}) is inside an obstacle or off the walkable map")
        if posture not in (ST_STAND, ST_CROUCH, ST_PRONE):
            raise ValueError(f"place: posture={posture!r}, expected 0 stand, 1 crouch or 2 prone")
        if not body_fits(self.map.blocked, self.cell_size, x, y, yaw, posture):
            raise ValueError(f"place: a prone body at ({x:g}, {y:g}) facing {math.degrees(yaw):g} degrees "
                             "reaches into an obstacle")
        st = self.state
        st[a, S_X], st[a, S_Y] = x, y
        st[a, S_Z] = ground_at(self.map.ground, self.cell_size, x, y)
        st[a, S_YAW], st[a, S_PITCH] = yaw, pitch
        st[a, S_POSTURE] = posture
        st[a, S_VX] = st[a, S_VY] = st[a, S_VZ] = 0.0
        st[a, S_AIRBORNE] = 0.0
        st[a, S_NAV_RUNNING] = st[a, S_NAV_I] = st[a, S_NAV_N] = 0.0
        st[:, S_AIM_PREV] = -1.0
        st[:, S_DIST_PREV] = math.hypot(st[1, S_X] - st[0, S_X], st[1, S_Y] - st[0, S_Y])
        st[:, S_PREV_X], st[:, S_PREV_Y] = st[:, S_X], st[:, S_Y]
        perceive_kernel(st, self.world, self.params, self.map.top, self.ceiling, self.cell_size, self.track)
        self._observe()

    def step(self, actions: np.ndarray) -> None:
        """Advance one decision with validated actions (2, NUM_HEADS)."""
        rand = self.rng.random(NUM_RAND)
        st, m, cs = self.state, self.map, self.cell_size
        if self.navmesh is not None:
            self._navmesh_decisions(actions)
        died = step_kernel(st, self.world, actions, self.params, m.top, self.ceiling, m.ground, m.blocked, cs, rand,
                           self.shots, self.n_shots, self.jitter, self.nav_path)
        if self._search_key is not None:
            self._mark_visited()
        if self.intel_ping_s > 0:
            self._intel_ping()
        self.prev_action[:] = actions
        perceive_kernel(st, self.world, self.params, m.top, self.ceiling, cs, self.track)
        self._observe()
        self.terminated = bool(died)
        self.truncated = not died and self.world[W_STEP] >= self.config.max_steps
        reward_kernel(st, self.world, self.env, self.reward_weights, self.terminated, self.truncated,
                      self.jitter, self.reward_terms, self.config.rewards.navigation_own_motion)

    def _navmesh_decisions(self, actions: np.ndarray) -> None:
        """Start, resume or stop navmesh paths (the time-sliced part of the rule): the bookkeeping in a
        kernel, the search for a new path (rare: a slice step, an idle agent) here."""
        st, ns = self.state, self.config.nsrl
        search = navmesh_bookkeeping_kernel(st, self.world, actions, ns.navmesh_slice_steps, ns.navmesh_time_limit_s)
        for a in range(NUM_AGENTS):
            if not search >> a & 1:
                continue
            goal = self._navmesh_goal(a, actions[a, sp.H_PATH_TYPE])
            path = None if goal is None else self.navmesh.find_path(st[a, [S_X, S_Y]], goal)
            if path is None:
                continue  # nothing to go to: this step moves atomically
            n = min(len(path), MAX_PATH_CORNERS)
            self.nav_path[a, :n] = path[:n]
            st[a, S_NAV_N], st[a, S_NAV_I] = n, 1
            st[a, S_NAV_RUNNING], st[a, S_NAV_T0], st[a, S_NAV_STALL] = 1.0, self.world[W_TIME], 0.0

    def _intel_ping(self) -> None:
        """Every ``intel_ping_s`` seconds each side learns where the other stands, as if it had heard it
        there: a curriculum's help to find a silent opponent, annealed to never."""
        t, period = self.world[W_TIME], self.intel_ping_s
        if math.floor(t / period + 1e-9) == math.floor((t - self.config.dt) / period + 1e-9):
            return
        st = self.state
        for a in range(NUM_AGENTS):
            b = 1 - a
            st[a, S_HEARD_X], st[a, S_HEARD_Y], st[a, S_HEARD_Z] = st[b, S_X], st[b, S_Y], st[b, S_Z]
            st[a, S_HEARD_T] = t

    def _start_search(self, region: int) -> None:
        """The search area's grid of ``nsrl.search_cell_m`` cells, none visited yet."""
        if self.navmesh is None or not self.config.nsrl.navmesh_search:
            return
        if self.config.spawn_area == "map":
            x0, y0, x1, y1 = 0.0, 0.0, self.map.width, self.map.height
        else:
            x0, y0, x1, y1 = self.regions[region]
        c = self.config.nsrl.search_cell_m
        nx, ny = max(1, int((x1 - x0) // c)), max(1, int((y1 - y0) // c))
        if self._search_key != (x0, y0, nx, ny):  # a new area: its cell centres and which are walkable
            self._search_key = (x0, y0, nx, ny)
            self._search_cell = ((x1 - x0) / nx, (y1 - y0) / ny)
            (self._search_centres, self._search_walkable, self._search_rooms,
             self._search_room_goals) = self._search_area((x0, y0, x1, y1), nx, ny)
        self._search_visits = np.zeros((NUM_AGENTS, ny, nx), dtype=np.int64)
        self._search_room_visits = np.zeros((NUM_AGENTS, len(self._search_rooms)), dtype=np.int64)

    def _search_area(self, area: tuple, nx: int, ny: int) -> tuple:
        """(cell centres (ny, nx, 2), which are walkable, rooms, their goals) of a search area, made once per
        map and area: the arenas of one map (a runner's lanes) share them, as they share ``_map_grids``."""
        cache = _SEARCH_AREAS.setdefault(self.map, {})
        key = (*area, nx, ny)
        if key not in cache:
            x0, y0, x1, y1 = area
            xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
            ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
            centres = np.stack(np.meshgrid(xs, ys), axis=-1)
            # a goal counts only where a path leads: a cell or a room the navmesh cannot reach would hold
            # the search there for the rest of the match
            reached = self.navmesh.on_main_piece
            walkable = np.array([[not _blocked_at(self.map.blocked, self.cell_size, x, y) and reached(x, y)
                                  for x, y in row] for row in centres], bool)
            rooms, goals = search_rooms(self.map.roofs, self.indoor_spots, area)
            keep = np.array([reached(x, y) for x, y in goals], bool).reshape(-1)
            cache[key] = centres, walkable, rooms[keep], goals[keep]
        return cache[key]

    @property
    def search_visits(self) -> np.ndarray:
        """Visits of each agent to each walkable cell of the search area, ``(2, cells)``."""
        return self._search_visits[:, self._search_walkable]

    def _mark_visited(self) -> None:
        x0, y0, _, _ = self._search_key
        w, h = self._search_cell
        mark_visited_kernel(self.state, self._search_visits, x0, y0, w, h, self._search_rooms,
                            self._search_room_visits)

    def _search_goal(self, a: int):
        """Where agent a searches for an opponent it knows nothing of: the nearest of the search area's
        least visited walkable cells and rooms (both combatants spawn in the same region, so the search
        covers it; a room counts as visited once entered, so a silent opponent indoors is found too)."""
        walkable = self._search_walkable
        goals = np.concatenate([self._search_centres[walkable], self._search_room_goals])
        if not len(goals):
            return None
        visits = np.concatenate([self._search_visits[a][walkable], self._search_room_visits[a]])
        d = np.hypot(goals[:, 0] - self.state[a, S_X], goals[:, 1] - self.state[a, S_Y])
        x, y = goals[np.argmin(np.where(visits == visits.min(), d, np.inf))]
        return x, y

    def _navmesh_goal(self, a: int, request: int):
        st = self.state
        if request == sp.PATH_NAVMESH_COVER:
            return (st[a, S_COVER_X], st[a, S_COVER_Y]) if st[a, S_COVER_FOUND] > 0 else None
        if self.config.nsrl.navmesh_true_target:
            return st[1 - a, S_X], st[1 - a, S_Y]
        # the newer of the last seen and the last heard position
        if st[a, S_SEEN_T] <= NEVER / 2 and st[a, S_HEARD_T] <= NEVER / 2:
            return self._search_goal(a) if self.config.nsrl.navmesh_search else None
        if st[a, S_SEEN_T] >= st[a, S_HEARD_T]:
            return st[a, S_SEEN_X], st[a, S_SEEN_Y]
        return st[a, S_HEARD_X], st[a, S_HEARD_Y]

    def _observe(self) -> None:
        m = self.map
        sense_kernel(self.state, self.params, self.tops, self.levels, self.ceiling, m.kind, m.top, m.ground, m.blocked,
                     self.cell_size, self.depth, self.depth_on, self.lidar, self.lidar_kind, self.lidar_dist_height,
                     self.column_dirs, self.indoor_spots)
        observe_kernel(self.state, self.world, self.params, m.top, self.ceiling, m.ground, m.blocked, self.obstacle_height_2m,
                       self.ground_2m, self.cell_size, self.track, self.prev_action, self.regions, self.basic,
                       self.opponent, self.env, self.masks, self.config.max_steps, self.lidar_kind,
                       self.lidar_dist_height, self.nav_path)

    # -- read-outs -------------------------------------------------------------

    @property
    def rewards(self) -> np.ndarray:
        return self.reward_terms.sum(axis=1)

    @property
    def step_count(self) -> int:
        return int(self.world[W_STEP])

    @property
    def region(self) -> int:
        return int(self.world[W_REGION])

    def positions(self) -> np.ndarray:
        return self.state[:, [S_X, S_Y, S_Z]].copy()

    def winner(self) -> int | None:
        """Index of the agent that won, or None (running or a draw)."""
        if not self.terminated:
            return None
        alive = self.state[:, S_ALIVE] > 0
        return int(np.flatnonzero(alive)[0]) if alive.sum() == 1 else None


def _pool_local_grids(top: np.ndarray, ground: np.ndarray, k: int):
    """Tallest obstacle height and mean ground over k x k blocks of cells."""
    ny, nx = top.shape
    py, px = (-ny) % k, (-nx) % k
    height = np.pad((top - ground).astype(np.float32), ((0, py), (0, px)))
    g = np.pad(ground.astype(np.float32), ((0, py), (0, px)), mode="edge")
    shape = (height.shape[0] // k, k, height.shape[1] // k, k)
    return (np.ascontiguousarray(height.reshape(shape).max(axis=(1, 3))),
            np.ascontiguousarray(g.reshape(shape).mean(axis=(1, 3))))
