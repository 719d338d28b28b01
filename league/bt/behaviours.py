"""The leaves of the expert-prior tree: conditions and actions on py_trees.

Every leaf shares one ``TreeContext``: the level's knobs, the BT's own
random generator, this tick's ``Percept`` (the decoded observation), the
``Command`` being built, and the ``Memory`` kept between ticks. The context
is a plain object rather than a py_trees blackboard because a blackboard
access costs microseconds and a tick must stay far under a millisecond.

A condition returns SUCCESS or FAILURE; an action writes the heads it owns
into the command and returns RUNNING (or SUCCESS where a sibling in a
parallel goes on writing).
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
from py_trees.common import Status

from envs import spaces as sp
from envs.config import ArenaConfig
from league.bt.command import PITCH_STEPS, YAW_STEPS, Command, nearest_step, wrap_deg
from league.bt.levels import PART_NAMES, BTLevel
from league.bt.percept import Percept
from league.bt.steering import Steering

# The enemy counts as newly acquired (the reaction time applies again) after this long unseen.
REACQUIRE_S = 1.0
# Close enough to a cover point, a chased position or a search or patrol point to count as there.
COVER_ARRIVE_M = 0.3
ARRIVE_M = 3.0
# While ducking behind low cover between bursts, the fight goes on this long without a sighting.
DUCK_S = 1.0
# Cover this near in a front sector is "at a cover edge"; cover lower than LOW_COVER_M is crouch cover.
EDGE_M = 1.5
LOW_COVER_M = 1.3
TALL_COVER_M = 1.45
# A navmesh path that makes no headway for NAV_STALL_S is not asked for again for NAV_DISTRUST_S
# (the env runs a path until it arrives, a fight starts or its time limit passes).
NAV_STALL_S = 2.0
NAV_DISTRUST_S = 30.0
# Body part radii (m) the aim tolerance is measured against, PART_NAMES order.
PART_RADIUS_M = (0.13, 0.25, 0.2)
# The barrel cannot be laid finer than its smallest steps allow: the tolerance never goes below this.
FINEST_AIM_DEG = 0.25
SPEED = {"walk": sp.MOVE_WALK, "run": sp.MOVE_RUN, "sprint": sp.MOVE_SPRINT}
FIGHT_POSTURE = {"stand": sp.POSTURE_STAND, "crouch": sp.POSTURE_CROUCH, "prone": sp.POSTURE_PRONE}
# The view sweeps once every SCAN_PERIOD_S while moving out of combat; a look all round
# turns by the largest barrel step for LOOK_AROUND_TICKS.
SCAN_PERIOD_S = 4.0
LOOK_AROUND_TICKS = 8


class Memory:
    """What the tree keeps between ticks; times are tick counts."""

    def __init__(self) -> None:
        self.tick = 0
        self.last_visible = -(10 ** 9)
        self.react_until = 0
        self.burst_left = 0
        self.pause_until = 0
        self.aim_offset = (0.0, 0.0)  # degrees yaw, pitch added to the aim point
        self.residual_deg = math.inf  # how far the barrel will be from the aim point after this tick's turn
        self.target_radius_deg = 0.0
        self.ducking = False
        self.search_offset: tuple[float, float] | None = None  # world-frame offset from the known position
        self.patrol_point: tuple[float, float] | None = None  # in region coordinates, [-1, 1]^2
        self.nav_stalled = 0  # ticks a running navmesh path has made no headway
        self.navmesh_off_until = 0


class TreeContext:
    """Shared by every leaf of one tree."""

    def __init__(self, level: BTLevel, decision_hz: float, arena: ArenaConfig | None = None):
        self.level = level
        self.decision_hz = decision_hz
        self.scales = sp.arena_scales(arena)  # the observation's arena-dependent scales, decoded each tick
        self.rng = np.random.default_rng(0)
        self.memory = Memory()
        self.steering = Steering(decision_hz, self.rng)
        self.percept: Percept | None = None
        self.command = Command()
        self.speed = SPEED[level.move_speed]

    def ticks(self, seconds: float) -> int:
        return int(round(seconds * self.decision_hz))

    def reset(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)
        self.memory = Memory()
        self.steering = Steering(self.decision_hz, self.rng)

    def sense(self, observation: dict) -> None:
        """Start a tick: decode the observation and update what perception remembers."""
        m, lv = self.memory, self.level
        m.tick += 1
        p = self.percept = Percept(observation, self.scales)
        self.command = Command()
        if p.visible:
            if m.tick - m.last_visible > self.ticks(REACQUIRE_S):
                jitter = self.rng.uniform(-lv.reaction_jitter, lv.reaction_jitter)
                m.react_until = m.tick + self.ticks(lv.reaction_s * (1.0 + jitter))
                m.burst_left = lv.burst_rounds
                m.pause_until = 0
                self.draw_aim_offset()
            m.last_visible = m.tick
        stalled = p.navigating and math.hypot(*p.displacement) < 0.05
        m.nav_stalled = m.nav_stalled + 1 if stalled else 0
        if m.nav_stalled >= self.ticks(NAV_STALL_S):
            m.navmesh_off_until = m.tick + self.ticks(NAV_DISTRUST_S)
            m.nav_stalled = 0

    def path(self, navmesh_path: int) -> int:
        """The path_type to ask for: the navmesh one, unless a navmesh path stalled lately."""
        return navmesh_path if self.memory.tick >= self.memory.navmesh_off_until else sp.PATH_ATOMIC

    def draw_aim_offset(self) -> None:
        sd = self.level.aim_error_deg
        self.memory.aim_offset = (float(self.rng.normal(0.0, sd)), float(self.rng.normal(0.0, sd)))

    def look_toward(self, bearing_deg: float) -> None:
        """Turn the barrel toward a local bearing and level it."""
        self.command.turn_deg = wrap_deg(bearing_deg)
        self.command.pitch_deg = -self.percept.pitch_deg

    def look_out(self, heading_deg: float) -> None:
        """Out of combat: sweep the view either side of the way ahead, and every
        look_around_s look all round (a full turn at the largest barrel step)."""
        lv, tick = self.level, self.memory.tick
        every = self.ticks(lv.look_around_s)
        if every > 0 and tick % every < LOOK_AROUND_TICKS:
            self.command.turn_deg = 360.0 / LOOK_AROUND_TICKS
            self.command.pitch_deg = -self.percept.pitch_deg
            return
        phase = 2.0 * math.pi * tick / self.ticks(SCAN_PERIOD_S)
        self.look_toward(heading_deg + lv.scan_deg * math.sin(phase))

    def finish(self, out: np.ndarray) -> np.ndarray:
        """End a tick: limit the turn, steer round obstacles, and write legal heads."""
        cmd, lv = self.command, self.level
        cmd.turn_deg = max(-lv.max_turn_deg, min(lv.max_turn_deg, cmd.turn_deg))
        return cmd.to_action(self.percept, self.steering, out)


class Leaf(py_trees.behaviour.Behaviour):
    """A behaviour of the expert tree, with the shared context."""

    def __init__(self, name: str, ctx: TreeContext):
        super().__init__(name)
        self.ctx = ctx


def _status(ok: bool) -> Status:
    return Status.SUCCESS if ok else Status.FAILURE


# -- conditions ---------------------------------------------------------------


class EnemyInFight(Leaf):
    """The enemy is visible, or we just ducked behind low cover between bursts."""

    def update(self) -> Status:
        p, m = self.ctx.percept, self.ctx.memory
        if p.visible:
            return Status.SUCCESS
        return _status(m.ducking and m.tick - m.last_visible <= self.ctx.ticks(DUCK_S))


class Hurt(Leaf):
    """Health is below the level's threshold and a hit came recently."""

    def update(self) -> Status:
        p, lv = self.ctx.percept, self.ctx.level
        return _status(p.health < lv.cover_health and p.since_hit < lv.cover_hold_s)


