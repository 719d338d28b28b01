"""The one place that names every action head, every head value and every
observation slot of the arena (the paper's table 1, sizes exact).

Everything else (the simulation core, the policy, the behaviour trees, the
tests) reads sizes, offsets and the observation's scales from here; nothing
copies a number.

Layout, chosen so that PettingZoo's own tests and TorchRL's
``PettingZooWrapper`` + ``check_env_specs`` both pass:

* the action is one ``MultiDiscrete`` vector with the nine heads in
  ``HEAD_NAMES`` order (a ``Dict`` action space breaks the TorchRL wrapper);
* the legal values of every head are one flat 0/1 vector under the
  observation key ``head_masks``: head ``h`` owns
  ``head_masks[HEAD_OFFSETS[h]:HEAD_OFFSETS[h] + HEAD_SIZES[h]]`` (a ragged
  tuple under ``action_mask`` breaks the wrapper too).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Union

import numpy as np
from gymnasium import spaces

if TYPE_CHECKING:
    from envs.config import ArenaConfig


# --------------------------------------------------------------------------
# Action heads
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Head:
    name: str
    values: tuple[str, ...]
    meaning: str

    @property
    def size(self) -> int:
        return len(self.values)


# Barrel yaw change per decision step, degrees (positive turns left, i.e.
# counter-clockwise seen from above). Fine steps near 0 for aiming, coarse
# ones for turning round.
GUN_YAW_DELTAS_DEG = (-45.0, -20.0, -10.0, -5.0, -2.0, -0.5, 0.0, 0.5, 2.0, 5.0, 10.0, 20.0, 45.0)
# Barrel pitch change per decision step, degrees (positive looks up): centred
# on zero, so that a policy choosing at random keeps its barrel near the
# horizon instead of drifting down (recoil decays by itself). The head's last
# value, PITCH_LEVEL, levels the barrel (pitch 0) in one step.
GUN_PITCH_DELTAS_DEG = (-3.0, -1.0, -0.25, 0.0, 0.25, 1.0, 3.0)
# Motion directions relative to the view direction, degrees (0 = forward,
# 90 = left); value 16 is "no motion".
MOTION_ANGLES_DEG = tuple(22.5 * i for i in range(16))

HEADS: tuple[Head, ...] = (
    Head("fire", ("hold", "fire"), "pull the trigger this step"),
    Head(
        "gun_yaw",
        tuple(f"yaw_{d:+g}" for d in GUN_YAW_DELTAS_DEG),
        "barrel yaw change, GUN_YAW_DELTAS_DEG; the body faces the barrel (prone, the turns that would swing "
        "the body into an obstacle are masked)",
    ),
    Head(
        "gun_pitch",
        tuple(f"pitch_{d:+g}" for d in GUN_PITCH_DELTAS_DEG) + ("level",),
        "barrel pitch change, GUN_PITCH_DELTAS_DEG, clipped to the pitch limit; level: back to pitch 0",
    ),
    Head(
        "move_type",
        ("still", "walk", "run", "sprint"),
        "speed of the chosen motion; sprint needs standing and is downgraded to run while firing",
    ),
    Head(
        "path_type",
        ("atomic", "navmesh_target", "navmesh_keep", "navmesh_cover"),
        "atomic: move along `motion`; navmesh_target: path to the opponent's last known "
        "position, or with none known a search (the least visited part of the spawn region, "
        "env.nsrl.navmesh_search); navmesh_keep: go on along the previous path; navmesh_cover: path to "
        "the nearest cover from the threat (env.cover_from_threat). Requests count on time "
        "slices only; a running path holds this head to navmesh_keep; with env.nsrl.navmesh "
        "off the navmesh values are masked.",
    ),
    Head(
        "motion",
        tuple(f"dir_{a:g}" for a in MOTION_ANGLES_DEG) + ("none",),
        "atomic move direction relative to the view, MOTION_ANGLES_DEG, or none",
    ),
    Head("posture", ("stand", "crouch", "prone", "jump"),
         "body posture; jump is a hop from standing; prone lies along the view, a capsule from legs to head "
         "kept clear of obstacles, and is masked where it does not fit"),
    Head("lean", ("none", "left", "right"), "lean the upper body sideways round a corner"),
    Head("special", ("none", "ads", "reload"),
         "aim down sights this step, or start a reload (legal once the magazine is down to "
         "rifle.reload_below_fraction; an empty magazine reloads by itself)"),
)

HEAD_NAMES: tuple[str, ...] = tuple(h.name for h in HEADS)
HEAD_SIZES: tuple[int, ...] = tuple(h.size for h in HEADS)
HEAD_OFFSETS: tuple[int, ...] = tuple(int(x) for x in np.cumsum((0,) + HEAD_SIZES[:-1]))
HEAD_INDEX: dict[str, int] = {name: i for i, name in enumerate(HEAD_NAMES)}
NUM_HEADS = len(HEADS)
MASK_SIZE = sum(HEAD_SIZES)
assert HEAD_SIZES == (2, 13, 8, 4, 4, 17, 4, 3, 3), "the paper's table 1"


def value_index(head: str, value: str) -> int:
    """Index of a named value within its head, e.g. ``value_index("posture", "prone")``."""
    return HEADS[HEAD_INDEX[head]].values.index(value)


# Head indices and the values the core branches on, as plain ints so that
# numba-compiled code can use them as constants.
H_FIRE, H_GUN_YAW, H_GUN_PITCH, H_MOVE_TYPE, H_PATH_TYPE, H_MOTION, H_POSTURE, H_LEAN, H_SPECIAL = range(9)
MOVE_STILL, MOVE_WALK, MOVE_RUN, MOVE_SPRINT = range(4)
PATH_ATOMIC, PATH_NAVMESH_TARGET, PATH_NAVMESH_KEEP, PATH_NAVMESH_COVER = range(4)
MOTION_NONE = 16
POSTURE_STAND, POSTURE_CROUCH, POSTURE_PRONE, POSTURE_JUMP = range(4)
LEAN_NONE, LEAN_LEFT, LEAN_RIGHT = range(3)
SPECIAL_NONE, SPECIAL_ADS, SPECIAL_RELOAD = range(3)
PITCH_LEVEL = len(GUN_PITCH_DELTAS_DEG)  # the gun_pitch value that levels the barrel
# A "do nothing" action: hold fire, keep the barrel, stand still.
NOOP_ACTION = np.array(
    [0, GUN_YAW_DELTAS_DEG.index(0.0), GUN_PITCH_DELTAS_DEG.index(0.0), MOVE_STILL, PATH_ATOMIC, MOTION_NONE,
     POSTURE_STAND, LEAN_NONE, SPECIAL_NONE],
    dtype=np.int64,
)


# --------------------------------------------------------------------------
# Observation slots
# --------------------------------------------------------------------------


# A scaled value is written as quantity / scale, then clipped to [-1, 1]. The fixed scales are these
# module constants: the numba kernels that encode (envs/observation.py, envs/perception.py) read them
# as compile-time constants (KERNEL_SOURCES in envs/sim.py stamps this file, so a change recompiles
# them) and the behaviour trees' decoder (league/bt/percept.py) multiplies by the same names. The
# scales that belong to the arena are ArenaScales' fields, from the arena's own config.
ALTITUDE_M = 50.0  # height above the map's zero
NEAR_M = 50.0  # map edges, the navmesh's next corner, cover, the first obstacle ahead
ROUTE_M = 500.0  # the navmesh path's length left
FAR_M = 300.0  # distances to the opponent and to where it was last seen or heard
LOCAL_M = 100.0  # positions of the opponent (seen, heard, known, tracked); map and spawn region edges
ANGLE_DEG = 10.0  # recoil, spread, aim errors
ELEVATION_DEG = 90.0
RECENT_S = 10.0  # since the last hit taken, own shot or incoming round (1: never or long ago)
MEMORY_S = 30.0  # ages of what is known of the opponent (1: never or long ago)
FIGHT_S = 60.0  # time since the fight started
OBSTACLE_HEIGHT_M = 10.0  # obstacle heights: the local grid, the tallest near, the lidar's hit height
GROUND_M = 5.0  # ground heights and cover heights
CLEARANCE_M = 10.0  # the nearest obstacle; nearer than this is not "in the open"
EYE_HEIGHT_M = 2.0
DISPLACEMENT_M = 1.0
DISTANCE_CHANGE_M = 5.0
SHOTS_FIRED = 100.0
HITS_DEALT = 20.0
SHOTS_PER_STEP = 3.0
ROUNDS_HEARD = 10.0


@dataclass(frozen=True)
class ArenaScales:
    """The observation's scales that are the arena's own values (the kernels read them from the
    arena's parameters, ``envs.sim``'s ``_params``; a decoder gets them from :func:`arena_scales`)."""

    pitch_limit_deg: float  # basic.view's pitch
    sprint_speed: float  # own and opponent velocities, m/s
    max_health: float  # health, damage
    magazine: float
    reserve: float
    navmesh_time_limit_s: float
    jump_s: float  # the air time of a jump
    lidar_range_m: float  # the lidar's distance channel
    depth_range_m: float  # the depth image


def arena_scales(config: ArenaConfig | None = None) -> ArenaScales:
    """The arena-dependent scales of ``config`` (the default arena when None)."""
    if config is None:
        from envs.config import ArenaConfig

        config = ArenaConfig()
    cb, rf = config.combatant, config.rifle
    return ArenaScales(
        pitch_limit_deg=cb.pitch_limit_deg, sprint_speed=cb.sprint_speed, max_health=cb.max_health,
        magazine=float(rf.magazine), reserve=float(max(rf.reserve, 1)),
        navmesh_time_limit_s=config.nsrl.navmesh_time_limit_s, jump_s=2.0 * cb.jump_speed / cb.gravity,
        lidar_range_m=config.lidar_range, depth_range_m=config.depth_range)


# A slot's scale: a number (the fixed scales above), the name of an ArenaScales field, None (unscaled:
# flags, one-hots, sines and cosines, fractions; or scaled over the map, as its meaning says), or one
# of these per value where the values differ.
Scale = Union[float, str, None]


@dataclass(frozen=True)
class Slot:
    name: str
    size: int
    meaning: str
    scale: Scale | tuple[Scale, ...] = None

    def scales(self) -> tuple[Scale, ...]:
        """The scale of each of the slot's values."""
        return self.scale if isinstance(self.scale, tuple) else (self.scale,) * self.size


