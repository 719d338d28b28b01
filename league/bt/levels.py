"""Difficulty levels of the behaviour-tree opponents: one config file each.

A level is a ``BTLevel``: every field below is one documented knob, and
``conf/bt/<name>.yaml`` holds the values of level ``<name>``. Loading rejects
an unknown or mistyped key with an error that names it. No level is
omniscient: every level reads only its own observation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import yaml

CONF_DIR = Path(__file__).resolve().parents[2] / "conf" / "bt"
LEVEL_NAMES = ("bt_static", "bt_easy", "bt_medium", "bt_hard")
# The tree's branches in priority order; a level keeps a subset of them.
BRANCHES = ("take_cover", "reload", "engage", "chase", "search", "patrol")
PART_NAMES = ("head", "torso", "legs")
POSTURES = ("stand", "crouch", "prone")
SPEEDS = ("walk", "run", "sprint")


@dataclass(frozen=True)
class BTLevel:
    """The knobs of one difficulty level. Times are seconds, angles degrees,
    distances metres, health and magazine fractions of the full value."""

    name: str
    branches: tuple[str, ...] = BRANCHES  # branches of the tree, a subset of BRANCHES; none: stand still
    # -- reaction and aim ---------------------------------------------------
    reaction_s: float = 0.4  # from (re)acquiring the enemy to the first shot
    reaction_jitter: float = 0.3  # reaction time varies uniformly by this fraction either way
    aim_error_deg: float = 1.0  # standard deviation of the aim point's offset, redrawn each burst
    aim_priority: tuple[str, ...] = ("torso", "head", "legs")  # aim at the first visible part in this order
    max_turn_deg: float = 45.0  # largest barrel turn per decision
    recoil_control: float = 0.5  # fraction of the barrel's recoil pulled back when aiming
    # -- burst discipline ---------------------------------------------------
    burst_rounds: int = 6  # rounds per burst
    burst_pause_s: float = 0.2  # pause between bursts (the recoil settles)
    fire_tolerance: float = 2.0  # fire only while the barrel is within this many target radii of the aim point
    fire_range_m: float = 300.0  # hold fire (and close in) while the enemy is farther than this
    # -- posture and cover --------------------------------------------------
    ads: bool = False  # aim down sights while engaging (a third of the hip spread, slower moves)
    fight_posture: str = "stand"  # posture while firing: stand or crouch
    peek: bool = False  # at a cover edge lean out round it, at low cover rise to fire and duck between bursts
    engage_range_m: float = 40.0  # beyond this, walk toward a visible enemy between bursts
    cover_health: float = 0.0  # take cover when health is below this and a hit came within cover_hold_s; 0: never
    cover_hold_s: float = 3.0  # how long to stay in cover after the last hit taken
    reload_below: float = 0.0  # reload out of sight when the magazine is below this (0: only when empty)
    # -- finding the enemy --------------------------------------------------
    chase_s: float = 10.0  # chase the last known position while it is younger than this
    search_s: float = 25.0  # then search round it while it is younger than this; then patrol
    search_radius_m: float = 15.0  # search points lie this far round the last known position
    move_speed: str = "run"  # speed of chase, search and patrol: walk, run or sprint
    scan_deg: float = 40.0  # while moving out of combat, the view sweeps this far either side of the way
    look_around_s: float = 0.0  # every this long out of combat, look all round (a full turn in 0.8 s); 0: never

    def validate(self) -> "BTLevel":
        def need(ok: bool, key: str, expected: str) -> None:
            if not ok:
                raise ValueError(f"bt level {self.name!r}: {key}={getattr(self, key)!r}, expected {expected}")

        need(all(b in BRANCHES for b in self.branches) and len(set(self.branches)) == len(self.branches),
             "branches", f"distinct names out of {list(BRANCHES)}")
        need(self.reaction_s >= 0, "reaction_s", ">= 0 seconds")
        need(0 <= self.reaction_jitter <= 1, "reaction_jitter", "a fraction in [0, 1]")
        need(self.aim_error_deg >= 0, "aim_error_deg", ">= 0 degrees")
        need(len(self.aim_priority) >= 1 and all(p in PART_NAMES for p in self.aim_priority)
             and len(set(self.aim_priority)) == len(self.aim_priority),
             "aim_priority", f"distinct body parts out of {list(PART_NAMES)}")
        need(0 < self.max_turn_deg <= 45, "max_turn_deg", "in (0, 45] degrees (the largest gun_yaw step)")
        need(0 <= self.recoil_control <= 1, "recoil_control", "a fraction in [0, 1]")
        need(self.burst_rounds >= 1, "burst_rounds", ">= 1")
        need(self.burst_pause_s >= 0, "burst_pause_s", ">= 0 seconds")
        need(self.fire_tolerance > 0, "fire_tolerance", "> 0 target radii")
        need(self.fire_range_m > 0, "fire_range_m", "> 0 metres")
        need(self.fight_posture in POSTURES, "fight_posture", f"one of {list(POSTURES)}")
        need(self.engage_range_m > 0, "engage_range_m", "> 0 metres")
        need(0 <= self.cover_health <= 1, "cover_health", "a fraction in [0, 1]")
        need(0 <= self.cover_hold_s <= 10, "cover_hold_s",
             "in [0, 10] seconds (the observation's time since the last hit saturates at 10 s)")
        need(0 <= self.reload_below <= 1, "reload_below", "a fraction in [0, 1]")
        need(0 <= self.chase_s <= self.search_s <= 30, "chase_s",
             "0 <= chase_s <= search_s <= 30 seconds (the observation's ages saturate at 30 s)")
        need(self.search_radius_m > 0, "search_radius_m", "> 0 metres")
        need(self.move_speed in SPEEDS, "move_speed", f"one of {list(SPEEDS)}")
        need(0 <= self.scan_deg <= 90, "scan_deg", "in [0, 90] degrees")
        need(self.look_around_s == 0 or self.look_around_s >= 1.0, "look_around_s", "0 (never) or >= 1 second")
        need(self.look_around_s == 0 or self.max_turn_deg == 45, "look_around_s",
             "0 unless max_turn_deg is 45 (a look all round turns by the largest barrel step)")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float):
                need(math.isfinite(v), f.name, "a finite number")
        return self


_FIELDS = {f.name: f for f in dataclasses.fields(BTLevel)}


def _coerce(level: str, key: str, value, default):
    where = f"bt level {level!r}: {key}={value!r}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{where}, expected true or false")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer():
            raise ValueError(f"{where}, expected an integer")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}, expected a number")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ValueError(f"{where}, expected a string")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ValueError(f"{where}, expected a list of names")
        return tuple(value)
    raise AssertionError(f"no coercion for {key}")


def make_level(values: dict) -> BTLevel:
    """A validated level from a mapping of its knobs (``name`` required)."""
    values = dict(values)
    name = values.get("name")
    if not isinstance(name, str) or not name:
        raise ValueError(f"bt level: name={name!r}, expected the level's name")
    defaults = BTLevel(name=name)
    kwargs = {"name": name}
    for key, value in values.items():
        if key == "name":
            continue
        if key not in _FIELDS:
            raise ValueError(f"bt level {name!r}: unknown key {key!r}; known keys: {', '.join(sorted(_FIELDS))}")
        kwargs[key] = _coerce(name, key, value, getattr(defaults, key))
    return BTLevel(**kwargs).validate()


def load_level(name_or_path: str | Path) -> BTLevel:
    """Level ``bt_easy`` etc. from ``conf/bt/``, or a level file given by path."""
    path = Path(name_or_path)
    if path.suffix != ".yaml":
        path = CONF_DIR / f"{name_or_path}.yaml"
        if not path.exists():
            known = sorted(p.stem for p in CONF_DIR.glob("*.yaml"))
            raise ValueError(f"bt level {str(name_or_path)!r} not found in {CONF_DIR}; known levels: {known}")
    values = yaml.safe_load(path.read_text())
    if not isinstance(values, dict):
        raise ValueError(f"{path}: expected a mapping of level knobs, got {type(values).__name__}")
    values.setdefault("name", path.stem)
    return make_level(values)