class CoverFound(Leaf):
    """The env found a point that hides us from the last known threat."""

    def update(self) -> Status:
        return _status(self.ctx.percept.cover_found)


class NeedsReload(Leaf):
    """Reloading, empty, or low on rounds with no enemy in sight (and a reload legal: the arena allows one
    only once the magazine is down to rifle.reload_below_fraction)."""

    def update(self) -> Status:
        p = self.ctx.percept
        if p.reloading:
            return Status.SUCCESS
        if not p.masks[sp.HEAD_OFFSETS[sp.H_SPECIAL] + sp.SPECIAL_RELOAD]:
            return Status.FAILURE
        return _status(p.magazine <= 0.0 or (not p.visible and p.magazine < self.ctx.level.reload_below))


class TrailFresh(Leaf):
    """The last known (seen or heard) position is recent and not yet reached."""

    def update(self) -> Status:
        p = self.ctx.percept
        return _status(p.known and p.known_age < self.ctx.level.chase_s and p.known_distance > ARRIVE_M)


class TrailWarm(Leaf):
    """The last known position is not so old that searching round it is pointless."""

    def update(self) -> Status:
        p = self.ctx.percept
        return _status(p.known and p.known_age < self.ctx.level.search_s)


# -- actions ------------------------------------------------------------------


