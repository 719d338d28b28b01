"""The simulation core: two combatants on a map, as arrays indexed by agent.

``ArenaCore`` knows nothing of PettingZoo. Its state is one float64 array
``state[agent, column]`` (the ``S_*`` columns below) plus a few small arrays;
``step(actions)`` takes an int array ``(2, NUM_HEADS)`` and writes the
observation, mask, reward and event buffers in place. The hot work (movement,
collision, shots, perception, observation vectors) is numba-compiled and
allocates nothing.

Frame: x east, y north, z up, metres. Yaw is counter-clockwise from +x;
"local" vectors are (forward, left, up) in the agent's view frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs import spaces as sp
from envs.arena_map import ArenaMap, spawn_regions
from envs.config import ArenaConfig
from envs.navmesh import MAX_PATH_CORNERS, Navmesh
from envs.raycast import build_pyramid, depth_column, lidar_ray, line_of_sight, ray_disc, segment_hit

# -- numba's cache knows only this file's timestamp -----------------------------
# The kernels freeze constants of envs/spaces.py (head values, slot offsets) and inline the jitted
# functions of envs/raycast.py, so a change there alone would leave stale compiled kernels in the
# cache (numba keys a cached function on its own source file only). A stamp of those sources next
# to the cache drops it when they change.
def _drop_stale_kernel_cache() -> None:
    import hashlib
    from pathlib import Path

    here = Path(__file__).resolve().parent
    digest = hashlib.sha256(b"".join((here / name).read_bytes() for name in ("spaces.py", "raycast.py"))).hexdigest()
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


NUM_AGENTS = 2

# -- per-agent state columns ------------------------------------------------
(S_X, S_Y, S_Z, S_VX, S_VY, S_VZ, S_YAW, S_PITCH, S_HEALTH, S_MAG, S_RESERVE, S_RELOAD_LEFT,
 S_FIRE_COOLDOWN, S_POSTURE, S_AIRBORNE, S_AIR_TIME, S_LEAN, S_ADS, S_SPRINTING, S_RECOIL_YAW,
 S_RECOIL_PITCH, S_SPREAD, S_BLOCKED, S_DISP_F, S_DISP_L, S_DMG_TAKEN_STEP, S_DMG_DEALT_STEP,
 S_SHOTS_STEP, S_SHOTS_TOTAL, S_HITS_TOTAL, S_DMG_TAKEN_TOTAL, S_DMG_DEALT_TOTAL, S_LAST_HIT_TAKEN_T,
 S_LAST_SHOT_T, S_LAST_POSTURE_T, S_PREV_YAW_DELTA, S_SEEN_EVER, S_SEEN_X, S_SEEN_Y, S_SEEN_Z,
 S_SEEN_T, S_HEARD_X, S_HEARD_Y, S_HEARD_Z, S_HEARD_T, S_HEARD_NOW, S_HEARD_COUNT, S_INCOMING_DX,
 S_INCOMING_DY, S_INCOMING_T, S_VISIBLE, S_PART_VIS0, S_PART_VIS1, S_PART_VIS2, S_DIST_PREV,
 S_TRACK_T, S_HITS_STEP, S_BLIND_SHOTS_STEP, S_POSTURE_SPAM, S_ALIVE, S_FIRED_STEP,
 # navmesh: a path runs, since when, index of the next corner, corners in the path, walking speed
 S_NAV_RUNNING, S_NAV_T0, S_NAV_I, S_NAV_N, S_NAV_SPEED,
 # the nearest cover from the last known threat (from the env observation)
 S_COVER_X, S_COVER_Y, S_COVER_FOUND,
 # shooting rules: time and angular offset (yaw, pitch) of the last rule-placed shot
 S_BURST_T, S_BURST_DYAW, S_BURST_DPITCH,
 # decisions in a row that a running path made no progress
 S_NAV_STALL, S_NSRL,
 # how far this step's footsteps carry (metres; 0: silent), and the barrel-to-target angle of the
 # last step (radians; -1 when the target was not visible), for the aim shaping
 S_NOISE_R, S_AIM_PREV,
 # where the agent stood when the last step began, for the navigation reward's own-motion term
 S_PREV_X, S_PREV_Y) = range(78)  # unpacking fails at import unless the count matches the names
NUM_STATE = S_PREV_Y + 1  # derived: a column added at the end moves it, nothing else to update
NEVER = -1.0e9  # timestamp of something that has not happened

# -- world scalars ----------------------------------------------------------
W_TIME, W_STEP, W_FIGHT_START, W_REGION = range(4)
NUM_WORLD = 4

# -- postures as stored in S_POSTURE (airborne is S_AIRBORNE on top of stand) --
ST_STAND, ST_CROUCH, ST_PRONE = 0, 1, 2

# -- body parts ---------------------------------------------------------------
PART_NAMES = ("head", "torso", "legs")
PART_HEAD, PART_TORSO, PART_LEGS = 0, 1, 2
# Per posture (stand, crouch, prone): per part (z0, z1, radius, forward offset)
# above the feet, metres. Prone lies along the view direction.
PARTS = np.array([
    [[1.45, 1.78, 0.13, 0.0], [0.90, 1.45, 0.25, 0.0], [0.00, 0.90, 0.20, 0.0]],
    [[0.85, 1.08, 0.13, 0.10], [0.45, 0.85, 0.25, 0.05], [0.00, 0.45, 0.25, 0.0]],
    [[0.00, 0.32, 0.13, 0.85], [0.00, 0.30, 0.25, 0.25], [0.00, 0.25, 0.20, -0.55]],
])
EYE_HEIGHT = np.array([1.62, 0.98, 0.28])
# Points along the prone body's axis, from the legs' centre to the head's, at
# most 0.25 m apart: with the blocked grid's clearance (AGENT_RADIUS, 0.4 m)
# round each, no obstacle comes within the body's radius of the axis.
PRONE_AXIS = np.linspace(PARTS[ST_PRONE, PART_LEGS, 3], PARTS[ST_PRONE, PART_HEAD, 3], 7)
LEAN_OFFSET = 0.35  # metres sideways for eye, head and torso
STEP_LIFT_LIDAR = 0.5  # the lidar ring is cast this high above the feet
MAX_SHOTS_PER_STEP = 8

# -- reward terms, in RewardWeights order ------------------------------------
REWARD_TERMS = ("win", "lose", "draw", "navigation", "hit_dealt", "hit_taken", "damage_dealt", "damage_taken",
                "aim", "blind_fire", "jitter", "posture_spam", "exposed_under_fire")
(R_WIN, R_LOSE, R_DRAW, R_NAV, R_HIT_DEALT, R_HIT_TAKEN, R_DMG_DEALT, R_DMG_TAKEN, R_AIM, R_BLIND, R_JITTER,
 R_POSTURE_SPAM, R_EXPOSED) = range(len(REWARD_TERMS))
# The "human-like" penalties, scaled by the reset option penalty_scale (a curriculum phases them in).
HUMAN_LIKE_TERMS = (R_BLIND, R_JITTER, R_POSTURE_SPAM, R_EXPOSED)

# -- shot event record: SHOT_FIELDS per shot --------------------------------
SHOT_FIELDS = ("origin_x", "origin_y", "origin_z", "impact_x", "impact_y", "impact_z", "part", "damage")
NUM_SHOT_FIELDS = len(SHOT_FIELDS)

# -- numeric parameters handed to the kernels --------------------------------
(P_DT, P_SUBSTEPS, P_MAX_HEALTH, P_DMG_HEAD, P_DMG_TORSO, P_DMG_LEGS, P_WALK, P_RUN, P_SPRINT,
 P_CROUCH_F, P_PRONE_F, P_ADS_F, P_JUMP_V, P_GRAVITY, P_PITCH_LIMIT, P_MAG, P_RESERVE, P_ROUND_PERIOD,
 P_RELOAD_S, P_RANGE, P_SPREAD, P_SPREAD_SPEED, P_SPREAD_CROUCH, P_SPREAD_PRONE, P_SPREAD_ADS,
 P_SPREAD_AIR, P_RECOIL_P, P_RECOIL_Y, P_RECOIL_RECOVERY, P_HEAR_R, P_HEAR_ERR, P_FOV, P_VFOV,
 P_VIEW_RANGE, P_DEPTH_RANGE, P_LIDAR_RANGE, P_MAP_W, P_MAP_H, P_MAX_TOP, P_AIR_TIME, P_NAVMESH, P_RULES,
 P_SLICE, P_NAV_LIMIT, P_CONF_ANGLE, P_BURST_GAP, P_TRUE_TARGET, P_ENGAGE_ANGLE, P_RELOAD_BELOW, P_STEP_WALK,
 P_STEP_RUN, P_STEP_SPRINT, P_STEP_CROUCH_F, P_STEP_PRONE_F, P_CONF_SPREAD, P_SEARCH) = range(56)
NUM_PARAMS = P_SEARCH + 1

YAW_DELTAS = np.radians(np.array(sp.GUN_YAW_DELTAS_DEG))
PITCH_DELTAS = np.radians(np.array(sp.GUN_PITCH_DELTAS_DEG))
MOTION_ANGLES = np.radians(np.array(sp.MOTION_ANGLES_DEG))
LIDAR_ANGLES = np.arange(sp.LIDAR_RAYS) * (2.0 * np.pi / sp.LIDAR_RAYS)
LIDAR_DIRS = np.stack([np.cos(LIDAR_ANGLES), np.sin(LIDAR_ANGLES)], axis=1)  # view frame
LIDAR_KIND_SCALE = len(sp.OBSTACLE_KINDS) + 1  # hit_kind = (kind index + 1) / scale; opponent = 1
NUM_KINDS = len(sp.OBSTACLE_KINDS)

# Observation offsets as plain ints for the kernels.
_B, _O, _E = sp.BASIC.offset, sp.OPPONENT.offset, sp.ENV.offset
B_POSITION, B_VIEW, B_VEL_W, B_VEL_L, B_HEALTH, B_AMMO, B_POSTURE, B_LEAN, B_ADS, B_SPRINT = (
    _B("position"), _B("view"), _B("velocity_world"), _B("velocity_local"), _B("health"), _B("ammo"),
    _B("posture"), _B("lean"), _B("ads"), _B("sprinting"))
B_RECOIL, B_SPREAD, B_NAVMESH, B_TIME_LEFT, B_REGION, B_REGION_POS, B_BOUNDS, B_PREV_ACTION = (
    _B("recoil"), _B("spread"), _B("navmesh"), _B("time_left"), _B("region"), _B("region_position"),
    _B("bounds"), _B("previous_action"))
B_SLOPE, B_STATS, B_IN_COMBAT, B_UNDER_FIRE, B_SINCE_HIT, B_SINCE_SHOT, B_AIR, B_EYE = (
    _B("ground_slope"), _B("episode_stats"), _B("in_combat"), _B("under_fire"), _B("since_hit_taken"),
    _B("since_own_shot"), _B("airborne_time"), _B("eye_height"))
B_BLOCKED, B_DISP, B_DMG_TAKEN, B_DMG_DEALT, B_SHOTS = (
    _B("blocked"), _B("displacement"), _B("damage_taken_step"), _B("damage_dealt_step"), _B("shots_step"))
O_VISIBLE, O_IN_FOV, O_PART_VIS, O_AIM_ERR, O_PART_DIST, O_REL_L, O_REL_W, O_DIST, O_BEARING = (
    _O("visible"), _O("in_fov"), _O("part_visible"), _O("part_aim_error"), _O("part_distance"),
    _O("relative_local"), _O("relative_world"), _O("distance"), _O("bearing"))
O_ELEV, O_VEL, O_SPEED, O_POSTURE, O_LEAN, O_ADS, O_RELOADING, O_FACING, O_AIMING, O_FIRING = (
    _O("elevation"), _O("velocity_local"), _O("speed"), _O("posture"), _O("lean"), _O("ads"),
    _O("reloading"), _O("facing"), _O("aiming_at_us"), _O("firing"))
O_HEALTH_EST, O_SEEN_EVER, O_SEEN_L, O_SEEN_W, O_SEEN_AGE, O_SEEN_DIST, O_SEEN_BEAR = (
    _O("health_estimate"), _O("seen_ever"), _O("last_seen_local"), _O("last_seen_world"),
    _O("last_seen_age"), _O("last_seen_distance"), _O("last_seen_bearing"))
O_HEARD_NOW, O_HEARD_L, O_HEARD_W, O_HEARD_AGE, O_HEARD_DIST, O_HEARD_BEAR = (
    _O("heard_now"), _O("heard_local"), _O("heard_world"), _O("heard_age"), _O("heard_distance"),
    _O("heard_bearing"))
O_INC_BEAR, O_INC_AGE, O_KNOWN_L, O_KNOWN_AGE, O_KNOWN_LOS, O_TRACK, O_DIST_CHANGE, O_COMBAT_T = (
    _O("incoming_bearing"), _O("incoming_age"), _O("known_local"), _O("known_age"), _O("known_in_sight"),
    _O("track"), _O("distance_change"), _O("combat_time"))
O_HEARD_COUNT, O_SAME_REGION, O_CROSSHAIR, O_MOVING = (
    _O("heard_count"), _O("same_region"), _O("target_in_crosshair"), _O("moving"))
E_OBST_H, E_GROUND_H, E_SECTORS, E_NEAREST, E_NEAREST_KIND, E_COVER, E_BOUNDS_L, E_CENTRE = (
    _E("obstacle_height"), _E("ground_height"), _E("cover_by_sector"), _E("nearest_cover"),
    _E("nearest_cover_kind"), _E("cover_from_threat"), _E("bounds_local"), _E("to_map_centre"))
E_REGION_B, E_TERRAIN, E_AHEAD_G, E_LIDAR_KINDS, E_OPEN, E_CLEAR, E_IN_OPEN, E_AHEAD, E_TALLEST, E_OCC = (
    _E("region_bounds"), _E("terrain"), _E("ground_ahead"), _E("lidar_kinds"), _E("open_fraction"),
    _E("clearance"), _E("in_open"), _E("ahead_distance"), _E("tallest_near"), _E("occupied_fraction"))
LOCAL_GRID = sp.LOCAL_GRID
LOCAL_CELL = sp.LOCAL_CELL
TRACK_LEN = 8
H_OFFSETS = np.array(sp.HEAD_OFFSETS, dtype=np.int64)
DEPTH_H, DEPTH_W = sp.DEPTH_SHAPE
RAND_PER_SHOT = 5
NUM_RAND_SHOTS = 64  # the shots of a step draw from rand[:NUM_RAND_SHOTS] ...
RAND_FOOTSTEPS = NUM_RAND_SHOTS  # ... and the heard footsteps' errors from the 2 * NUM_AGENTS after
NUM_RAND = NUM_RAND_SHOTS + 2 * NUM_AGENTS


# ===========================================================================
# Small geometry helpers
# ===========================================================================


@njit(cache=True, inline="always")
def _clip(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True, inline="always")
def _wrap(a):
    """Angle in (-pi, pi]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def ground_at(ground, cs, x, y):
    """Bilinear ground height between cell centres."""
    ny, nx = ground.shape
    gx = _clip(x / cs - 0.5, 0.0, nx - 1.000001)
    gy = _clip(y / cs - 0.5, 0.0, ny - 1.000001)
    ix, iy = int(gx), int(gy)
    fx, fy = gx - ix, gy - iy
    ix1, iy1 = min(ix + 1, nx - 1), min(iy + 1, ny - 1)
    g0 = ground[iy, ix] * (1 - fx) + ground[iy, ix1] * fx
    g1 = ground[iy1, ix] * (1 - fx) + ground[iy1, ix1] * fx
    return g0 * (1 - fy) + g1 * fy