class SlotTable:
    """A named, documented layout of one observation vector."""

    def __init__(self, part: str, size: int, slots: list[Slot]):
        self.part = part
        self.size = size
        self.slots = tuple(slots)
        offsets, at = {}, 0
        for s in self.slots:
            if s.name in offsets:
                raise ValueError(f"{part}: slot {s.name!r} declared twice")
            if isinstance(s.scale, tuple) and len(s.scale) != s.size:
                raise ValueError(f"{part}.{s.name}: {len(s.scale)} scales for {s.size} values")
            offsets[s.name] = at
            at += s.size
        if at != size:
            raise ValueError(f"{part}: slots add up to {at}, the paper's table says {size}")
        self._offsets = offsets

    def offset(self, name: str) -> int:
        return self._offsets[name]

    def slice(self, name: str) -> slice:
        at = self._offsets[name]
        return slice(at, at + self.slot(name).size)

    def slot(self, name: str) -> Slot:
        return self.slots[list(self._offsets).index(name)]

    def names(self) -> list[str]:
        return list(self._offsets)

    def markdown(self) -> str:
        rows = [f"| {self.part}[{self.offset(s.name)}:{self.offset(s.name) + s.size}] | {s.name} | {s.meaning} |"
                for s in self.slots]
        return "| slots | name | meaning |\n| --- | --- | --- |\n" + "\n".join(rows)