class AimAtPart(Leaf):
    """Turn the barrel onto the first visible body part in the level's priority,
    plus the level's aim error, pulling back part of the recoil."""

    def __init__(self, name: str, ctx: TreeContext):
        super().__init__(name, ctx)
        self.priority = tuple(PART_NAMES.index(n) for n in ctx.level.aim_priority)

    def update(self) -> Status:
        p, m, lv, cmd = self.ctx.percept, self.ctx.memory, self.ctx.level, self.ctx.command
        if not p.visible:
            # ducking: keep the barrel where the enemy went down
            m.residual_deg = math.inf
            return Status.SUCCESS
        part = next((k for k in self.priority if p.part_visible[k]),
                    next(k for k in range(3) if p.part_visible[k]))
        err_yaw, err_pitch = p.part_aim_error[part]
        want_yaw = err_yaw - lv.recoil_control * p.recoil[0] + m.aim_offset[0]
        want_pitch = err_pitch - lv.recoil_control * p.recoil[1] + m.aim_offset[1]
        cmd.turn_deg = max(-lv.max_turn_deg, min(lv.max_turn_deg, want_yaw))
        cmd.pitch_deg = want_pitch
        step_yaw = nearest_step(YAW_STEPS, cmd.turn_deg)
        step_pitch = nearest_step(PITCH_STEPS, want_pitch)
        m.residual_deg = math.hypot(want_yaw - step_yaw, want_pitch - step_pitch)
        m.target_radius_deg = math.degrees(math.atan2(PART_RADIUS_M[part], max(p.part_distance[part], 1.0)))
        return Status.SUCCESS


class FireInBursts(Leaf):
    """After the reaction time and within the level's firing range, fire bursts
    of the level's length with pauses between, and only while the barrel is on
    the aim point within the level's tolerance."""

    def update(self) -> Status:
        p, m, lv, cmd = self.ctx.percept, self.ctx.memory, self.ctx.level, self.ctx.command
        if not p.visible or m.tick < m.react_until or m.tick < m.pause_until or p.distance > lv.fire_range_m:
            return Status.SUCCESS
        if m.residual_deg > max(lv.fire_tolerance * m.target_radius_deg, FINEST_AIM_DEG):
            return Status.SUCCESS
        cmd.fire = True
        m.burst_left -= 1
        if m.burst_left <= 0:
            m.burst_left = lv.burst_rounds
            m.pause_until = m.tick + 1 + self.ctx.ticks(lv.burst_pause_s)
            self.ctx.draw_aim_offset()
        return Status.SUCCESS


class FightingStance(Leaf):
    """Posture, sights and footwork while fighting: the level's firing posture
    and ADS; at a cover edge lean out round it, at low cover rise to fire and
    duck between bursts; away from cover, walk toward an enemy beyond the
    engage range between bursts (and all the way in from beyond the firing
    range: a slow advance that gives the enemy time)."""

    def update(self) -> Status:
        p, m, lv, cmd = self.ctx.percept, self.ctx.memory, self.ctx.level, self.ctx.command
        # up and shooting (or about to), as opposed to pausing between bursts
        rising = cmd.fire or m.tick >= m.pause_until
        cmd.posture = FIGHT_POSTURE[lv.fight_posture]
        cmd.special = sp.SPECIAL_ADS if lv.ads else sp.SPECIAL_NONE
        m.ducking = False
        at_cover = False
        if lv.peek:
            # sector 0 spans 0-45 degrees left of the view, sector 7 the 45 degrees to its right
            d_left, d_right = p.sector_distance[0], p.sector_distance[sp.COVER_SECTORS - 1]
            h_left, h_right = p.sector_height[0], p.sector_height[sp.COVER_SECTORS - 1]
            at_cover = min(d_left, d_right) < EDGE_M
            if d_left < EDGE_M and h_left >= TALL_COVER_M and d_right > EDGE_M + 1.0:
                cmd.lean = sp.LEAN_RIGHT
            elif d_right < EDGE_M and h_right >= TALL_COVER_M and d_left > EDGE_M + 1.0:
                cmd.lean = sp.LEAN_LEFT
            elif at_cover and max(h_left if d_left < EDGE_M else 0.0,
                                  h_right if d_right < EDGE_M else 0.0) < LOW_COVER_M:
                if rising:
                    cmd.posture = sp.POSTURE_STAND
                else:
                    cmd.posture = sp.POSTURE_CROUCH
                    m.ducking = True
        if p.visible and not cmd.fire and p.distance > lv.engage_range_m and not at_cover:
            cmd.walk_to(p.distance * math.cos(math.radians(p.bearing_deg)),
                        p.distance * math.sin(math.radians(p.bearing_deg)), sp.MOVE_WALK)
        return Status.RUNNING