@njit(cache=True, inline="always")
def _blocked_at(blocked, cs, x, y):
    ny, nx = blocked.shape
    ix, iy = int(math.floor(x / cs)), int(math.floor(y / cs))
    if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
        return True
    return blocked[iy, ix]


@njit(cache=True)
def body_fits(blocked, cs, x, y, yaw, posture):
    """Whether a body of this posture may lie at (x, y) facing yaw. Upright,
    the body is its centre (the blocked grid keeps it AGENT_RADIUS from
    obstacles); prone, it is a capsule along the view from the legs to the
    head, every point of its axis kept as clear as a centre."""
    if posture != ST_PRONE:
        return not _blocked_at(blocked, cs, x, y)
    c, s = math.cos(yaw), math.sin(yaw)
    for o in PRONE_AXIS:
        if _blocked_at(blocked, cs, x + c * o, y + s * o):
            return False
    return True


@njit(cache=True)
def eye_position(st, a):
    """(x, y, z) of agent a's eye."""
    p = int(st[a, S_POSTURE])
    yaw = st[a, S_YAW]
    x, y = st[a, S_X], st[a, S_Y]
    lean = st[a, S_LEAN]
    if lean != 0 and p != ST_PRONE:
        side = LEAN_OFFSET if lean == sp.LEAN_LEFT else -LEAN_OFFSET
        x += -math.sin(yaw) * side
        y += math.cos(yaw) * side
    if p == ST_PRONE:
        x += math.cos(yaw) * PARTS[ST_PRONE, PART_HEAD, 3]
        y += math.sin(yaw) * PARTS[ST_PRONE, PART_HEAD, 3]
    return x, y, st[a, S_Z] + EYE_HEIGHT[p]


@njit(cache=True)
def body_parts(st, b, out):
    """Write agent b's parts into out[part] = (cx, cy, z0, z1, radius)."""
    p = int(st[b, S_POSTURE])
    yaw = st[b, S_YAW]
    fx, fy = math.cos(yaw), math.sin(yaw)
    lean = st[b, S_LEAN]
    side = 0.0
    if lean != 0 and p != ST_PRONE:
        side = LEAN_OFFSET if lean == sp.LEAN_LEFT else -LEAN_OFFSET
    for k in range(3):
        off = PARTS[p, k, 3]
        s = side if k != PART_LEGS else 0.0
        out[k, 0] = st[b, S_X] + fx * off - fy * s
        out[k, 1] = st[b, S_Y] + fy * off + fx * s
        out[k, 2] = st[b, S_Z] + PARTS[p, k, 0]
        out[k, 3] = st[b, S_Z] + PARTS[p, k, 1]
        out[k, 4] = PARTS[p, k, 2]


PART_POINTS = 5  # surface points per body part that visibility traces to


@njit(cache=True)
def part_point(parts, k, ex, ey, i):
    """Surface point i (0..PART_POINTS-1) of body part k as seen from an eye at (ex, ey): the near face at mid
    height, the left and right silhouette at mid height, and the near rim of the top and of the bottom.
    Tracing only the centre missed a part that showed an edge round cover; visibility and the spawn check
    trace to these same points, so "hidden" at spawn and "not visible" in the observation agree."""
    cx, cy, z0, z1, r = parts[k, 0], parts[k, 1], parts[k, 2], parts[k, 3], parts[k, 4]
    ux, uy = ex - cx, ey - cy
    n = math.sqrt(ux * ux + uy * uy)
    if n < 1e-6:
        ux, uy = 1.0, 0.0
    else:
        ux, uy = ux / n, uy / n
    zm = 0.5 * (z0 + z1)
    if i == 0:
        return cx + ux * r, cy + uy * r, zm
    if i == 1:
        return cx - uy * r, cy + ux * r, zm
    if i == 2:
        return cx + uy * r, cy - ux * r, zm
    if i == 3:
        return cx + ux * r, cy + uy * r, z1
    # 5 cm up: the legs' bottom is on the ground, which the height grid may hold a little higher
    return cx + ux * r, cy + uy * r, z0 + 0.05


@njit(cache=True)
def part_in_sight(top, cs, ex, ey, ez, parts, k):
    """Some surface point of body part k is in line of sight from the eye."""
    for i in range(PART_POINTS):
        px, py, pz = part_point(parts, k, ex, ey, i)
        if line_of_sight(top, cs, ex, ey, ez, px, py, pz):
            return True
    return False


@njit(cache=True)
def ray_body(parts, ox, oy, oz, dx, dy, dz):
    """First body part a 3-D unit ray hits: (distance, part) or (inf, -1).

    Each part is a vertical cylinder; the ray meets it where its horizontal
    projection enters the disc, or at the cylinder's cap height inside it."""
    horiz = math.sqrt(dx * dx + dy * dy)
    best_t, best_k = math.inf, -1
    if horiz < 1e-9:
        return best_t, best_k
    hx, hy = dx / horiz, dy / horiz
    for k in range(3):
        cx, cy, z0, z1, r = parts[k, 0], parts[k, 1], parts[k, 2], parts[k, 3], parts[k, 4]
        th = ray_disc(ox, oy, hx, hy, cx, cy, r)
        if th < 0.0:
            continue
        # horizontal exit distance
        ex, ey = cx - ox, cy - oy
        along = ex * hx + ey * hy
        perp2 = max(ex * ex + ey * ey - along * along, 0.0)
        th_out = along + math.sqrt(max(r * r - perp2, 0.0))
        t_in, t_out = th / horiz, th_out / horiz
        z_in, z_out = oz + dz * t_in, oz + dz * t_out
        if z0 <= z_in <= z1:
            t_hit = t_in
        elif min(z_in, z_out) <= z1 and max(z_in, z_out) >= z0:
            # enters through a cap
            z_cap = z1 if z_in > z1 else z0
            t_hit = (z_cap - oz) / dz if dz != 0.0 else t_in
        else:
            continue
        if t_hit < best_t:
            best_t, best_k = t_hit, k
    return best_t, best_k


@njit(cache=True, inline="always")
def _local(yaw, vx, vy):
    c, s = math.cos(yaw), math.sin(yaw)
    return vx * c + vy * s, -vx * s + vy * c


@njit(cache=True)
def _edge_distance(x, y, dx, dy, w, h):
    """Distance from (x, y) along the unit direction to the map's edge."""
    t = math.inf
    if dx > 1e-9:
        t = min(t, (w - x) / dx)
    elif dx < -1e-9:
        t = min(t, -x / dx)
    if dy > 1e-9:
        t = min(t, (h - y) / dy)
    elif dy < -1e-9:
        t = min(t, -y / dy)
    return max(t, 0.0)


# ===========================================================================
# The step
# ===========================================================================


@njit(cache=True)
def _spread(st, a, prm):
    p = int(st[a, S_POSTURE])
    s = prm[P_SPREAD]
    if p == ST_CROUCH:
        s *= prm[P_SPREAD_CROUCH]
    elif p == ST_PRONE:
        s *= prm[P_SPREAD_PRONE]
    if st[a, S_ADS] > 0:
        s *= prm[P_SPREAD_ADS]
    speed = math.sqrt(st[a, S_VX] ** 2 + st[a, S_VY] ** 2)
    s += prm[P_SPREAD_SPEED] * speed
    if st[a, S_AIRBORNE] > 0:
        s += prm[P_SPREAD_AIR]
    return s


