"""Typed configuration of the arena.

The same dataclasses are the hydra schema of the ``env`` config group and the
keyword overrides of ``envs.parallel_env(**overrides)``: an unknown key or a
value of the wrong type is an error that names it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Optional


MAX_OBSTACLE_DENSITY = 10.0
TERRAINS = ("generated", "settled", "flat")
MAX_MAP_KNOB = 4.0  # of settlements, woods and relief (terrain settled)


def bad_value(key: str, value: Any, expected: str) -> str:
    """The one wording of a failed config check (the arena's, the model's, the training program's): the
    key, the value it has and what was expected."""
    return f"{key}={value!r}, expected {expected}"


@dataclass
class RewardWeights:
    """Weight of every reward term; each weighted term is reported apart in ``info``."""

    win: float = 20.0  # terminal, the opponent died
    lose: float = -20.0  # terminal, we died
    draw: float = -25.0  # terminal, timeout or both died at once: worse than a loss
    navigation: float = 0.05  # per metre this step moved the agent toward the opponent (see below)
    hit_dealt: float = 1.0  # combat: per bullet that hit the opponent
    hit_taken: float = -1.0  # combat: per enemy bullet that hit us
    damage_dealt: float = 0.05  # combat: per point of health taken from the opponent (a kill's worth: 5)
    damage_taken: float = -0.05  # combat: per point of our health lost
    aim: float = 0.02  # combat: per degree the barrel-to-target angle shrank since the last step, both in sight
    blind_fire: float = -0.05  # combat: per round fired while the opponent is not visible
    jitter: float = -0.02  # movement: a turn of 10 degrees or more reversing the last one
    posture_spam: float = -0.05  # movement: a posture change within 1 s of the previous one
    exposed_under_fire: float = -0.05  # movement: standing in the open (nothing within 10 m) under fire
    # navigation pays only the agent's own displacement projected on the direction to the opponent; false:
    # the paper's change of distance, which also pays an agent standing still while the other approaches
    navigation_own_motion: bool = True


@dataclass
class CombatantConfig:
    """Body, movement and health of both combatants."""

    max_health: float = 100.0
    damage_head: float = 100.0
    damage_torso: float = 34.0
    damage_legs: float = 22.0
    walk_speed: float = 1.6  # m/s
    run_speed: float = 3.5
    sprint_speed: float = 5.5
    crouch_speed_factor: float = 0.5
    prone_speed_factor: float = 0.25
    ads_speed_factor: float = 0.6
    jump_speed: float = 3.5  # m/s upwards at take-off
    gravity: float = 9.81
    pitch_limit_deg: float = 60.0
    # footsteps are heard within this many metres, by pace (as in the game the paper targets)
    footsteps_walk_m: float = 8.0
    footsteps_run_m: float = 20.0
    footsteps_sprint_m: float = 35.0
    footsteps_crouch_factor: float = 0.25  # crouched: a walk carries 2 m
    footsteps_prone_factor: float = 0.1


@dataclass
class RifleConfig:
    """The one rifle both sides carry."""

    magazine: int = 30
    reserve: int = 150
    rounds_per_minute: float = 600.0
    reload_seconds: float = 2.5
    # a reload may start once the magazine is down to this fraction (an empty one reloads by itself), so a
    # policy choosing at random is not reloading most of the time
    reload_below_fraction: float = 0.25
    range: float = 400.0  # metres; bullets are instant rays
    spread_deg: float = 1.2  # hip-fire half-angle standing still
    spread_per_speed_deg: float = 0.4  # added per m/s of own speed
    spread_crouch_factor: float = 0.7
    spread_prone_factor: float = 0.5
    spread_ads_factor: float = 0.35
    spread_airborne_deg: float = 4.0  # added while in the air
    recoil_pitch_deg: float = 0.8  # barrel kick up per round
    recoil_yaw_deg: float = 0.35  # barrel kick sideways per round, uniform in +-
    recoil_recovery_per_s: float = 6.0  # kick decays as exp(-rate * t)
    hearing_radius: float = 200.0  # gunfire heard within this distance
    hearing_error: float = 0.05  # heard position off by up to this fraction of the distance


@dataclass
class NsrlConfig:
    """The two rule enhancements of NSRL; both off is the paper's pure-RL baseline."""

    navmesh: bool = True  # path_type may choose navmesh paths; off masks them out
    shooting_rules: bool = True  # in combat shots land in the confidence region of a body part; off: raw aim
    navmesh_slice_steps: int = 10  # navmesh requests are honoured every this many decisions
    navmesh_time_limit_s: float = 30.0  # a running path stops after this long
    navmesh_true_target: bool = False  # path to the opponent's true position, not its last known one
    # navmesh_target with nothing known of the opponent searches: a path to the nearest of the least
    # visited cells of the spawn region (the map with spawn_area=map), search_cell_m on a side, and of
    # its rooms (visited only from inside); only those a navmesh path reaches
    navmesh_search: bool = True
    search_cell_m: float = 10.0
    confidence_angle_deg: float = math.degrees(math.atan(40.0 / 1500.0))  # the paper's baseline angle
    # the baseline is scaled by the rifle's current spread over its spread standing still (crouch, prone, ADS
    # tighter; speed and jumping wider), so stance matters under the rule; false: the fixed baseline
    confidence_follows_spread: bool = True
    burst_gap_s: float = 0.25  # a shot this soon after the previous one lands within r/3 of it
    engage_angle_deg: float = 15.0  # the rule takes a shot only when the barrel points this close to the target


@dataclass
class ArenaConfig:
    """Everything that defines a match in the arena."""

    map_size: tuple[float, float] = (1000.0, 400.0)  # metres, x by y; the paper's map
    map_seed: int = 0  # the generated map; same seed, same map
    map_file: Optional[str] = None  # a saved map (docs/map_format.md); overrides map_size and map_seed
    obstacle_density: float = 1.0  # multiplier of the default obstacle counts per area
    # "generated": map_seed's hills and obstacles; "settled": map_seed's settlements, compounds, roads, ridges and
    # ravine (envs/settled.py); "flat": an open level field (shooting range)
    terrain: str = "generated"
    # terrain "settled" only: how much of each (0 leaves it out, 1 the default, up to 4)
    settlements: float = 1.0
    woods: float = 1.0
    relief: float = 1.0
    max_steps: int = 3000  # decisions before a draw; 3000 at 10 Hz is 5 min, 24000 a 40-min match
    decision_hz: float = 10.0
    physics_substeps: int = 4  # kinematics, collision and fire are resolved at decision_hz * substeps
    region: Optional[int] = None  # spawn region 0-7 of every reset; None draws one per reset
    spawn_area: str = "region"  # "region": both spawn in one region (the paper); "map": anywhere (coverage runs)
    spawn_distance: tuple[float, float] = (30.0, 150.0)  # metres between the two spawn points
    view_fov_deg: float = 90.0  # horizontal view cone for seeing the opponent and the depth image
    depth_vfov_deg: float = 45.0
    view_range: float = 300.0  # metres beyond which the opponent is not seen
    depth_range: float = 100.0  # metres; the depth image saturates beyond
    lidar_range: float = 40.0
    # every this many seconds each side learns where the other stands (0: never); a curriculum's help to
    # find a silent opponent, set per match by the reset option intel_ping_s
    intel_ping_s: float = 0.0
    render_mode: Optional[str] = None  # None or "rgb_array"
    combatant: CombatantConfig = field(default_factory=CombatantConfig)
    rifle: RifleConfig = field(default_factory=RifleConfig)
    rewards: RewardWeights = field(default_factory=RewardWeights)
    nsrl: NsrlConfig = field(default_factory=NsrlConfig)

    @property
    def dt(self) -> float:
        return 1.0 / self.decision_hz

    def validate(self) -> "ArenaConfig":
        def need(ok: bool, key: str, expected: str):
            if not ok:
                raise ValueError(f"env config: {bad_value(key, getattr_path(self, key), expected)}")

        w, h = self.map_size
        need(len(self.map_size) == 2 and w > 0 and h > 0 and math.isfinite(w * h), "map_size",
             "two positive sizes in metres (x, y)")
        # the generator's work grows with the density; 10x the default already fills the map wall to wall
        need(0 <= self.obstacle_density <= MAX_OBSTACLE_DENSITY, "obstacle_density", f"in [0, {MAX_OBSTACLE_DENSITY:g}]")
        need(self.map_seed >= 0, "map_seed", ">= 0")
        need(self.max_steps >= 1, "max_steps", ">= 1")
        need(self.decision_hz > 0, "decision_hz", "> 0")
        need(1 <= self.physics_substeps <= 64, "physics_substeps", "1..64")
        need(self.region is None or 0 <= self.region < 8, "region", "None or a spawn region 0..7")
        lo, hi = self.spawn_distance
        need(0 < lo <= hi, "spawn_distance", "(min, max) metres with 0 < min <= max")
        need(0 < self.view_fov_deg < 180, "view_fov_deg", "in (0, 180)")
        need(0 < self.depth_vfov_deg < 180, "depth_vfov_deg", "in (0, 180)")
        for key in ("view_range", "depth_range", "lidar_range"):
            need(getattr(self, key) > 0, key, "> 0 metres")
        need(self.render_mode in (None, "rgb_array"), "render_mode", "None or 'rgb_array'")
        need(self.spawn_area in ("region", "map"), "spawn_area", "'region' or 'map'")
        need(self.terrain in TERRAINS, "terrain", " or ".join(repr(t) for t in TERRAINS))
        need(self.terrain == "generated" or self.map_file is None, "terrain",
             "'generated' with a map_file (a saved map has its own terrain)")
        for key in ("settlements", "woods", "relief"):
            need(0.0 <= getattr(self, key) <= MAX_MAP_KNOB, key, f"in [0, {MAX_MAP_KNOB:g}]")
            need(getattr(self, key) == 1.0 or self.terrain == "settled", key,
                 "1.0 unless terrain is 'settled' (the knob shapes the settled map only)")
        need(self.rifle.magazine >= 1, "rifle.magazine", ">= 1")
        need(0.0 <= self.rifle.reload_below_fraction <= 1.0, "rifle.reload_below_fraction", "in [0, 1]")
        need(self.intel_ping_s >= 0, "intel_ping_s", ">= 0 seconds (0: never)")
        for key in ("walk_m", "run_m", "sprint_m", "crouch_factor", "prone_factor"):
            need(getattr(self.combatant, f"footsteps_{key}") >= 0, f"combatant.footsteps_{key}", ">= 0")
        need(self.rifle.rounds_per_minute > 0, "rifle.rounds_per_minute", "> 0")
        substeps_per_minute = 60.0 * self.decision_hz * self.physics_substeps
        need(self.rifle.rounds_per_minute <= substeps_per_minute, "rifle.rounds_per_minute",
             f"at most one round per physics sub-step ({substeps_per_minute:g} with decision_hz and physics_substeps)")
        need(self.combatant.max_health > 0, "combatant.max_health", "> 0")
        cb, rf = self.combatant, self.rifle
        for key in ("damage_head", "damage_torso", "damage_legs"):
            need(getattr(cb, key) >= 0, f"combatant.{key}", ">= 0 health points")
        # the observation divides by sprint_speed, the air time by jump_speed / gravity, the view by pitch_limit
        for key in ("walk_speed", "run_speed", "sprint_speed", "jump_speed", "gravity"):
            need(getattr(cb, key) > 0, f"combatant.{key}", "> 0" + (" m/s^2" if key == "gravity" else " m/s"))
        for key in ("crouch_speed_factor", "prone_speed_factor", "ads_speed_factor"):
            need(0 < getattr(cb, key) <= 1, f"combatant.{key}", "in (0, 1]")
        need(0 < cb.pitch_limit_deg < 90, "combatant.pitch_limit_deg", "in (0, 90) degrees")
        need(rf.reserve >= 0, "rifle.reserve", ">= 0 rounds")
        # a reload of 0 s would never start (the magazine would never refill)
        need(rf.reload_seconds > 0, "rifle.reload_seconds", "> 0 seconds")
        need(rf.range > 0, "rifle.range", "> 0 metres")
        for key in ("spread_deg", "spread_per_speed_deg", "spread_airborne_deg", "recoil_pitch_deg", "recoil_yaw_deg"):
            need(0 <= getattr(rf, key) < 45, f"rifle.{key}", "in [0, 45) degrees")
        for key in ("spread_crouch_factor", "spread_prone_factor", "spread_ads_factor"):
            need(0 <= getattr(rf, key) <= 1, f"rifle.{key}", "in [0, 1]")
        need(rf.recoil_recovery_per_s >= 0, "rifle.recoil_recovery_per_s", ">= 0 per second")
        need(rf.hearing_radius >= 0, "rifle.hearing_radius", ">= 0 metres")
        need(0 <= rf.hearing_error <= 1, "rifle.hearing_error", "in [0, 1] (a fraction of the distance)")
        need(self.nsrl.navmesh_slice_steps >= 1, "nsrl.navmesh_slice_steps", ">= 1")
        need(self.nsrl.navmesh_time_limit_s > 0, "nsrl.navmesh_time_limit_s", "> 0")
        need(self.nsrl.search_cell_m >= 1.0, "nsrl.search_cell_m", ">= 1 metre")
        need(0 < self.nsrl.confidence_angle_deg < 45, "nsrl.confidence_angle_deg", "in (0, 45) degrees")
        need(self.nsrl.burst_gap_s >= 0, "nsrl.burst_gap_s", ">= 0")
        need(0 < self.nsrl.engage_angle_deg <= 180, "nsrl.engage_angle_deg", "in (0, 180] degrees")
        return self


def getattr_path(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def _coerce(value: Any, annotation: Any, key: str) -> Any:
    """The value as the annotated type, or a ValueError naming the key."""
    text = str(annotation)

    def bad(expected: str) -> ValueError:
        return ValueError(f"env config: {bad_value(key, value, expected)}")

    if value is None:
        if "Optional" in text or "None" in text:
            return None
        raise bad(f"a value of type {text}, not None")
    if "tuple" in text:
        try:
            items = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            raise bad("a pair of numbers") from None
        if len(items) != 2:
            raise bad("a pair of numbers")
        return items
    if "bool" in text:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if "int" in text:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer():
            raise bad("an integer")
        return int(value)
    if "float" in text:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("a number")
        if not math.isfinite(value):
            raise bad("a finite number")
        return float(value)
    if "str" in text:
        if not isinstance(value, str):
            raise bad("a string")
        return value
    return value


def _apply(target: Any, overrides: dict[str, Any], prefix: str) -> None:
    fields = {f.name: f for f in dataclasses.fields(target)}
    for key, value in overrides.items():
        name = f"{prefix}{key}"
        if key not in fields:
            raise ValueError(f"env config: unknown key {name!r}; known keys: {', '.join(sorted(fields))}")
        current = getattr(target, key)
        if dataclasses.is_dataclass(current):
            if dataclasses.is_dataclass(value):
                value = dataclasses.asdict(value)
            if not isinstance(value, dict):
                raise ValueError(f"env config: {bad_value(name, value, 'a mapping of its keys')}")
            _apply(current, dict(value), f"{name}.")
        else:
            setattr(target, key, _coerce(value, fields[key].type, name))


def make_config(config: ArenaConfig | dict | None = None, **overrides: Any) -> ArenaConfig:
    """An ``ArenaConfig`` from a base (a config, a mapping such as hydra's, or
    the defaults) with keyword overrides applied, validated."""
    result = ArenaConfig()
    if isinstance(config, ArenaConfig):
        config = dataclasses.asdict(config)
    if config:
        _apply(result, dict(config), "")
    _apply(result, overrides, "")
    return result.validate()