class TakeCover(Leaf):
    """Run to the nearest point hidden from the threat (by navmesh once it is
    there), watching the threat; crouch there. Fails where the cover point no
    longer hides us, so the fight goes on."""

    def update(self) -> Status:
        p, cmd = self.ctx.percept, self.ctx.command
        if p.known:
            self.ctx.look_toward(p.known_bearing_deg)
        if p.cover_found and p.cover_distance > COVER_ARRIVE_M:
            cmd.walk_to(p.cover_f, p.cover_l, sp.MOVE_RUN)
            cmd.path = self.ctx.path(sp.PATH_NAVMESH_COVER)
            return Status.RUNNING
        # the cover point hides a crouching body: crouch first, then judge it
        if p.visible and p.posture == sp.POSTURE_CROUCH:
            return Status.FAILURE
        cmd.posture = sp.POSTURE_CROUCH
        return Status.RUNNING


class StartReload(Leaf):
    """Start a reload unless one runs already."""

    def update(self) -> Status:
        if not self.ctx.percept.reloading:
            self.ctx.command.special = sp.SPECIAL_RELOAD
        return Status.SUCCESS


class HoldCoverWhileReloading(Leaf):
    """While reloading, get into cover from a recent threat, or crouch where we are."""

    def update(self) -> Status:
        p, cmd = self.ctx.percept, self.ctx.command
        threatened = p.known and p.known_age < self.ctx.level.chase_s
        if threatened:
            self.ctx.look_toward(p.known_bearing_deg)
        if threatened and p.cover_found and p.cover_distance > COVER_ARRIVE_M:
            cmd.walk_to(p.cover_f, p.cover_l, sp.MOVE_RUN)
            cmd.path = self.ctx.path(sp.PATH_NAVMESH_COVER)
        else:
            cmd.posture = sp.POSTURE_CROUCH
        return Status.RUNNING


class ChaseKnownPosition(Leaf):
    """Head for the last known or heard position, facing it: by navmesh, and
    steering ``motion`` the same way (used where the env has no navmesh, or
    between its time slices)."""

    def update(self) -> Status:
        p, cmd = self.ctx.percept, self.ctx.command
        self.ctx.look_toward(p.known_bearing_deg)
        cmd.walk_to(p.known_f, p.known_l, self.ctx.speed)
        cmd.path = self.ctx.path(sp.PATH_NAVMESH_TARGET)
        return Status.RUNNING


class SearchArea(Leaf):
    """Walk from point to point round the last known position, sweeping the view."""

    def update(self) -> Status:
        p, m, cmd = self.ctx.percept, self.ctx.memory, self.ctx.command
        if m.search_offset is None or self._offset_reached(p, m.search_offset):
            ang = self.ctx.rng.uniform(0.0, 2.0 * math.pi)
            r = self.ctx.level.search_radius_m * self.ctx.rng.uniform(0.3, 1.0)
            m.search_offset = (r * math.cos(ang), r * math.sin(ang))
        f, l = self._local_point(p, m.search_offset)
        cmd.walk_to(f, l, self.ctx.speed)
        self.ctx.look_out(cmd.heading_deg)
        return Status.RUNNING

    @staticmethod
    def _local_point(p: Percept, offset: tuple[float, float]) -> tuple[float, float]:
        of, ol = p.world_to_local(*offset)
        return p.known_f + of, p.known_l + ol

    def _offset_reached(self, p: Percept, offset: tuple[float, float]) -> bool:
        return math.hypot(*self._local_point(p, offset)) < ARRIVE_M


class Patrol(Leaf):
    """Walk between random points of our spawn region (first near its middle,
    where an opponent spawned in the same region is likely to pass), sweeping
    the view."""

    def update(self) -> Status:
        p, m, cmd = self.ctx.percept, self.ctx.memory, self.ctx.command
        if m.patrol_point is None:
            m.patrol_point = tuple(self.ctx.rng.uniform(-0.25, 0.25, 2).tolist())
        f, l = self._local_point(p, m.patrol_point)
        if math.hypot(f, l) < ARRIVE_M:
            m.patrol_point = tuple(self.ctx.rng.uniform(-0.7, 0.7, 2).tolist())
            f, l = self._local_point(p, m.patrol_point)
        cmd.walk_to(f, l, self.ctx.speed)
        self.ctx.look_out(cmd.heading_deg)
        return Status.RUNNING

    @staticmethod
    def _local_point(p: Percept, point: tuple[float, float]) -> tuple[float, float]:
        """A point in region coordinates as a local offset; the region's size comes from
        the distances to its edges (capped at 100 m, so far edges read short: the way
        is still right, only the distance reads less)."""
        (rx, ry), (west, east, south, north) = p.region_position, p.region_bounds
        dx = 0.5 * (point[0] - rx) * (west + east)
        dy = 0.5 * (point[1] - ry) * (south + north)
        return p.world_to_local(dx, dy)


class Hold(Leaf):
    """Stand still and hold fire: the static level, a target for tests and the shooting range."""

    def update(self) -> Status:
        return Status.RUNNING