@njit(cache=True)
def _decide(st, world, a, act, prm, blocked, cs):
    """Apply one agent's decision: aim, posture, special, desired velocity."""
    t = world[W_TIME]
    # aim: the body faces the barrel; a prone body turns only where it fits
    dyaw = YAW_DELTAS[act[sp.H_GUN_YAW]]
    if (dyaw != 0.0 and st[a, S_POSTURE] == ST_PRONE
            and not body_fits(blocked, cs, st[a, S_X], st[a, S_Y], st[a, S_YAW] + dyaw, ST_PRONE)):
        dyaw = 0.0
    st[a, S_YAW] = _wrap(st[a, S_YAW] + dyaw)
    lim = prm[P_PITCH_LIMIT]
    if act[sp.H_GUN_PITCH] == sp.PITCH_LEVEL:
        st[a, S_PITCH] = 0.0
    else:
        st[a, S_PITCH] = _clip(st[a, S_PITCH] + PITCH_DELTAS[act[sp.H_GUN_PITCH]], -lim, lim)
    prev = st[a, S_PREV_YAW_DELTA]
    st[a, S_PREV_YAW_DELTA] = dyaw
    jitter = abs(dyaw) >= math.radians(10.0) - 1e-9 and abs(prev) >= math.radians(10.0) - 1e-9 and dyaw * prev < 0

    # posture; a jump is a hop from standing or crouching, ignored while airborne or prone
    want = act[sp.H_POSTURE]
    st[a, S_POSTURE_SPAM] = 0.0
    if st[a, S_AIRBORNE] == 0:
        cur = int(st[a, S_POSTURE])
        if want == sp.POSTURE_JUMP:
            if cur != ST_PRONE:
                st[a, S_AIRBORNE] = 1.0
                st[a, S_AIR_TIME] = 0.0
                st[a, S_VZ] = prm[P_JUMP_V]
                st[a, S_POSTURE] = ST_STAND
        else:
            new = want  # POSTURE_STAND/CROUCH/PRONE share values with ST_*
            if new == ST_PRONE and not body_fits(blocked, cs, st[a, S_X], st[a, S_Y], st[a, S_YAW], ST_PRONE):
                new = cur  # no room to lie down facing this way
            if new != cur:
                if t - st[a, S_LAST_POSTURE_T] < 1.0:
                    st[a, S_POSTURE_SPAM] = 1.0
                st[a, S_LAST_POSTURE_T] = t
                st[a, S_POSTURE] = new
    # lean only when upright and on the ground
    st[a, S_LEAN] = act[sp.H_LEAN] if (st[a, S_POSTURE] != ST_PRONE and st[a, S_AIRBORNE] == 0) else 0

    # special: ADS while chosen; reload when there is something to load
    special = act[sp.H_SPECIAL]
    reloading = st[a, S_RELOAD_LEFT] > 0
    if special == sp.SPECIAL_RELOAD and not reloading and _may_reload(st, a, prm):
        st[a, S_RELOAD_LEFT] = prm[P_RELOAD_S]
        reloading = True
    st[a, S_ADS] = 1.0 if (special == sp.SPECIAL_ADS and not reloading and st[a, S_AIRBORNE] == 0) else 0.0

    # movement: kinematic, the velocity is set by the decision
    move = act[sp.H_MOVE_TYPE]
    motion = act[sp.H_MOTION]
    firing = act[sp.H_FIRE] == 1
    posture = int(st[a, S_POSTURE])
    if move == sp.MOVE_SPRINT and (posture != ST_STAND or firing or st[a, S_ADS] > 0):
        move = sp.MOVE_RUN
    navigating = st[a, S_NAV_RUNNING] > 0
    if navigating and move == sp.MOVE_STILL:
        move = sp.MOVE_RUN  # a running path moves the agent; move_type only picks the pace
    st[a, S_SPRINTING] = 1.0 if move == sp.MOVE_SPRINT else 0.0
    if move == sp.MOVE_STILL or (motion == sp.MOTION_NONE and not navigating):
        speed = 0.0
    elif move == sp.MOVE_WALK:
        speed = prm[P_WALK]
    elif move == sp.MOVE_RUN:
        speed = prm[P_RUN]
    else:
        speed = prm[P_SPRINT]
    if posture == ST_CROUCH:
        speed *= prm[P_CROUCH_F]
    elif posture == ST_PRONE:
        speed *= prm[P_PRONE_F]
    if st[a, S_ADS] > 0:
        speed *= prm[P_ADS_F]
    st[a, S_NAV_SPEED] = speed
    # footsteps carry by pace and posture (sprint loudest, a crouched walk near silent)
    noise = 0.0
    if speed > 0.0:
        noise = prm[P_STEP_WALK] if move == sp.MOVE_WALK else (prm[P_STEP_RUN] if move == sp.MOVE_RUN
                                                                else prm[P_STEP_SPRINT])
        if posture == ST_CROUCH:
            noise *= prm[P_STEP_CROUCH_F]
        elif posture == ST_PRONE:
            noise *= prm[P_STEP_PRONE_F]
    st[a, S_NOISE_R] = noise
    if navigating:
        pass  # the sub-steps steer along the path
    elif speed > 0.0:
        ang = st[a, S_YAW] + MOTION_ANGLES[motion]
        st[a, S_VX] = speed * math.cos(ang)
        st[a, S_VY] = speed * math.sin(ang)
    else:
        st[a, S_VX] = 0.0
        st[a, S_VY] = 0.0
    st[a, S_SPREAD] = _spread(st, a, prm)
    return jitter


# Body parts the shooting rule aims at, first visible wins: the torso is the
# biggest and steadiest target, the head the most lethal, the legs the last resort.
AIM_PRIORITY = (PART_TORSO, PART_HEAD, PART_LEGS)


@njit(cache=True, inline="always")
def _may_reload(st, a, prm):
    """A reload may start: none runs, the magazine is down to the reload fraction and rounds are in reserve."""
    return (st[a, S_RELOAD_LEFT] <= 0 and st[a, S_MAG] <= prm[P_RELOAD_BELOW] * prm[P_MAG]
            and st[a, S_MAG] < prm[P_MAG] and st[a, S_RESERVE] >= 1)


@njit(cache=True)
def _angle_to_target(st, a, parts_b, ox, oy, oz, yaw, pitch):
    """Angle (radians) between a barrel along (yaw, pitch) from (ox, oy, oz) and the nearest centre of the
    target's body parts that a sees (its torso when it sees none): over a low wall the barrel must point
    at the head that shows, not at the torso behind the wall."""
    bx, by, bz = math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)
    any_seen = st[a, S_PART_VIS0] + st[a, S_PART_VIS1] + st[a, S_PART_VIS2] > 0
    best = math.pi
    for k in range(3):
        if any_seen and st[a, S_PART_VIS0 + k] == 0:
            continue
        if not any_seen and k != PART_TORSO:
            continue
        tx, ty = parts_b[k, 0] - ox, parts_b[k, 1] - oy
        tz = 0.5 * (parts_b[k, 2] + parts_b[k, 3]) - oz
        norm = math.sqrt(tx * tx + ty * ty + tz * tz)
        if norm < 1e-6:
            return 0.0
        c = (bx * tx + by * ty + bz * tz) / norm
        best = min(best, math.acos(min(max(c, -1.0), 1.0)))
    return best


@njit(cache=True)
def _barrel_on_target(st, a, prm, parts_b, ox, oy, oz):
    """The barrel (with recoil) points within the engage angle of a body part of the target that a sees:
    the rule places shots the policy aimed, it does not aim for it."""
    angle = _angle_to_target(st, a, parts_b, ox, oy, oz, st[a, S_YAW] + st[a, S_RECOIL_YAW],
                             st[a, S_PITCH] + st[a, S_RECOIL_PITCH])
    return angle <= prm[P_ENGAGE_ANGLE]


@njit(cache=True)
def _rule_aim(st, a, prm, parts_b, ox, oy, oz, t, u_radius, u_angle):
    """NSRL shooting rule: the direction of a shot at the most visible body part.

    The shot lands inside the confidence region, a cone of angular radius r
    (the paper's baseline angle arctan(40/1500), so its radius in metres grows
    with distance) round the part's centre. With ``confidence_follows_spread``
    the baseline is scaled by the rifle's current spread over its spread
    standing still, so stance, ADS, speed and jumping matter under the rule as
    they do for a raw shot. The offset is a 2-D Gaussian of
    sigma r/2 truncated at r. A shot within ``burst_gap_s`` of the previous one
    lands within r/3 of it (and still within r). The barrel settles on the aim
    point; recoil still kicks it but does not move the impact."""
    k = -1
    for part in AIM_PRIORITY:
        if st[a, S_PART_VIS0 + part] > 0:
            k = part
            break
    if k < 0:
        k = PART_TORSO
    px, py = parts_b[k, 0] - ox, parts_b[k, 1] - oy
    pz = 0.5 * (parts_b[k, 2] + parts_b[k, 3]) - oz
    aim_yaw = math.atan2(py, px)
    aim_pitch = math.atan2(pz, math.sqrt(px * px + py * py))
    r = math.radians(prm[P_CONF_ANGLE])
    if prm[P_CONF_SPREAD] > 0 and prm[P_SPREAD] > 0:
        r *= st[a, S_SPREAD] / prm[P_SPREAD]
    th = 2.0 * math.pi * u_angle
    if t - st[a, S_BURST_T] <= prm[P_BURST_GAP]:
        rho = (r / 3.0) * math.sqrt(u_radius)
        dy = st[a, S_BURST_DYAW] + rho * math.cos(th)
        dp = st[a, S_BURST_DPITCH] + rho * math.sin(th)
        norm = math.sqrt(dy * dy + dp * dp)
        if norm > r:  # back onto the region: never further from the previous shot
            dy, dp = dy * r / norm, dp * r / norm
    else:
        sigma = 0.5 * r
        # inverse CDF of the Rayleigh radius truncated at r
        rho = sigma * math.sqrt(-2.0 * math.log(1.0 - u_radius * (1.0 - math.exp(-0.5 * (r / sigma) ** 2))))
        dy, dp = rho * math.cos(th), rho * math.sin(th)
    st[a, S_BURST_T] = t
    st[a, S_BURST_DYAW], st[a, S_BURST_DPITCH] = dy, dp
    st[a, S_YAW], st[a, S_PITCH] = aim_yaw, aim_pitch
    return aim_yaw + dy / max(math.cos(aim_pitch), 1e-3), aim_pitch + dp