# "local" means in the agent's own frame: forward along the view yaw, left, up.
BASIC = SlotTable("basic", 124, [
    Slot("position", 3, f"x, y scaled to [-1, 1] over the map; z / {ALTITUDE_M:g} m", (None, None, ALTITUDE_M)),
    Slot("view", 3, "sin yaw, cos yaw, pitch / pitch limit", (None, None, "pitch_limit_deg")),
    Slot("velocity_world", 3, "velocity x, y, z / sprint speed", "sprint_speed"),
    Slot("velocity_local", 2, "velocity forward, left / sprint speed", "sprint_speed"),
    Slot("health", 1, "health / max health", "max_health"),
    Slot("ammo", 4, "magazine / size, reserve / max reserve, reloading, reload progress",
         ("magazine", "reserve", None, None)),
    Slot("posture", 4, "one-hot: standing, crouching, prone, airborne"),
    Slot("lean", 3, "one-hot: none, left, right"),
    Slot("ads", 1, "aiming down sights"),
    Slot("sprinting", 1, "sprinting this step"),
    Slot("recoil", 2, f"barrel kick yaw, pitch / {ANGLE_DEG:g} degrees", ANGLE_DEG),
    Slot("spread", 1, f"current spread half-angle / {ANGLE_DEG:g} degrees", ANGLE_DEG),
    Slot("navmesh", 6, f"path running, time left / limit, distance to next corner / {NEAR_M:g} m, "
                       f"next corner direction sin, cos (local), path length left / {ROUTE_M:g} m",
         (None, "navmesh_time_limit_s", NEAR_M, None, None, ROUTE_M)),
    Slot("time_left", 1, "episode time left / timeout"),
    Slot("region", 8, "one-hot spawn region of this match"),
    Slot("region_position", 2, "position inside the spawn region, x, y in [-1, 1]"),
    Slot("bounds", 4, f"distance to the west, east, south, north map edge / {NEAR_M:g} m (capped)", NEAR_M),
    Slot("previous_action", MASK_SIZE, "one-hot of last step's value of every head, HEAD_OFFSETS order"),
    Slot("ground_slope", 2, "terrain gradient dz/dx, dz/dy under the agent"),
    Slot("episode_stats", 3, f"shots fired / {SHOTS_FIRED:g}, hits dealt / {HITS_DEALT:g}, damage taken / max health",
         (SHOTS_FIRED, HITS_DEALT, "max_health")),
    Slot("in_combat", 1, "either side sees the other"),
    Slot("under_fire", 1, "an enemy bullet hit or passed within 3 m in the last second"),
    Slot("since_hit_taken", 1, f"seconds since last damage taken / {RECENT_S:g} (1 if none)", RECENT_S),
    Slot("since_own_shot", 1, f"seconds since own last shot / {RECENT_S:g} (1 if none)", RECENT_S),
    Slot("airborne_time", 1, "seconds in the air of the current jump / jump duration", "jump_s"),
    Slot("eye_height", 1, f"eye height above the ground / {EYE_HEIGHT_M:g} m", EYE_HEIGHT_M),
    Slot("blocked", 1, "the last move was stopped by an obstacle or the bounds"),
    Slot("displacement", 2, f"actual move of the last step, forward, left / {DISPLACEMENT_M:g} m", DISPLACEMENT_M),
    Slot("damage_taken_step", 1, "damage taken this step / max health", "max_health"),
    Slot("damage_dealt_step", 1, "damage dealt this step / max health", "max_health"),
    Slot("shots_step", 1, f"rounds fired this step / {SHOTS_PER_STEP:g}", SHOTS_PER_STEP),
])

