"""What a behaviour tree knows in one tick: its own observation, decoded.

Every slot is read by name through ``envs.spaces`` and multiplied back by the
scale ``envs.spaces`` gives it, the arena's own where the scale is the arena's
(``ArenaScales``); nothing here sees the opponent's hidden state. Positions
are local (forward, left) metres, angles degrees, ages seconds (``AGE_NEVER``
meaning "never or long ago", where the observation saturates).
"""

from __future__ import annotations

import math

import numpy as np

from envs import spaces as sp

_B, _O, _E = sp.BASIC.offset, sp.OPPONENT.offset, sp.ENV.offset
AGE_NEVER = sp.MEMORY_S  # a memory's age saturates there: never seen, or long ago
# lidar ray i points at local angle 360 * i / LIDAR_RAYS degrees
RAY_DEG = 360.0 / sp.LIDAR_RAYS
# the clearance of a direction is the nearest lidar hit within +-10 degrees of it
_HALF_WINDOW = int(round(10.0 / RAY_DEG))
_WINDOW = (np.arange(sp.LIDAR_RAYS)[:, None] + np.arange(-_HALF_WINDOW, _HALF_WINDOW + 1)[None, :]) % sp.LIDAR_RAYS


class Percept:
    """The decoded observation of one agent at one tick."""

    __slots__ = (
        "visible", "part_visible", "part_aim_error", "part_distance", "distance", "bearing_deg",
        "health", "magazine", "reserve", "reloading", "posture", "airborne", "ads", "recoil", "pitch_deg",
        "known", "known_f", "known_l", "known_age", "known_in_sight", "heard_age", "seen_age",
        "incoming_deg", "incoming_age", "since_hit", "under_fire",
        "cover_found", "cover_f", "cover_l", "cover_distance", "sector_distance", "sector_height",
        "clearance", "region_position", "region_bounds", "yaw_sin", "yaw_cos", "displacement", "blocked",
        "lidar", "lidar_range_m", "clearance_by_ray", "masks", "navigating",
    )

    def __init__(self, observation: dict, scales: sp.ArenaScales):
        """``scales``: the arena's (``envs.spaces.arena_scales(config)``) that encoded the observation."""
        b = observation["basic"].tolist()
        o = observation["opponent"].tolist()
        e = observation["env"].tolist()
        self.masks = observation["head_masks"]
        self.lidar = observation["lidar"]
        self.lidar_range_m = scales.lidar_range_m
        self.visible = o[_O("visible")] > 0.5
        pv = _O("part_visible")
        self.part_visible = (o[pv] > 0.5, o[pv + 1] > 0.5, o[pv + 2] > 0.5)
        ae = _O("part_aim_error")
        self.part_aim_error = tuple((sp.ANGLE_DEG * o[ae + 2 * k], sp.ANGLE_DEG * o[ae + 2 * k + 1]) for k in range(3))
        pd = _O("part_distance")
        self.part_distance = (sp.FAR_M * o[pd], sp.FAR_M * o[pd + 1], sp.FAR_M * o[pd + 2])
        self.distance = sp.FAR_M * o[_O("distance")]
        bs = _O("bearing")
        self.bearing_deg = math.degrees(math.atan2(o[bs], o[bs + 1]))

        self.health = b[_B("health")]
        am = _B("ammo")
        self.magazine, self.reserve, self.reloading = b[am], b[am + 1], b[am + 2] > 0.5
        ps = _B("posture")
        self.airborne = b[ps + 3] > 0.5
        self.posture = sp.POSTURE_CROUCH if b[ps + 1] > 0.5 else (sp.POSTURE_PRONE if b[ps + 2] > 0.5
                                                                   else sp.POSTURE_STAND)
        self.ads = b[_B("ads")] > 0.5
        rc = _B("recoil")
        self.recoil = (sp.ANGLE_DEG * b[rc], sp.ANGLE_DEG * b[rc + 1])
        vw = _B("view")
        self.yaw_sin, self.yaw_cos = b[vw], b[vw + 1]
        self.pitch_deg = b[vw + 2] * scales.pitch_limit_deg
        self.since_hit = sp.RECENT_S * b[_B("since_hit_taken")]
        self.under_fire = b[_B("under_fire")] > 0.5
        dp = _B("displacement")
        # the last step's actual move, forward, left metres
        self.displacement = (sp.DISPLACEMENT_M * b[dp], sp.DISPLACEMENT_M * b[dp + 1])
        self.blocked = b[_B("blocked")] > 0.5
        self.navigating = b[_B("navmesh")] > 0.5  # the env walks us along a navmesh path

        self.known_age = AGE_NEVER * o[_O("known_age")]
        self.known = self.known_age < AGE_NEVER
        kl = _O("known_local")
        self.known_f, self.known_l = sp.LOCAL_M * o[kl], sp.LOCAL_M * o[kl + 1]
        self.known_in_sight = o[_O("known_in_sight")] > 0.5
        self.heard_age = AGE_NEVER * o[_O("heard_age")]
        self.seen_age = AGE_NEVER * o[_O("last_seen_age")]
        ib = _O("incoming_bearing")
        self.incoming_deg = math.degrees(math.atan2(o[ib], o[ib + 1]))
        self.incoming_age = sp.RECENT_S * o[_O("incoming_age")]

        cv = _E("cover_from_threat")
        self.cover_found = e[cv + 3] > 0.5
        self.cover_f, self.cover_l = sp.NEAR_M * e[cv], sp.NEAR_M * e[cv + 1]
        self.cover_distance = sp.NEAR_M * e[cv + 2]
        cs = _E("cover_by_sector")
        self.sector_distance = tuple(sp.NEAR_M * e[cs + 2 * s] for s in range(sp.COVER_SECTORS))
        self.sector_height = tuple(sp.GROUND_M * e[cs + 2 * s + 1] for s in range(sp.COVER_SECTORS))
        self.clearance = sp.CLEARANCE_M * e[_E("clearance")]
        self.region_position = (b[_B("region_position")], b[_B("region_position") + 1])
        rb = _E("region_bounds")
        self.region_bounds = tuple(sp.LOCAL_M * e[rb + k] for k in range(4))  # west, east, south, north, capped
        self.clearance_by_ray = None  # filled on demand by steering

    # -- derived -------------------------------------------------------------

    @property
    def known_distance(self) -> float:
        return math.hypot(self.known_f, self.known_l)

    @property
    def known_bearing_deg(self) -> float:
        return math.degrees(math.atan2(self.known_l, self.known_f))

    def world_to_local(self, dx: float, dy: float) -> tuple[float, float]:
        """A world-frame offset (east, north) in the local frame (forward, left)."""
        c, s = self.yaw_cos, self.yaw_sin
        return dx * c + dy * s, -dx * s + dy * c

    def local_to_world(self, f: float, l: float) -> tuple[float, float]:
        c, s = self.yaw_cos, self.yaw_sin
        return f * c - l * s, f * s + l * c

    def ray_clearance(self) -> np.ndarray:
        """Per lidar ray direction, metres to the nearest hit within +-10 degrees of it."""
        if self.clearance_by_ray is None:
            self.clearance_by_ray = self.lidar[:, 0][_WINDOW].min(axis=1) * self.lidar_range_m
        return self.clearance_by_ray