@njit(cache=True)
def _shoot(st, world, a, b, prm, top, cs, rand, ri, parts_b, shots, n_shot, pending_damage):
    """Fire one round from a at b. Returns the next random index."""
    ox, oy, oz = eye_position(st, a)
    t = world[W_TIME]
    if (prm[P_RULES] > 0 and st[a, S_NSRL] > 0 and st[a, S_VISIBLE] > 0
            and _barrel_on_target(st, a, prm, parts_b, ox, oy, oz)):
        yaw, pitch = _rule_aim(st, a, prm, parts_b, ox, oy, oz, t, rand[ri], rand[ri + 1])
    else:
        s = st[a, S_SPREAD] * math.pi / 180.0
        rr = s * math.sqrt(rand[ri])
        th = 2.0 * math.pi * rand[ri + 1]
        yaw = st[a, S_YAW] + st[a, S_RECOIL_YAW] + rr * math.cos(th)
        pitch = st[a, S_PITCH] + st[a, S_RECOIL_PITCH] + rr * math.sin(th)
    dx, dy, dz = math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)
    rng = prm[P_RANGE]
    f = segment_hit(top, cs, ox, oy, oz, ox + dx * rng, oy + dy * rng, oz + dz * rng)
    t_obstacle = f * rng if f <= 1.0 else rng
    t_body, part = ray_body(parts_b, ox, oy, oz, dx, dy, dz)
    damage = 0.0
    if part >= 0 and t_body < t_obstacle:
        t_hit = t_body
        damage = prm[P_DMG_HEAD] if part == PART_HEAD else (prm[P_DMG_TORSO] if part == PART_TORSO else prm[P_DMG_LEGS])
        pending_damage[b] += damage
        st[a, S_HITS_STEP] += 1
        st[a, S_HITS_TOTAL] += 1
    else:
        t_hit = t_obstacle
        part = -1
    k = n_shot[a]
    if k < MAX_SHOTS_PER_STEP:
        shots[a, k, 0], shots[a, k, 1], shots[a, k, 2] = ox, oy, oz
        shots[a, k, 3], shots[a, k, 4], shots[a, k, 5] = ox + dx * t_hit, oy + dy * t_hit, oz + dz * t_hit
        shots[a, k, 6] = part
        shots[a, k, 7] = damage
        n_shot[a] = k + 1
    # near miss or hit: the target knows where fire comes from
    bx, by, bz = parts_b[PART_TORSO, 0], parts_b[PART_TORSO, 1], 0.5 * (parts_b[PART_TORSO, 2] + parts_b[PART_TORSO, 3])
    along = min(max((bx - ox) * dx + (by - oy) * dy + (bz - oz) * dz, 0.0), t_hit)
    px, py, pz = ox + dx * along - bx, oy + dy * along - by, oz + dz * along - bz
    if part >= 0 or px * px + py * py + pz * pz < 9.0:
        st[b, S_INCOMING_DX] = st[a, S_X] - st[b, S_X]
        st[b, S_INCOMING_DY] = st[a, S_Y] - st[b, S_Y]
        st[b, S_INCOMING_T] = t
    # gunfire is heard, with an error growing with distance
    dist = math.sqrt((st[a, S_X] - st[b, S_X]) ** 2 + (st[a, S_Y] - st[b, S_Y]) ** 2)
    if dist <= prm[P_HEAR_R]:
        err = prm[P_HEAR_ERR] * dist * math.sqrt(rand[ri + 2])
        ang = 2.0 * math.pi * rand[ri + 3]
        st[b, S_HEARD_X] = st[a, S_X] + err * math.cos(ang)
        st[b, S_HEARD_Y] = st[a, S_Y] + err * math.sin(ang)
        st[b, S_HEARD_Z] = st[a, S_Z]
        st[b, S_HEARD_T] = t
        st[b, S_HEARD_NOW] = 1.0
        st[b, S_HEARD_COUNT] += 1.0
    # recoil kicks the barrel; it recovers in the sub-steps
    st[a, S_RECOIL_PITCH] += prm[P_RECOIL_P] * math.pi / 180.0
    st[a, S_RECOIL_YAW] += (2.0 * rand[ri + 4] - 1.0) * prm[P_RECOIL_Y] * math.pi / 180.0
    st[a, S_MAG] -= 1
    st[a, S_SHOTS_STEP] += 1
    st[a, S_SHOTS_TOTAL] += 1
    st[a, S_LAST_SHOT_T] = t
    st[a, S_FIRED_STEP] = 1.0
    if st[a, S_VISIBLE] == 0:  # a fires without seeing b
        st[a, S_BLIND_SHOTS_STEP] += 1
    return ri + RAND_PER_SHOT


NAV_CORNER_REACH = 0.3  # metres
NAV_STALL_STEPS = 10  # a path that made no progress for this many decisions ends


@njit(cache=True)
def _steer_along_path(st, a, path, dt):
    """Velocity toward the path's next corner; corners reached are passed, the
    last one ends the path."""
    speed = st[a, S_NAV_SPEED]
    while True:
        i = int(st[a, S_NAV_I])
        if i >= int(st[a, S_NAV_N]):
            st[a, S_NAV_RUNNING] = 0.0
            st[a, S_VX] = st[a, S_VY] = 0.0
            return
        dx, dy = path[i, 0] - st[a, S_X], path[i, 1] - st[a, S_Y]
        d = math.sqrt(dx * dx + dy * dy)
        # a corner counts as reached within a collision cell's reach: the grid may keep the agent off it
        if d > (0.05 if i == int(st[a, S_NAV_N]) - 1 else NAV_CORNER_REACH):
            break
        st[a, S_NAV_I] = i + 1
    # arrive exactly rather than overshoot the corner
    v = min(speed, d / dt)
    st[a, S_VX] = v * dx / d
    st[a, S_VY] = v * dy / d


BODY_SEPARATION = 1.0  # metres between the two agents' centres that a move may not close below


@njit(cache=True, inline="always")
def _into_other_body(st, a, nx, ny):
    """Moving a to (nx, ny) would bring it closer to the other agent than BODY_SEPARATION, and closer than
    it is now (so two agents placed closer than that can still move apart)."""
    b = 1 - a
    if st[b, S_ALIVE] == 0:
        return False
    d_new = (nx - st[b, S_X]) ** 2 + (ny - st[b, S_Y]) ** 2
    d_now = (st[a, S_X] - st[b, S_X]) ** 2 + (st[a, S_Y] - st[b, S_Y]) ** 2
    return d_new < BODY_SEPARATION ** 2 and d_new < d_now


@njit(cache=True)
def _footsteps(st, world, a, b, prm, rand, ri):
    """b hears a's footsteps when a moved this step and b is within how far they carry; the heard
    position is off like gunfire's, by up to hearing_error of the distance."""
    moved = st[a, S_DISP_F] * st[a, S_DISP_F] + st[a, S_DISP_L] * st[a, S_DISP_L] > 1e-4
    if not moved or st[a, S_NOISE_R] <= 0.0 or st[b, S_ALIVE] == 0:
        return
    dist = math.sqrt((st[a, S_X] - st[b, S_X]) ** 2 + (st[a, S_Y] - st[b, S_Y]) ** 2)
    if dist > st[a, S_NOISE_R]:
        return
    err = prm[P_HEAR_ERR] * dist * math.sqrt(rand[ri])
    ang = 2.0 * math.pi * rand[ri + 1]
    st[b, S_HEARD_X] = st[a, S_X] + err * math.cos(ang)
    st[b, S_HEARD_Y] = st[a, S_Y] + err * math.sin(ang)
    st[b, S_HEARD_Z] = st[a, S_Z]
    st[b, S_HEARD_T] = world[W_TIME]


@njit(cache=True)
def step_kernel(st, world, actions, prm, top, ground, blocked, cs, rand, shots, n_shot, jitter_out, nav_path):
    """Advance the match by one decision. Returns True if someone died."""
    for a in range(NUM_AGENTS):
        for c in (S_DMG_TAKEN_STEP, S_DMG_DEALT_STEP, S_SHOTS_STEP, S_HITS_STEP, S_BLIND_SHOTS_STEP,
                  S_HEARD_NOW, S_BLOCKED, S_FIRED_STEP):
            st[a, c] = 0.0
        n_shot[a] = 0
    for a in range(NUM_AGENTS):
        jitter_out[a] = _decide(st, world, a, actions[a], prm, blocked, cs)

    n_sub = int(prm[P_SUBSTEPS])
    dt = prm[P_DT] / n_sub
    start_x = np.empty(NUM_AGENTS)
    start_y = np.empty(NUM_AGENTS)
    for a in range(NUM_AGENTS):
        start_x[a], start_y[a] = st[a, S_X], st[a, S_Y]
    parts = np.empty((NUM_AGENTS, 3, 5))
    pending = np.zeros(NUM_AGENTS)
    recovery = math.exp(-prm[P_RECOIL_RECOVERY] * dt)
    ri = 0
    died = False
    for _ in range(n_sub):
        world[W_TIME] += dt
        for a in range(NUM_AGENTS):
            if st[a, S_NAV_RUNNING] > 0:
                _steer_along_path(st, a, nav_path[a], dt)
            # horizontal move with sliding along whatever blocks it
            x, y = st[a, S_X], st[a, S_Y]
            nx, ny = x + st[a, S_VX] * dt, y + st[a, S_VY] * dt
            if _into_other_body(st, a, nx, ny):
                nx, ny = x, y  # bodies keep apart: the step that would overlap the other's is not taken
                st[a, S_BLOCKED] = 1.0
            if nx != x or ny != y:
                yaw, posture = st[a, S_YAW], int(st[a, S_POSTURE])
                if body_fits(blocked, cs, nx, ny, yaw, posture):
                    st[a, S_X], st[a, S_Y] = nx, ny
                elif body_fits(blocked, cs, nx, y, yaw, posture):
                    st[a, S_X] = nx
                    st[a, S_BLOCKED] = 1.0
                elif body_fits(blocked, cs, x, ny, yaw, posture):
                    st[a, S_Y] = ny
                    st[a, S_BLOCKED] = 1.0
                else:
                    st[a, S_BLOCKED] = 1.0
            g = ground_at(ground, cs, st[a, S_X], st[a, S_Y])
            if st[a, S_AIRBORNE] > 0:
                st[a, S_AIR_TIME] += dt
                st[a, S_Z] += st[a, S_VZ] * dt
                st[a, S_VZ] -= prm[P_GRAVITY] * dt
                if st[a, S_Z] <= g:
                    st[a, S_Z] = g
                    st[a, S_VZ] = 0.0
                    st[a, S_AIRBORNE] = 0.0
                    st[a, S_AIR_TIME] = 0.0
            else:
                st[a, S_Z] = g
            st[a, S_RECOIL_PITCH] *= recovery
            st[a, S_RECOIL_YAW] *= recovery
            if st[a, S_RELOAD_LEFT] > 0:
                st[a, S_RELOAD_LEFT] -= dt
                if st[a, S_RELOAD_LEFT] <= 0:
                    st[a, S_RELOAD_LEFT] = 0.0
                    take = min(prm[P_MAG] - st[a, S_MAG], st[a, S_RESERVE])
                    st[a, S_MAG] += take
                    st[a, S_RESERVE] -= take
        for a in range(NUM_AGENTS):
            body_parts(st, a, parts[a])
        # both sides fire in the same sub-step, damage lands after: no side shoots first
        for a in range(NUM_AGENTS):
            b = 1 - a
            cool = st[a, S_FIRE_COOLDOWN] - dt
            if actions[a, sp.H_FIRE] == 1 and st[a, S_MAG] >= 1 and st[a, S_RELOAD_LEFT] <= 0:
                if cool <= 0.0:
                    ri = _shoot(st, world, a, b, prm, top, cs, rand, ri % (NUM_RAND_SHOTS - RAND_PER_SHOT), parts[b],
                                shots, n_shot, pending)
                    cool += prm[P_ROUND_PERIOD]
                    if st[a, S_MAG] < 1 and st[a, S_RESERVE] >= 1:
                        st[a, S_RELOAD_LEFT] = prm[P_RELOAD_S]  # an empty magazine reloads by itself
            else:
                cool = max(cool, 0.0)
            st[a, S_FIRE_COOLDOWN] = cool
        for b in range(NUM_AGENTS):
            if pending[b] > 0:
                dmg = min(pending[b], st[b, S_HEALTH])
                st[b, S_HEALTH] -= pending[b]
                st[b, S_DMG_TAKEN_STEP] += dmg
                st[b, S_DMG_TAKEN_TOTAL] += dmg
                st[1 - b, S_DMG_DEALT_STEP] += dmg
                st[1 - b, S_DMG_DEALT_TOTAL] += dmg
                st[b, S_LAST_HIT_TAKEN_T] = world[W_TIME]
                pending[b] = 0.0
                if st[b, S_HEALTH] <= 0:
                    st[b, S_HEALTH] = 0.0
                    st[b, S_ALIVE] = 0.0
                    died = True
        if died:
            break
    for a in range(NUM_AGENTS):
        f, l = _local(st[a, S_YAW], st[a, S_X] - start_x[a], st[a, S_Y] - start_y[a])
        st[a, S_DISP_F], st[a, S_DISP_L] = f, l
        st[a, S_HEARD_COUNT] *= math.exp(-prm[P_DT] / 3.0)
    for a in range(NUM_AGENTS):
        _footsteps(st, world, a, 1 - a, prm, rand, RAND_FOOTSTEPS + 2 * a)
    world[W_STEP] += 1
    return died


# ===========================================================================
# Perception and observations
# ===========================================================================