OPPONENT = SlotTable("opponent", 99, [
    Slot("visible", 1, "the opponent is in view and some surface point of a part in line of sight"),
    Slot("in_fov", 1, "the opponent's last known position lies inside the view cone"),
    Slot("part_visible", 3, "line of sight to any of 5 surface points of head, torso, legs (only while in view)"),
    Slot("part_aim_error", 6, f"yaw, pitch error from the barrel to head, torso, legs / {ANGLE_DEG:g} degrees "
                              "(when visible)", ANGLE_DEG),
    Slot("part_distance", 3, f"distance to head, torso, legs / {FAR_M:g} m (when visible)", FAR_M),
    Slot("relative_local", 3, f"opponent position forward, left, up / {LOCAL_M:g} m (when visible)", LOCAL_M),
    Slot("relative_world", 2, f"opponent position dx, dy / {LOCAL_M:g} m (when visible)", LOCAL_M),
    Slot("distance", 1, f"distance / {FAR_M:g} m (when visible)", FAR_M),
    Slot("bearing", 2, "sin, cos of the opponent's direction in the local frame (when visible)"),
    Slot("elevation", 1, f"elevation angle to the opponent / {ELEVATION_DEG:g} degrees (when visible)", ELEVATION_DEG),
    Slot("velocity_local", 3, "opponent velocity forward, left, up / sprint speed (when visible)", "sprint_speed"),
    Slot("speed", 1, "opponent speed / sprint speed (when visible)", "sprint_speed"),
    Slot("posture", 4, "one-hot standing, crouching, prone, airborne (when visible)"),
    Slot("lean", 3, "one-hot none, left, right (when visible)"),
    Slot("ads", 1, "opponent aims down sights (when visible)"),
    Slot("reloading", 1, "opponent is reloading (when visible)"),
    Slot("facing", 2, "sin, cos of the angle between the opponent's view and the line to us (when visible)"),
    Slot("aiming_at_us", 1, "cosine-like score of how closely the opponent's barrel points at us (when visible)"),
    Slot("firing", 1, "the opponent fired this step (seen or heard)"),
    Slot("health_estimate", 1, "max health minus the damage we dealt, / max health", "max_health"),
    Slot("seen_ever", 1, "the opponent has been seen this episode"),
    Slot("last_seen_local", 3, f"last seen position forward, left, up / {LOCAL_M:g} m", LOCAL_M),
    Slot("last_seen_world", 2, "last seen position x, y scaled over the map"),
    Slot("last_seen_age", 1, f"seconds since last seen / {MEMORY_S:g} (1 if never)", MEMORY_S),
    Slot("last_seen_distance", 1, f"distance to the last seen position / {FAR_M:g} m", FAR_M),
    Slot("last_seen_bearing", 2, "sin, cos of the last seen position's direction (local)"),
    Slot("heard_now", 1, "gunfire heard this step"),
    Slot("heard_local", 3, "last heard position (gunfire, footsteps or an intel ping) forward, left, up / "
                           f"{LOCAL_M:g} m", LOCAL_M),
    Slot("heard_world", 2, "last heard position x, y scaled over the map"),
    Slot("heard_age", 1, f"seconds since the opponent was last heard / {MEMORY_S:g} (1 if never)", MEMORY_S),
    Slot("heard_distance", 1, f"distance to the last heard position / {FAR_M:g} m", FAR_M),
    Slot("heard_bearing", 2, "sin, cos of the last heard position's direction (local)"),
    Slot("incoming_bearing", 2, "sin, cos of the direction the last enemy bullet came from (local)"),
    Slot("incoming_age", 1, f"seconds since an enemy bullet last hit or passed near / {RECENT_S:g} (1 if never)",
         RECENT_S),
    Slot("known_local", 3, "last known position (seen or heard, newer wins) forward, left, up / "
                           f"{LOCAL_M:g} m", LOCAL_M),
    Slot("known_age", 1, f"seconds since the opponent's position was last known / {MEMORY_S:g} (1 if never)",
         MEMORY_S),
    Slot("known_in_sight", 1, "the last known position is in line of sight from here"),
    Slot("track", 24, f"the last 8 sightings (one per second), each forward, left / {LOCAL_M:g} m and age / "
                      f"{MEMORY_S:g}", (LOCAL_M, LOCAL_M, MEMORY_S) * 8),
    Slot("distance_change", 1, f"change of distance to the opponent this step / {DISTANCE_CHANGE_M:g} m "
                               "(when visible)", DISTANCE_CHANGE_M),
    Slot("combat_time", 1, f"seconds since the fight started / {FIGHT_S:g} (0 before)", FIGHT_S),
    Slot("heard_count", 1, "rounds heard recently (a count decaying with a 3 s time constant) / "
                           f"{ROUNDS_HEARD:g}", ROUNDS_HEARD),
    Slot("same_region", 1, "the last known position lies in our spawn region"),
    Slot("target_in_crosshair", 1, "the barrel (with recoil) points at a visible body part"),
    Slot("moving", 1, "the opponent moved faster than 0.5 m/s (when visible)"),
])

# Local maps: LOCAL_GRID x LOCAL_GRID cells of LOCAL_CELL metres, centred on
# the agent, rows along its forward axis, columns along its left axis.
LOCAL_GRID = 11
LOCAL_CELL = 2.0
COVER_SECTORS = 8
# Obstacle kinds, in map-file order; 0 is open ground.
OBSTACLE_KINDS = ("building", "wall", "low_wall", "fence", "crate", "rock", "tree")
GROUND_AHEAD_M = (5.0, 10.0, 20.0)  # where env.ground_ahead probes the ground, metres straight ahead

ENV = SlotTable("env", 301, [
    Slot("obstacle_height", LOCAL_GRID * LOCAL_GRID,
         f"local {LOCAL_GRID}x{LOCAL_GRID} grid of {LOCAL_CELL:g} m cells: tallest obstacle above ground / "
         f"{OBSTACLE_HEIGHT_M:g} m", OBSTACLE_HEIGHT_M),
    Slot("ground_height", LOCAL_GRID * LOCAL_GRID,
         f"same grid: ground height relative to the agent's feet / {GROUND_M:g} m", GROUND_M),
    Slot("cover_by_sector", 2 * COVER_SECTORS,
         f"{COVER_SECTORS} sectors of {360 // COVER_SECTORS} degrees (local, from forward, counter-clockwise): "
         f"distance to the nearest obstacle / {NEAR_M:g} m and its height / {GROUND_M:g} m",
         (NEAR_M, GROUND_M) * COVER_SECTORS),
    Slot("nearest_cover", 4, f"nearest obstacle cell forward, left / {NEAR_M:g} m, distance / {NEAR_M:g} m, "
                             f"height / {GROUND_M:g} m", (NEAR_M, NEAR_M, NEAR_M, GROUND_M)),
    Slot("nearest_cover_kind", len(OBSTACLE_KINDS), "one-hot kind of the nearest obstacle"),
    Slot("cover_from_threat", 4, f"nearest point that hides us from the last known threat: forward, left / "
                                 f"{NEAR_M:g} m, distance / {NEAR_M:g} m, found", (NEAR_M, NEAR_M, NEAR_M, None)),
    Slot("bounds_local", 4, f"distance to the map edge ahead, left, behind, right / {LOCAL_M:g} m (capped)", LOCAL_M),
    Slot("to_map_centre", 2, "direction to the map centre, sin, cos (local)"),
    Slot("region_bounds", 4, f"distance to the spawn region's west, east, south, north edge / {LOCAL_M:g} m "
                             "(capped)", LOCAL_M),
    Slot("terrain", 2, f"mean and spread of the local ground heights / {GROUND_M:g} m", GROUND_M),
    Slot("ground_ahead", len(GROUND_AHEAD_M), f"ground height {', '.join(f'{d:g}' for d in GROUND_AHEAD_M)} m ahead "
                                              f"relative to the feet / {GROUND_M:g} m", GROUND_M),
    Slot("lidar_kinds", len(OBSTACLE_KINDS), "fraction of lidar rays that hit each obstacle kind"),
    Slot("open_fraction", 1, "fraction of lidar rays that hit nothing within range"),
    Slot("clearance", 1, f"distance to the nearest obstacle / {CLEARANCE_M:g} m", CLEARANCE_M),
    Slot("in_open", 1, f"no obstacle within {CLEARANCE_M:g} m"),
    Slot("ahead_distance", 1, f"distance to the first obstacle straight ahead / {NEAR_M:g} m", NEAR_M),
    Slot("tallest_near", 1, f"tallest obstacle within the local grid / {OBSTACLE_HEIGHT_M:g} m", OBSTACLE_HEIGHT_M),
    Slot("occupied_fraction", 1, "fraction of the local grid holding obstacles"),
])