@njit(cache=True)
def perceive_kernel(st, world, prm, top, cs, track):
    """Who sees whom, and what each side remembers of the other."""
    t = world[W_TIME]
    parts = np.empty((3, 5))
    half_fov = 0.5 * prm[P_FOV]
    for a in range(NUM_AGENTS):
        b = 1 - a
        ex, ey, ez = eye_position(st, a)
        body_parts(st, b, parts)
        dx, dy = st[b, S_X] - st[a, S_X], st[b, S_Y] - st[a, S_Y]
        dist = math.sqrt(dx * dx + dy * dy)
        in_fov = abs(_wrap(math.atan2(dy, dx) - st[a, S_YAW])) <= half_fov or dist < 1.0
        vis = False
        for k in range(3):
            seen = False
            if in_fov and dist <= prm[P_VIEW_RANGE] and st[b, S_ALIVE] > 0:
                seen = part_in_sight(top, cs, ex, ey, ez, parts, k)
            st[a, S_PART_VIS0 + k] = 1.0 if seen else 0.0
            vis = vis or seen
        st[a, S_VISIBLE] = 1.0 if vis else 0.0
        if vis:
            st[a, S_SEEN_EVER] = 1.0
            st[a, S_SEEN_X], st[a, S_SEEN_Y], st[a, S_SEEN_Z] = st[b, S_X], st[b, S_Y], st[b, S_Z]
            st[a, S_SEEN_T] = t
            if t - st[a, S_TRACK_T] >= 1.0 - 1e-6:
                for i in range(TRACK_LEN - 1, 0, -1):
                    track[a, i, 0], track[a, i, 1], track[a, i, 2] = track[a, i - 1, 0], track[a, i - 1, 1], track[a, i - 1, 2]
                track[a, 0, 0], track[a, 0, 1], track[a, 0, 2] = st[b, S_X], st[b, S_Y], t
                st[a, S_TRACK_T] = t
    if world[W_FIGHT_START] < 0 and (st[0, S_VISIBLE] > 0 or st[1, S_VISIBLE] > 0):
        world[W_FIGHT_START] = t


@njit(cache=True)
def _put_local(out, at, yaw, dx, dy, dz, scale):
    f, l = _local(yaw, dx, dy)
    out[at] = f / scale
    out[at + 1] = l / scale
    out[at + 2] = dz / scale


@njit(cache=True)
def _put_bearing(out, at, yaw, dx, dy):
    ang = _wrap(math.atan2(dy, dx) - yaw)
    out[at] = math.sin(ang)
    out[at + 1] = math.cos(ang)


@njit(cache=True)
def _age(t, since, scale):
    return 1.0 if since <= NEVER / 2 else min((t - since) / scale, 1.0)


@njit(cache=True)
def _observe_basic(st, world, prm, ground, cs, prev_action, regions, a, B, max_steps, nav_path):
    """Own state: the basic vector."""
    t = world[W_TIME]
    w, h = prm[P_MAP_W], prm[P_MAP_H]
    x, y, z = st[a, S_X], st[a, S_Y], st[a, S_Z]
    yaw, pitch = st[a, S_YAW], st[a, S_PITCH]
    posture = int(st[a, S_POSTURE])
    ex, ey, ez = eye_position(st, a)
    region = int(world[W_REGION])
    rx0, ry0, rx1, ry1 = regions[region, 0], regions[region, 1], regions[region, 2], regions[region, 3]
    sprint = prm[P_SPRINT]
    maxh = prm[P_MAX_HEALTH]
    combat = st[0, S_VISIBLE] > 0 or st[1, S_VISIBLE] > 0
    B[B_POSITION] = 2.0 * x / w - 1.0
    B[B_POSITION + 1] = 2.0 * y / h - 1.0
    B[B_POSITION + 2] = z / 50.0
    B[B_VIEW], B[B_VIEW + 1], B[B_VIEW + 2] = math.sin(yaw), math.cos(yaw), pitch / prm[P_PITCH_LIMIT]
    B[B_VEL_W], B[B_VEL_W + 1], B[B_VEL_W + 2] = st[a, S_VX] / sprint, st[a, S_VY] / sprint, st[a, S_VZ] / sprint
    vf, vl = _local(yaw, st[a, S_VX], st[a, S_VY])
    B[B_VEL_L], B[B_VEL_L + 1] = vf / sprint, vl / sprint
    B[B_HEALTH] = st[a, S_HEALTH] / maxh
    B[B_AMMO] = st[a, S_MAG] / prm[P_MAG]
    B[B_AMMO + 1] = st[a, S_RESERVE] / max(prm[P_RESERVE], 1.0)
    B[B_AMMO + 2] = 1.0 if st[a, S_RELOAD_LEFT] > 0 else 0.0
    B[B_AMMO + 3] = 1.0 - st[a, S_RELOAD_LEFT] / prm[P_RELOAD_S] if st[a, S_RELOAD_LEFT] > 0 else 0.0
    B[B_POSTURE + (3 if st[a, S_AIRBORNE] > 0 else posture)] = 1.0
    B[B_LEAN + int(st[a, S_LEAN])] = 1.0
    B[B_ADS] = st[a, S_ADS]
    B[B_SPRINT] = st[a, S_SPRINTING]
    B[B_RECOIL] = math.degrees(st[a, S_RECOIL_YAW]) / 10.0
    B[B_RECOIL + 1] = math.degrees(st[a, S_RECOIL_PITCH]) / 10.0
    B[B_SPREAD] = st[a, S_SPREAD] / 10.0
    if st[a, S_NAV_RUNNING] > 0:
        B[B_NAVMESH] = 1.0
        B[B_NAVMESH + 1] = max(1.0 - (t - st[a, S_NAV_T0]) / prm[P_NAV_LIMIT], 0.0)
        i, n = int(st[a, S_NAV_I]), int(st[a, S_NAV_N])
        if i < n:
            dx, dy = nav_path[i, 0] - x, nav_path[i, 1] - y
            B[B_NAVMESH + 2] = math.sqrt(dx * dx + dy * dy) / 50.0
            _put_bearing(B, B_NAVMESH + 3, yaw, dx, dy)
            left = math.sqrt(dx * dx + dy * dy)
            for j in range(i + 1, n):
                left += math.sqrt((nav_path[j, 0] - nav_path[j - 1, 0]) ** 2 + (nav_path[j, 1] - nav_path[j - 1, 1]) ** 2)
            B[B_NAVMESH + 5] = left / 500.0
    B[B_TIME_LEFT] = 1.0 - world[W_STEP] / max_steps
    B[B_REGION + region] = 1.0
    B[B_REGION_POS] = 2.0 * (x - rx0) / (rx1 - rx0) - 1.0
    B[B_REGION_POS + 1] = 2.0 * (y - ry0) / (ry1 - ry0) - 1.0
    B[B_BOUNDS], B[B_BOUNDS + 1] = min(x / 50.0, 1.0), min((w - x) / 50.0, 1.0)
    B[B_BOUNDS + 2], B[B_BOUNDS + 3] = min(y / 50.0, 1.0), min((h - y) / 50.0, 1.0)
    for hd in range(sp.NUM_HEADS):
        B[B_PREV_ACTION + H_OFFSETS[hd] + prev_action[a, hd]] = 1.0
    g_e = ground_at(ground, cs, x + 0.5, y)
    g_w = ground_at(ground, cs, x - 0.5, y)
    g_n = ground_at(ground, cs, x, y + 0.5)
    g_s = ground_at(ground, cs, x, y - 0.5)
    B[B_SLOPE], B[B_SLOPE + 1] = g_e - g_w, g_n - g_s
    B[B_STATS] = st[a, S_SHOTS_TOTAL] / 100.0
    B[B_STATS + 1] = st[a, S_HITS_TOTAL] / 20.0
    B[B_STATS + 2] = st[a, S_DMG_TAKEN_TOTAL] / maxh
    B[B_IN_COMBAT] = 1.0 if combat else 0.0
    under_fire = t - st[a, S_INCOMING_T] <= 1.0
    B[B_UNDER_FIRE] = 1.0 if under_fire else 0.0
    B[B_SINCE_HIT] = _age(t, st[a, S_LAST_HIT_TAKEN_T], 10.0)
    B[B_SINCE_SHOT] = _age(t, st[a, S_LAST_SHOT_T], 10.0)
    B[B_AIR] = st[a, S_AIR_TIME] / prm[P_AIR_TIME]
    B[B_EYE] = (ez - z) / 2.0
    B[B_BLOCKED] = st[a, S_BLOCKED]
    B[B_DISP], B[B_DISP + 1] = st[a, S_DISP_F], st[a, S_DISP_L]
    B[B_DMG_TAKEN] = st[a, S_DMG_TAKEN_STEP] / maxh
    B[B_DMG_DEALT] = st[a, S_DMG_DEALT_STEP] / maxh
    B[B_SHOTS] = st[a, S_SHOTS_STEP] / 3.0



@njit(cache=True)
def _observe_opponent(st, world, prm, top, ground, cs, track, regions, a, O, parts):
    """What agent a knows of the other; returns the last known position (known, x, y, z)."""
    t = world[W_TIME]
    w, h = prm[P_MAP_W], prm[P_MAP_H]
    b = 1 - a
    x, y, z = st[a, S_X], st[a, S_Y], st[a, S_Z]
    yaw, pitch = st[a, S_YAW], st[a, S_PITCH]
    ex, ey, ez = eye_position(st, a)
    region = int(world[W_REGION])
    rx0, ry0, rx1, ry1 = regions[region, 0], regions[region, 1], regions[region, 2], regions[region, 3]
    sprint = prm[P_SPRINT]
    maxh = prm[P_MAX_HEALTH]
    visible = st[a, S_VISIBLE] > 0
    O[O_VISIBLE] = st[a, S_VISIBLE]
    bdx, bdy, bdz = st[b, S_X] - x, st[b, S_Y] - y, st[b, S_Z] - z
    dist = math.sqrt(bdx * bdx + bdy * bdy)
    crosshair = 0.0
    if visible:
        bdx_e, bdy_e = st[b, S_X] - ex, st[b, S_Y] - ey
        for k in range(3):
            O[O_PART_VIS + k] = st[a, S_PART_VIS0 + k]
            px, py = parts[k, 0] - ex, parts[k, 1] - ey
            pz = 0.5 * (parts[k, 2] + parts[k, 3]) - ez
            ph = math.sqrt(px * px + py * py)
            O[O_AIM_ERR + 2 * k] = math.degrees(_wrap(math.atan2(py, px) - yaw)) / 10.0
            O[O_AIM_ERR + 2 * k + 1] = math.degrees(math.atan2(pz, ph) - pitch) / 10.0
            O[O_PART_DIST + k] = math.sqrt(ph * ph + pz * pz) / 300.0
        _put_local(O, O_REL_L, yaw, bdx, bdy, bdz, 100.0)
        O[O_REL_W], O[O_REL_W + 1] = bdx / 100.0, bdy / 100.0
        O[O_DIST] = dist / 300.0
        _put_bearing(O, O_BEARING, yaw, bdx_e, bdy_e)
        O[O_ELEV] = math.degrees(math.atan2(bdz, max(dist, 1e-6))) / 90.0
        _put_local(O, O_VEL, yaw, st[b, S_VX], st[b, S_VY], st[b, S_VZ], sprint)
        speed_b = math.sqrt(st[b, S_VX] ** 2 + st[b, S_VY] ** 2)
        O[O_SPEED] = speed_b / sprint
        O[O_POSTURE + (3 if st[b, S_AIRBORNE] > 0 else int(st[b, S_POSTURE]))] = 1.0
        O[O_LEAN + int(st[b, S_LEAN])] = 1.0
        O[O_ADS] = st[b, S_ADS]
        O[O_RELOADING] = 1.0 if st[b, S_RELOAD_LEFT] > 0 else 0.0
        ang = _wrap(math.atan2(-bdy, -bdx) - st[b, S_YAW])
        O[O_FACING], O[O_FACING + 1] = math.sin(ang), math.cos(ang)
        O[O_AIMING] = max(math.cos(ang), 0.0) ** 8
        prev_d = st[a, S_DIST_PREV]
        if prev_d > 0:
            O[O_DIST_CHANGE] = (dist - prev_d) / 5.0
        O[O_MOVING] = 1.0 if speed_b > 0.5 else 0.0
        # the barrel as it points now, recoil and all, in every component (a shot leaves along it)
        bp, by_ = pitch + st[a, S_RECOIL_PITCH], yaw + st[a, S_RECOIL_YAW]
        cdx, cdy, cdz = math.cos(bp) * math.cos(by_), math.cos(bp) * math.sin(by_), math.sin(bp)
        tb, kb = ray_body(parts, ex, ey, ez, cdx, cdy, cdz)
        if kb >= 0 and st[a, S_PART_VIS0 + kb] > 0:
            crosshair = 1.0
    O[O_CROSSHAIR] = crosshair
    O[O_FIRING] = 1.0 if (st[b, S_FIRED_STEP] > 0 and (visible or st[a, S_HEARD_NOW] > 0)) else 0.0
    O[O_HEALTH_EST] = (maxh - st[b, S_DMG_TAKEN_TOTAL]) / maxh
    O[O_SEEN_EVER] = st[a, S_SEEN_EVER]
    known_t = NEVER
    kx, ky, kz = x, y, z
    if st[a, S_SEEN_EVER] > 0:
        sdx, sdy, sdz = st[a, S_SEEN_X] - x, st[a, S_SEEN_Y] - y, st[a, S_SEEN_Z] - z
        _put_local(O, O_SEEN_L, yaw, sdx, sdy, sdz, 100.0)
        O[O_SEEN_W] = 2.0 * st[a, S_SEEN_X] / w - 1.0
        O[O_SEEN_W + 1] = 2.0 * st[a, S_SEEN_Y] / h - 1.0
        O[O_SEEN_DIST] = math.sqrt(sdx * sdx + sdy * sdy) / 300.0
        _put_bearing(O, O_SEEN_BEAR, yaw, sdx, sdy)
        known_t, kx, ky, kz = st[a, S_SEEN_T], st[a, S_SEEN_X], st[a, S_SEEN_Y], st[a, S_SEEN_Z]
    O[O_SEEN_AGE] = _age(t, st[a, S_SEEN_T], 30.0)
    O[O_HEARD_NOW] = st[a, S_HEARD_NOW]
    if st[a, S_HEARD_T] > NEVER / 2:
        hdx, hdy, hdz = st[a, S_HEARD_X] - x, st[a, S_HEARD_Y] - y, st[a, S_HEARD_Z] - z
        _put_local(O, O_HEARD_L, yaw, hdx, hdy, hdz, 100.0)
        O[O_HEARD_W] = 2.0 * st[a, S_HEARD_X] / w - 1.0
        O[O_HEARD_W + 1] = 2.0 * st[a, S_HEARD_Y] / h - 1.0
        O[O_HEARD_DIST] = math.sqrt(hdx * hdx + hdy * hdy) / 300.0
        _put_bearing(O, O_HEARD_BEAR, yaw, hdx, hdy)
        if st[a, S_HEARD_T] > known_t:
            known_t, kx, ky, kz = st[a, S_HEARD_T], st[a, S_HEARD_X], st[a, S_HEARD_Y], st[a, S_HEARD_Z]
    O[O_HEARD_AGE] = _age(t, st[a, S_HEARD_T], 30.0)
    if st[a, S_INCOMING_T] > NEVER / 2:
        _put_bearing(O, O_INC_BEAR, yaw, st[a, S_INCOMING_DX], st[a, S_INCOMING_DY])
    O[O_INC_AGE] = _age(t, st[a, S_INCOMING_T], 10.0)
    known = known_t > NEVER / 2
    if known:
        _put_local(O, O_KNOWN_L, yaw, kx - x, ky - y, kz - z, 100.0)
        tz = ground_at(ground, cs, kx, ky) + EYE_HEIGHT[ST_STAND]
        O[O_KNOWN_LOS] = 1.0 if line_of_sight(top, cs, ex, ey, ez, kx, ky, tz) else 0.0
        if rx0 <= kx <= rx1 and ry0 <= ky <= ry1:
            O[O_SAME_REGION] = 1.0
    O[O_KNOWN_AGE] = _age(t, known_t, 30.0)
    if known and abs(_wrap(math.atan2(ky - y, kx - x) - yaw)) <= 0.5 * prm[P_FOV]:
        O[O_IN_FOV] = 1.0
    for i in range(TRACK_LEN):
        if track[a, i, 2] > NEVER / 2:
            f, l = _local(yaw, track[a, i, 0] - x, track[a, i, 1] - y)
            O[O_TRACK + 3 * i] = f / 100.0
            O[O_TRACK + 3 * i + 1] = l / 100.0
            O[O_TRACK + 3 * i + 2] = min((t - track[a, i, 2]) / 30.0, 1.0)
        else:
            O[O_TRACK + 3 * i + 2] = 1.0
    if world[W_FIGHT_START] >= 0:
        O[O_COMBAT_T] = (t - world[W_FIGHT_START]) / 60.0
    O[O_HEARD_COUNT] = st[a, S_HEARD_COUNT] / 10.0

    return known_t > NEVER / 2, kx, ky, kz


@njit(cache=True)
def _render_depth(st, prm, tops, levels, cs, a, parts, D, tan_rows, inv_cos, column_dirs):
    """The first-person depth image, normalised."""
    b = 1 - a
    yaw, pitch = st[a, S_YAW], st[a, S_PITCH]
    ex, ey, ez = eye_position(st, a)
    vfov = prm[P_VFOV]
    # one walk per column resolves all its rows
    for r in range(DEPTH_H):
        ang = pitch + 0.5 * vfov - (r + 0.5) * vfov / DEPTH_H
        tan_rows[r] = math.tan(ang)
        inv_cos[r] = 1.0 / math.cos(ang)
    opp_top = parts[PART_HEAD, 3] if st[b, S_ALIVE] > 0 else -1.0e6
    tcx, tcy = parts[PART_TORSO, 0], parts[PART_TORSO, 1]
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    for c in range(DEPTH_W):
        # column directions are fixed in the view frame: rotate them instead of calling trig per column
        lx, ly = column_dirs[c, 0], column_dirs[c, 1]
        dx, dy = lx * cyaw - ly * syaw, lx * syaw + ly * cyaw
        od = ray_disc(ex, ey, dx, dy, tcx, tcy, 0.3)
        depth_column(tops, levels, cs, ex, ey, dx, dy, ez, tan_rows, inv_cos, prm[P_DEPTH_RANGE], prm[P_MAX_TOP],
                     od, opp_top, D, c)
    dr = prm[P_DEPTH_RANGE]
    for r in range(DEPTH_H):
        for c in range(DEPTH_W):
            D[r, c] = min(D[r, c] / dr, 1.0)



@njit(cache=True)
def _cast_lidar(st, prm, tops, levels, kind, ground, cs, a, parts, L, ldist, lkind, lheight):
    """The lidar ring; keeps each ray's distance, kind and obstacle height for the env vector."""
    b = 1 - a
    x, y, z = st[a, S_X], st[a, S_Y], st[a, S_Z]
    yaw = st[a, S_YAW]
    tcx, tcy = parts[PART_TORSO, 0], parts[PART_TORSO, 1]
    lz = z + STEP_LIFT_LIDAR
    lr = prm[P_LIDAR_RANGE]
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    for i in range(sp.LIDAR_RAYS):
        dx = LIDAR_DIRS[i, 0] * cyaw - LIDAR_DIRS[i, 1] * syaw
        dy = LIDAR_DIRS[i, 0] * syaw + LIDAR_DIRS[i, 1] * cyaw
        od = -1.0
        if st[b, S_ALIVE] > 0 and parts[PART_HEAD, 3] > lz and parts[PART_LEGS, 2] < lz:
            od = ray_disc(x, y, dx, dy, tcx, tcy, 0.3)
        d, kd, ht = lidar_ray(tops, levels, kind, cs, x, y, dx, dy, lz, lr, od)
        ldist[i], lkind[i] = d, kd
        lheight[i] = ht - ground_at(ground, cs, x + dx * d, y + dy * d) if kd > 0 else 0.0
        L[i, 0] = min(d / lr, 1.0)
        L[i, 1] = 1.0 if kd == -1 else (kd / LIDAR_KIND_SCALE if kd > 0 else 0.0)
        L[i, 2] = _clip(lheight[i] / 10.0, 0.0, 1.0)