DEPTH_SHAPE = (40, 80)  # rows (top to bottom), columns (left to right)
LIDAR_RAYS = 144
LIDAR_CHANNELS = ("distance", "hit_kind", "hit_height")
LIDAR_SHAPE = (LIDAR_RAYS, len(LIDAR_CHANNELS))
# Lidar ray i points at local angle 360 * i / LIDAR_RAYS degrees (0 = forward,
# counter-clockwise), cast level 0.5 m above the feet. Channels: distance /
# range (1 = nothing hit); hit kind: (index in OBSTACLE_KINDS + 1) /
# (len(OBSTACLE_KINDS) + 1), 1 for the opponent, 0 for nothing or bare ground;
# height of the obstacle hit above the ground / OBSTACLE_HEIGHT_M. The range is the arena's
# (ArenaScales.lidar_range_m), as is the depth image's (depth_range_m).

OBSERVATION_KEYS = ("basic", "opponent", "env", "depth", "lidar", "head_masks")


def observation_space() -> spaces.Dict:
    """A new observation space of one agent. Each env holds one per agent and
    returns that same object on every call; a space is never shared between
    envs or agents, so seeding one does not move another's sampler."""
    return spaces.Dict({
        "basic": spaces.Box(-1.0, 1.0, (BASIC.size,), np.float32),
        "opponent": spaces.Box(-1.0, 1.0, (OPPONENT.size,), np.float32),
        "env": spaces.Box(-1.0, 1.0, (ENV.size,), np.float32),
        "depth": spaces.Box(0.0, 1.0, DEPTH_SHAPE, np.float32),
        "lidar": spaces.Box(0.0, 1.0, LIDAR_SHAPE, np.float32),
        "head_masks": spaces.MultiBinary(MASK_SIZE),
    })