@njit(cache=True)
def _observe_env(st, world, prm, top, ground, blocked, obst_h2, ground2, cs, regions, a, E, ldist, lkind, lheight, known, kx, ky, kz):
    """Surroundings: local grids, cover, bounds, terrain."""
    w, h = prm[P_MAP_W], prm[P_MAP_H]
    x, y, z = st[a, S_X], st[a, S_Y], st[a, S_Z]
    yaw = st[a, S_YAW]
    region = int(world[W_REGION])
    rx0, ry0, rx1, ry1 = regions[region, 0], regions[region, 1], regions[region, 2], regions[region, 3]
    lr = prm[P_LIDAR_RANGE]
    kind_count = np.zeros(NUM_KINDS)
    n_open = 0
    best_d, best_i = math.inf, -1
    for i in range(sp.LIDAR_RAYS):
        if lkind[i] > 0:
            kind_count[lkind[i] - 1] += 1
            if ldist[i] < best_d:
                best_d, best_i = ldist[i], i
        elif lkind[i] == -2:
            n_open += 1
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    cs2 = cs * 4.0
    n2y, n2x = obst_h2.shape
    half = LOCAL_GRID // 2
    sum_g, sum_g2, occupied, tallest = 0.0, 0.0, 0, 0.0
    for i in range(LOCAL_GRID):
        for j in range(LOCAL_GRID):
            fwd = (half - i) * LOCAL_CELL
            left = (half - j) * LOCAL_CELL
            wx = x + fwd * cyaw - left * syaw
            wy = y + fwd * syaw + left * cyaw
            gx, gy = int(math.floor(wx / cs2)), int(math.floor(wy / cs2))
            idx = i * LOCAL_GRID + j
            if 0 <= gx < n2x and 0 <= gy < n2y:
                oh = obst_h2[gy, gx]
                gh = ground2[gy, gx] - z
            else:
                oh = 10.0  # beyond the edge reads as a wall
                gh = 0.0
            E[E_OBST_H + idx] = oh / 10.0
            E[E_GROUND_H + idx] = gh / 5.0
            sum_g += gh
            sum_g2 += gh * gh
            if oh > 0.3:
                occupied += 1
            tallest = max(tallest, oh)
    n_local = LOCAL_GRID * LOCAL_GRID
    mean_g = sum_g / n_local
    E[E_TERRAIN] = mean_g / 5.0
    E[E_TERRAIN + 1] = math.sqrt(max(sum_g2 / n_local - mean_g * mean_g, 0.0)) / 5.0
    E[E_TALLEST] = tallest / 10.0
    E[E_OCC] = occupied / n_local
    per_sector = sp.LIDAR_RAYS // sp.COVER_SECTORS
    for s in range(sp.COVER_SECTORS):
        sd, sh = lr, 0.0
        for i in range(s * per_sector, (s + 1) * per_sector):
            if lkind[i] > 0 and ldist[i] < sd:
                sd, sh = ldist[i], lheight[i]
        E[E_SECTORS + 2 * s] = sd / 50.0
        E[E_SECTORS + 2 * s + 1] = sh / 5.0
    if best_i >= 0:
        la = LIDAR_ANGLES[best_i]
        E[E_NEAREST] = best_d * math.cos(la) / 50.0
        E[E_NEAREST + 1] = best_d * math.sin(la) / 50.0
        E[E_NEAREST + 2] = best_d / 50.0
        E[E_NEAREST + 3] = lheight[best_i] / 5.0
        E[E_NEAREST_KIND + lkind[best_i] - 1] = 1.0
        E[E_CLEAR] = best_d / 10.0
    else:
        E[E_CLEAR] = 1.0
    E[E_IN_OPEN] = 1.0 if best_d > 10.0 else 0.0
    # cover from the threat: just behind the nearest obstacle of each sector, hidden from the
    # last known position when the line from there to the threat is blocked within 10 m
    st[a, S_COVER_FOUND] = 0.0
    if known:
        best_c = math.inf
        tz = kz + EYE_HEIGHT[ST_STAND]
        for s in range(sp.COVER_SECTORS):
            sd, si = lr, -1
            for i in range(s * per_sector, (s + 1) * per_sector):
                if lkind[i] > 0 and ldist[i] < sd:
                    sd, si = ldist[i], i
            if si < 0 or sd > 30.0:
                continue
            ang = yaw + LIDAR_ANGLES[si]
            hx, hy = x + math.cos(ang) * sd, y + math.sin(ang) * sd
            ux, uy = kx - hx, ky - hy
            un = math.sqrt(ux * ux + uy * uy)
            if un < 1e-6:
                continue
            ux, uy = ux / un, uy / un
            cx, cy = hx - ux * 1.0, hy - uy * 1.0
            if _blocked_at(blocked, cs, cx, cy):
                continue
            cz = ground_at(ground, cs, cx, cy) + EYE_HEIGHT[ST_CROUCH]
            reach = min(10.0, un + 1.0)
            tzz = cz + (tz - cz) * reach / (un + 1.0)
            # hidden means every surface point hidden (part_point): the crouched body's silhouette edges too,
            # a torso's radius to either side of the line to the threat
            exposed = False
            for side in (0.0, -PARTS[ST_CROUCH, PART_TORSO, 2], PARTS[ST_CROUCH, PART_TORSO, 2]):
                sx, sy = cx - uy * side, cy + ux * side
                if line_of_sight(top, cs, sx, sy, cz, sx + ux * reach, sy + uy * reach, tzz):
                    exposed = True
                    break
            if exposed:
                continue
            cd = math.sqrt((cx - x) ** 2 + (cy - y) ** 2)
            if cd < best_c:
                best_c = cd
                f, l = _local(yaw, cx - x, cy - y)
                E[E_COVER], E[E_COVER + 1], E[E_COVER + 2], E[E_COVER + 3] = f / 50.0, l / 50.0, cd / 50.0, 1.0
                st[a, S_COVER_X], st[a, S_COVER_Y], st[a, S_COVER_FOUND] = cx, cy, 1.0
    E[E_BOUNDS_L] = min(_edge_distance(x, y, cyaw, syaw, w, h) / 100.0, 1.0)
    E[E_BOUNDS_L + 1] = min(_edge_distance(x, y, -syaw, cyaw, w, h) / 100.0, 1.0)
    E[E_BOUNDS_L + 2] = min(_edge_distance(x, y, -cyaw, -syaw, w, h) / 100.0, 1.0)
    E[E_BOUNDS_L + 3] = min(_edge_distance(x, y, syaw, -cyaw, w, h) / 100.0, 1.0)
    _put_bearing(E, E_CENTRE, yaw, 0.5 * w - x, 0.5 * h - y)
    E[E_REGION_B] = min(abs(x - rx0) / 100.0, 1.0)
    E[E_REGION_B + 1] = min(abs(rx1 - x) / 100.0, 1.0)
    E[E_REGION_B + 2] = min(abs(y - ry0) / 100.0, 1.0)
    E[E_REGION_B + 3] = min(abs(ry1 - y) / 100.0, 1.0)
    for k, ahead in enumerate((5.0, 10.0, 20.0)):
        E[E_AHEAD_G + k] = (ground_at(ground, cs, x + cyaw * ahead, y + syaw * ahead) - z) / 5.0
    for k in range(NUM_KINDS):
        E[E_LIDAR_KINDS + k] = kind_count[k] / sp.LIDAR_RAYS
    E[E_OPEN] = n_open / sp.LIDAR_RAYS
    E[E_AHEAD] = ldist[0] / 50.0



@njit(cache=True)
def _write_masks(st, world, prm, a, M, blocked, cs):
    """The legal values of every head in agent a's state."""
    pitch = st[a, S_PITCH]
    posture = int(st[a, S_POSTURE])
    M[:] = 1
    # navmesh: a running path holds path_type to "keep"; new requests only on a time slice
    pt = H_OFFSETS[sp.H_PATH_TYPE]
    if prm[P_NAVMESH] == 0 or st[a, S_NSRL] == 0:
        M[pt + sp.PATH_NAVMESH_TARGET] = M[pt + sp.PATH_NAVMESH_KEEP] = M[pt + sp.PATH_NAVMESH_COVER] = 0
    elif st[a, S_NAV_RUNNING] > 0:
        M[pt + sp.PATH_ATOMIC] = M[pt + sp.PATH_NAVMESH_TARGET] = M[pt + sp.PATH_NAVMESH_COVER] = 0
    else:
        on_slice = int(world[W_STEP]) % int(prm[P_SLICE]) == 0
        known = (st[a, S_SEEN_T] > NEVER / 2 or st[a, S_HEARD_T] > NEVER / 2 or prm[P_TRUE_TARGET] > 0
                 or prm[P_SEARCH] > 0)  # nothing known: navmesh_target searches (ArenaCore._search_goal)
        if not (on_slice and known):
            M[pt + sp.PATH_NAVMESH_TARGET] = 0
        if not (on_slice and st[a, S_NAV_I] < st[a, S_NAV_N]):
            M[pt + sp.PATH_NAVMESH_KEEP] = 0
        if not (on_slice and st[a, S_COVER_FOUND] > 0):
            M[pt + sp.PATH_NAVMESH_COVER] = 0
    reloading = st[a, S_RELOAD_LEFT] > 0
    airborne = st[a, S_AIRBORNE] > 0
    if st[a, S_MAG] < 1 or reloading:
        M[H_OFFSETS[sp.H_FIRE] + 1] = 0
    lim = prm[P_PITCH_LIMIT] - 1e-9
    for v in range(PITCH_DELTAS.shape[0]):  # PITCH_LEVEL, after the deltas, is always legal
        d = PITCH_DELTAS[v]
        if (d > 0 and pitch >= lim) or (d < 0 and pitch <= -lim):
            M[H_OFFSETS[sp.H_GUN_PITCH] + v] = 0
    if posture != ST_STAND:
        M[H_OFFSETS[sp.H_MOVE_TYPE] + sp.MOVE_SPRINT] = 0
    if airborne:
        for v in range(4):
            M[H_OFFSETS[sp.H_POSTURE] + v] = 1 if v == sp.POSTURE_JUMP else 0
    elif posture == ST_PRONE:
        M[H_OFFSETS[sp.H_POSTURE] + sp.POSTURE_JUMP] = 0
    if posture == ST_PRONE:  # the turns that would swing the body into an obstacle
        for v in range(YAW_DELTAS.shape[0]):
            if YAW_DELTAS[v] != 0.0 and not body_fits(blocked, cs, st[a, S_X], st[a, S_Y],
                                                      st[a, S_YAW] + YAW_DELTAS[v], ST_PRONE):
                M[H_OFFSETS[sp.H_GUN_YAW] + v] = 0
    elif not airborne and not body_fits(blocked, cs, st[a, S_X], st[a, S_Y], st[a, S_YAW], ST_PRONE):
        M[H_OFFSETS[sp.H_POSTURE] + sp.POSTURE_PRONE] = 0  # no room to lie down facing this way
    if posture == ST_PRONE or airborne:
        M[H_OFFSETS[sp.H_LEAN] + sp.LEAN_LEFT] = 0
        M[H_OFFSETS[sp.H_LEAN] + sp.LEAN_RIGHT] = 0
    if reloading or airborne:
        M[H_OFFSETS[sp.H_SPECIAL] + sp.SPECIAL_ADS] = 0
    if not _may_reload(st, a, prm):
        M[H_OFFSETS[sp.H_SPECIAL] + sp.SPECIAL_RELOAD] = 0




@njit(cache=True)
def mark_visited_kernel(st, visits, x0, y0, w, h):
    """Each agent has visited the search cell it stands in and the eight round
    it (it saw them on the way): visits is (agents, ny, nx) over cells w x h from (x0, y0)."""
    ny, nx = visits.shape[1], visits.shape[2]
    for a in range(visits.shape[0]):
        i, j = int(math.floor((st[a, S_X] - x0) / w)), int(math.floor((st[a, S_Y] - y0) / h))
        for jj in range(max(j - 1, 0), min(j + 2, ny)):
            for ii in range(max(i - 1, 0), min(i + 2, nx)):
                visits[a, jj, ii] += 1


@njit(cache=True)
def observe_kernel(st, world, prm, top, tops, levels, kind, ground, blocked, obst_h2, ground2, cs, track, prev_action,
                   regions, basic, opp, env, depth, lidar, masks, max_steps, lidar_kind, lidar_dist_height, column_dirs,
                   nav_path):
    """Write every agent's observation vectors, images and masks."""
    parts = np.empty((3, 5))
    tan_rows = np.empty(DEPTH_H)
    inv_cos = np.empty(DEPTH_H)
    for a in range(NUM_AGENTS):
        basic[a, :] = 0.0
        opp[a, :] = 0.0
        env[a, :] = 0.0
        _observe_basic(st, world, prm, ground, cs, prev_action, regions, a, basic[a], max_steps, nav_path[a])
        body_parts(st, 1 - a, parts)
        known, kx, ky, kz = _observe_opponent(st, world, prm, top, ground, cs, track, regions, a, opp[a], parts)
        _render_depth(st, prm, tops, levels, cs, a, parts, depth[a], tan_rows, inv_cos, column_dirs)
        _cast_lidar(st, prm, tops, levels, kind, ground, cs, a, parts, lidar[a], lidar_dist_height[0], lidar_kind,
                    lidar_dist_height[1])
        _observe_env(st, world, prm, top, ground, blocked, obst_h2, ground2, cs, regions, a, env[a],
                     lidar_dist_height[0], lidar_kind, lidar_dist_height[1], known, kx, ky, kz)
        for v in (basic[a], opp[a], env[a]):
            for i in range(v.shape[0]):
                v[i] = _clip(v[i], -1.0, 1.0)
        _write_masks(st, world, prm, a, masks[a], blocked, cs)


@njit(cache=True)
def _aim_angle(st, a, b, parts):
    """The angle (radians) the aim shaping pays for shrinking: a's barrel as the heads set it (no recoil)
    to the nearest part of b that a sees (``_angle_to_target``); ``parts`` is scratch (3, 5)."""
    body_parts(st, b, parts)
    ox, oy, oz = eye_position(st, a)
    return _angle_to_target(st, a, parts, ox, oy, oz, st[a, S_YAW], st[a, S_PITCH])


@njit(cache=True)
def reward_kernel(st, world, env_obs, w, died, timed_out, jitter, terms, own_motion):
    """Weighted reward terms of the step, terms[agent, term]. ``own_motion``: navigation pays the agent's
    own displacement toward the opponent (projected on the direction to it at the step's start), not the
    change of distance, which also pays an agent standing still while the other approaches."""
    terms[:] = 0.0
    parts = np.empty((3, 5))
    for a in range(NUM_AGENTS):
        b = 1 - a
        if died or timed_out:
            if st[a, S_ALIVE] > 0 and st[b, S_ALIVE] == 0:
                terms[a, R_WIN] = w[R_WIN]
            elif st[a, S_ALIVE] == 0 and st[b, S_ALIVE] > 0:
                terms[a, R_LOSE] = w[R_LOSE]
            else:
                terms[a, R_DRAW] = w[R_DRAW]
        dist = math.sqrt((st[a, S_X] - st[b, S_X]) ** 2 + (st[a, S_Y] - st[b, S_Y]) ** 2)
        if own_motion:
            ux, uy = st[b, S_PREV_X] - st[a, S_PREV_X], st[b, S_PREV_Y] - st[a, S_PREV_Y]
            n = math.sqrt(ux * ux + uy * uy)
            if n > 1e-9:
                terms[a, R_NAV] = w[R_NAV] * ((st[a, S_X] - st[a, S_PREV_X]) * ux
                                              + (st[a, S_Y] - st[a, S_PREV_Y]) * uy) / n
        else:
            terms[a, R_NAV] = w[R_NAV] * (st[a, S_DIST_PREV] - dist)
        terms[a, R_HIT_DEALT] = w[R_HIT_DEALT] * st[a, S_HITS_STEP]
        terms[a, R_HIT_TAKEN] = w[R_HIT_TAKEN] * st[b, S_HITS_STEP]
        terms[a, R_DMG_DEALT] = w[R_DMG_DEALT] * st[a, S_DMG_DEALT_STEP]
        terms[a, R_DMG_TAKEN] = w[R_DMG_TAKEN] * st[a, S_DMG_TAKEN_STEP]
        # aim: the decrease of the barrel-to-target angle (degrees) between two steps that both saw the target
        angle = _aim_angle(st, a, b, parts) if st[a, S_VISIBLE] > 0 else -1.0
        if angle >= 0.0 and st[a, S_AIM_PREV] >= 0.0:
            terms[a, R_AIM] = w[R_AIM] * math.degrees(st[a, S_AIM_PREV] - angle)
        st[a, S_AIM_PREV] = angle
        terms[a, R_BLIND] = w[R_BLIND] * st[a, S_BLIND_SHOTS_STEP]
        terms[a, R_JITTER] = w[R_JITTER] if jitter[a] else 0.0
        terms[a, R_POSTURE_SPAM] = w[R_POSTURE_SPAM] * st[a, S_POSTURE_SPAM]
        under_fire = world[W_TIME] - st[a, S_INCOMING_T] <= 1.0
        in_open = env_obs[a, E_IN_OPEN] > 0
        if under_fire and in_open and st[a, S_POSTURE] == ST_STAND:
            terms[a, R_EXPOSED] = w[R_EXPOSED]
    for a in range(NUM_AGENTS):
        st[a, S_DIST_PREV] = math.sqrt((st[0, S_X] - st[1, S_X]) ** 2 + (st[0, S_Y] - st[1, S_Y]) ** 2)
        st[a, S_PREV_X], st[a, S_PREV_Y] = st[a, S_X], st[a, S_Y]


# ===========================================================================
# The core object
# ===========================================================================


class ArenaCore:
    """Two combatants on one map; arrays in, arrays out."""

    def __init__(self, config: ArenaConfig, arena_map: ArenaMap):
        self.config = config
        self.map = arena_map
        cs = arena_map.cell_size
        self.cell_size = cs
        self.tops, self.levels = build_pyramid(arena_map.top)
        self.obstacle_height_2m, self.ground_2m = _pool_local_grids(arena_map.top, arena_map.ground, 4)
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
        self.lidar = np.zeros((n,) + sp.LIDAR_SHAPE, np.float32)
        self.masks = np.ones((n, sp.MASK_SIZE), np.int8)
        self.reward_terms = np.zeros((n, len(REWARD_TERMS)))
        self.shots = np.zeros((n, MAX_SHOTS_PER_STEP, NUM_SHOT_FIELDS))
        self.n_shots = np.zeros(n, dtype=np.int64)
        self.jitter = np.zeros(n, dtype=np.bool_)
        # per-ray lidar results (distance, kind, obstacle height) reused by the env vector
        self.lidar_kind = np.zeros(sp.LIDAR_RAYS, dtype=np.int64)
        self.lidar_dist_height = np.zeros((2, sp.LIDAR_RAYS))
        column_angles = 0.5 * math.radians(config.view_fov_deg) * (1.0 - (2.0 * np.arange(DEPTH_W) + 1.0) / DEPTH_W)
        self.column_dirs = np.stack([np.cos(column_angles), np.sin(column_angles)], axis=1)
        self.nav_path = np.zeros((n, MAX_PATH_CORNERS, 2))
        # navmesh search over this match's search area (the spawn region, or the map), a grid of cells:
        # their centres (ny, nx, 2), which are walkable, and each agent's visits (n, ny, nx)
        self._search_key = None  # (x0, y0, nx, ny) of the grid below, reused while the area stays
        self._search_centres = np.zeros((0, 0, 2))
        self._search_walkable = np.zeros((0, 0), dtype=bool)
        self._search_visits = np.zeros((n, 0, 0), dtype=np.int64)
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
        p[P_MAX_TOP] = float(m.top.max())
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
              penalty_scale: float = 1.0) -> None:
        """Spawn both agents in one region, out of each other's sight; or, for a
        scenario, at ``spawn = ((x0, y0), (x1, y1))`` (or with a third value, yaw) as given.
        ``nsrl[a]``: the config's NSRL rules (navmesh paths, rule-based shooting) apply to agent a.
        For this match only (a curriculum's stage): ``spawn_distance`` (min, max) metres instead of the
        config's, ``intel_ping_s`` instead of ``config.intel_ping_s``, and ``penalty_scale`` times the
        weights of the human-like penalties (``HUMAN_LIKE_TERMS``)."""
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
        perceive_kernel(st, self.world, self.params, self.map.top, self.cell_size, self.track)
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
            if _blocked_at(m.blocked, cs, xa, ya):
                continue
            d, ang = rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)
            xb, yb = xa + d * math.cos(ang), ya + d * math.sin(ang)
            if not (x0r <= xb <= x1r and y0r <= yb <= y1r) or _blocked_at(m.blocked, cs, xb, yb):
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
                if part_in_sight(m.top, cs, ex, ey, eye, parts, k):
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
        perceive_kernel(st, self.world, self.params, self.map.top, self.cell_size, self.track)
        self._observe()

    def step(self, actions: np.ndarray) -> None:
        """Advance one decision with validated actions (2, NUM_HEADS)."""
        rand = self.rng.random(NUM_RAND)
        st, m, cs = self.state, self.map, self.cell_size
        if self.navmesh is not None:
            self._navmesh_decisions(actions)
        died = step_kernel(st, self.world, actions, self.params, m.top, m.ground, m.blocked, cs, rand,
                           self.shots, self.n_shots, self.jitter, self.nav_path)
        if self._search_key is not None:
            self._mark_visited()
        if self.intel_ping_s > 0:
            self._intel_ping()
        self.prev_action[:] = actions
        perceive_kernel(st, self.world, self.params, m.top, cs, self.track)
        self._observe()
        self.terminated = bool(died)
        self.truncated = not died and self.world[W_STEP] >= self.config.max_steps
        reward_kernel(st, self.world, self.env, self.reward_weights, self.terminated, self.truncated,
                      self.jitter, self.reward_terms, self.config.rewards.navigation_own_motion)

    def _navmesh_decisions(self, actions: np.ndarray) -> None:
        """Start, resume or stop navmesh paths (the time-sliced part of the rule)."""
        st, ns = self.state, self.config.nsrl
        on_slice = self.step_count % ns.navmesh_slice_steps == 0
        if not on_slice and not st[:, S_NAV_RUNNING].any():
            return  # the common case: nothing runs and no request counts now
        t = self.world[W_TIME]
        for a in range(NUM_AGENTS):
            if st[a, S_NSRL] == 0:
                # the rules do not apply to this agent: its path_type values are masked, and a masked value
                # sent anyway must not start a path (as the shooting rule checks S_NSRL too)
                st[a, S_NAV_RUNNING] = 0.0
                continue
            if st[a, S_NAV_RUNNING] > 0:
                moved = math.hypot(st[a, S_DISP_F], st[a, S_DISP_L]) > 0.05
                st[a, S_NAV_STALL] = 0.0 if moved else st[a, S_NAV_STALL] + 1
                if (st[a, S_VISIBLE] > 0 or t - st[a, S_NAV_T0] >= ns.navmesh_time_limit_s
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
            goal = self._navmesh_goal(a, request)
            path = None if goal is None else self.navmesh.find_path(st[a, [S_X, S_Y]], goal)
            if path is None:
                continue  # nothing to go to: this step moves atomically
            n = min(len(path), MAX_PATH_CORNERS)
            self.nav_path[a, :n] = path[:n]
            st[a, S_NAV_N], st[a, S_NAV_I] = n, 1
            st[a, S_NAV_RUNNING], st[a, S_NAV_T0], st[a, S_NAV_STALL] = 1.0, t, 0.0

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
            xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
            ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
            self._search_centres = np.stack(np.meshgrid(xs, ys), axis=-1)
            self._search_walkable = np.array([[not _blocked_at(self.map.blocked, self.cell_size, x, y)
                                               for x, y in row] for row in self._search_centres], bool)
            self._search_key = (x0, y0, nx, ny)
            self._search_cell = ((x1 - x0) / nx, (y1 - y0) / ny)
        self._search_visits = np.zeros((NUM_AGENTS, ny, nx), dtype=np.int64)

    @property
    def search_visits(self) -> np.ndarray:
        """Visits of each agent to each walkable cell of the search area, ``(2, cells)``."""
        return self._search_visits[:, self._search_walkable]

    def _mark_visited(self) -> None:
        x0, y0, _, _ = self._search_key
        w, h = self._search_cell
        mark_visited_kernel(self.state, self._search_visits, x0, y0, w, h)

    def _search_goal(self, a: int):
        """Where agent a searches for an opponent it knows nothing of: the nearest of the search area's
        least visited walkable cells (both combatants spawn in the same region, so the search covers it)."""
        walkable = self._search_walkable
        if not walkable.any():
            return None
        visits = np.where(walkable, self._search_visits[a], np.iinfo(np.int64).max)
        least = visits == visits.min()
        d = np.hypot(self._search_centres[..., 0] - self.state[a, S_X],
                     self._search_centres[..., 1] - self.state[a, S_Y])
        x, y = self._search_centres[np.unravel_index(np.argmin(np.where(least, d, np.inf)), d.shape)]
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
        observe_kernel(self.state, self.world, self.params, m.top, self.tops, self.levels, m.kind, m.ground, m.blocked,
                       self.obstacle_height_2m, self.ground_2m, self.cell_size, self.track, self.prev_action,
                       self.regions, self.basic, self.opponent, self.env, self.depth, self.lidar, self.masks,
                       self.config.max_steps, self.lidar_kind, self.lidar_dist_height,
                       self.column_dirs, self.nav_path)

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

    def shot_events(self, a: int) -> list[dict]:
        return [dict(zip(SHOT_FIELDS, row.tolist())) for row in self.shots[a, : self.n_shots[a]]]


def _pool_local_grids(top: np.ndarray, ground: np.ndarray, k: int):
    """Tallest obstacle height and mean ground over k x k blocks of cells."""
    ny, nx = top.shape
    py, px = (-ny) % k, (-nx) % k
    height = np.pad((top - ground).astype(np.float32), ((0, py), (0, px)))
    g = np.pad(ground.astype(np.float32), ((0, py), (0, px)), mode="edge")
    shape = (height.shape[0] // k, k, height.shape[1] // k, k)
    return (np.ascontiguousarray(height.reshape(shape).max(axis=(1, 3))),
            np.ascontiguousarray(g.reshape(shape).mean(axis=(1, 3))))