def action_space() -> spaces.MultiDiscrete:
    """A new action space of one agent: the nine heads in HEAD_NAMES order."""
    return spaces.MultiDiscrete(np.array(HEAD_SIZES, dtype=np.int64))


def split_masks(head_masks: np.ndarray) -> dict[str, np.ndarray]:
    """The flat mask vector as one boolean array per head name."""
    return {h.name: np.asarray(head_masks[..., o:o + h.size], dtype=bool)
            for h, o in zip(HEADS, HEAD_OFFSETS)}


def markdown() -> str:
    """The action heads and observation slots as the tables of docs/spaces.md."""
    lines = ["# Spaces", "", "Generated by `python -m envs.spaces > docs/spaces.md` from `envs/spaces.py`;",
             "a test keeps the two in step.", "", "## Action heads (MultiDiscrete, in this order)", "",
             "| index | head | n | values | meaning |", "| --- | --- | --- | --- | --- |"]
    for i, h in enumerate(HEADS):
        lines.append(f"| {i} | {h.name} | {h.size} | {', '.join(h.values)} | {h.meaning} |")
    lines += ["", f"`head_masks` ({MASK_SIZE},): head h's legal values at "
              f"`[HEAD_OFFSETS[h] : HEAD_OFFSETS[h] + n]`, offsets {list(HEAD_OFFSETS)}.", ""]
    for table in (BASIC, OPPONENT, ENV):
        lines += [f"## `{table.part}` ({table.size},)", "", table.markdown(), ""]
    lines += [f"## `depth` {DEPTH_SHAPE}", "",
              "Distance along each pixel's ray / depth range (1 = nothing within range); row 0 at the top, "
              "column 0 at the left of the view.", "",
              f"## `lidar` {LIDAR_SHAPE}", "", "Channels: " + ", ".join(LIDAR_CHANNELS) + ". Ray i at local angle "
              f"360 * i / {LIDAR_RAYS} degrees (0 forward, counter-clockwise), level 0.5 m above the feet; "
              "distance / range (1 = nothing hit); hit kind (index in OBSTACLE_KINDS + 1) / "
              f"{len(OBSTACLE_KINDS) + 1}, 1 for the opponent, 0 for nothing or bare ground; "
              f"obstacle height / {OBSTACLE_HEIGHT_M:g} m.",
              "", "## Accuracy of the rays", "",
              "Depth and lidar rays find their hits on the map's 0.5 m height grid at every range (a max-pooled "
              "pyramid only lets them skip open ground). Measured against an independent 1 cm ray march over "
              "random standing poses on the default map (`tests/test_perception_accuracy.py`), median errors "
              "are 3 mm (lidar) and 2 mm (depth); 99.97% of lidar rays are within 0.5 m out to `lidar_range` (the "
              "rest clip a cell's corner that the march steps over) with no false hits; 99.99% of depth pixels "
              "are within 2% of the distance out to `depth_range` (all of those beyond 48 m); no open-sky pixel "
              "reads a hit, "
              "and no ray sees through a wall.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown())
