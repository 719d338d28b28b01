"""What each agent perceives: the opponent's visibility and the memory of it
(``perceive_kernel``); the rays each agent casts, the first-person depth image
and the lidar ring, and the cover they show (``sense_kernel``)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs import spaces as sp
from envs.body import _blocked_at, _clip, _wrap, body_parts, eye_position, ground_at, part_in_sight
from envs.layout import *  # noqa: F403 (the state layout is every kernel's vocabulary)
from envs.raycast import coarsest_clear_level, depth_column, lidar_ray, line_of_sight, ray_disc


@njit(cache=True)
def perceive_kernel(st, world, prm, top, ceiling, cs, track):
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
                seen = part_in_sight(top, ceiling, cs, ex, ey, ez, parts, k)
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
def _render_depth(st, prm, tops, levels, ceiling, cs, a, parts, D, tan_rows, inv_cos, column_dirs, roof_d):
    """The first-person depth image, normalised."""
    b = 1 - a
    yaw, pitch = st[a, S_YAW], st[a, S_PITCH]
    ex, ey, ez = eye_position(st, a)
    vfov = prm[P_VFOV]
    # one walk per column resolves all its rows; inv_cos[r] turns a horizontal distance along row r into the
    # image's value, normalised: 1 / (cos(elevation) * depth range)
    inv_range = 1.0 / prm[P_DEPTH_RANGE]
    for r in range(DEPTH_H):
        ang = pitch + 0.5 * vfov - (r + 0.5) * vfov / DEPTH_H
        tan_rows[r] = math.tan(ang)
        inv_cos[r] = inv_range / math.cos(ang)
    opp_top = parts[PART_HEAD, 3] if st[b, S_ALIVE] > 0 else -1.0e6
    tcx, tcy = parts[PART_TORSO, 0], parts[PART_TORSO, 1]
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    for c in range(DEPTH_W):
        # column directions are fixed in the view frame: rotate them instead of calling trig per column
        lx, ly = column_dirs[c, 0], column_dirs[c, 1]
        dx, dy = lx * cyaw - ly * syaw, lx * syaw + ly * cyaw
        od = ray_disc(ex, ey, dx, dy, tcx, tcy, 0.3)
        depth_column(tops, levels, ceiling, cs, ex, ey, dx, dy, ez, tan_rows, inv_cos, prm[P_DEPTH_RANGE],
                     prm[P_MAX_TOP], od, opp_top, D, c, roof_d)



@njit(cache=True)
def _cast_lidar(st, prm, tops, levels, ceiling, kind, ground, cs, a, parts, L, ldist, lkind, lheight):
    """The lidar ring; keeps each ray's distance, kind and obstacle height for the env vector."""
    b = 1 - a
    x, y, z = st[a, S_X], st[a, S_Y], st[a, S_Z]
    yaw = st[a, S_YAW]
    tcx, tcy = parts[PART_TORSO, 0], parts[PART_TORSO, 1]
    lz = z + STEP_LIFT_LIDAR
    lr = prm[P_LIDAR_RANGE]
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    start = coarsest_clear_level(tops, levels, cs, x, y, lz)
    for i in range(sp.LIDAR_RAYS):
        dx = LIDAR_DIRS[i, 0] * cyaw - LIDAR_DIRS[i, 1] * syaw
        dy = LIDAR_DIRS[i, 0] * syaw + LIDAR_DIRS[i, 1] * cyaw
        od = -1.0
        if st[b, S_ALIVE] > 0 and parts[PART_HEAD, 3] > lz and parts[PART_LEGS, 2] < lz:
            od = ray_disc(x, y, dx, dy, tcx, tcy, 0.3)
        d, kd, ht = lidar_ray(tops, levels, ceiling, kind, cs, x, y, dx, dy, lz, lr, od, start)
        ldist[i], lkind[i] = d, kd
        lheight[i] = ht - ground_at(ground, cs, x + dx * d, y + dy * d) if kd > 0 else 0.0
        L[i, 0] = min(d / lr, 1.0)
        L[i, 1] = 1.0 if kd == -1 else (kd / LIDAR_KIND_SCALE if kd > 0 else 0.0)
        L[i, 2] = _clip(lheight[i] / sp.OBSTACLE_HEIGHT_M, 0.0, 1.0)


@njit(cache=True)
def known_threat(st, a):
    """Where agent a last knew the opponent to be: the newer of where it was
    seen and where it was heard, as (known, x, y, z)."""
    known_t, kx, ky, kz = NEVER, st[a, S_X], st[a, S_Y], st[a, S_Z]
    if st[a, S_SEEN_EVER] > 0:
        known_t, kx, ky, kz = st[a, S_SEEN_T], st[a, S_SEEN_X], st[a, S_SEEN_Y], st[a, S_SEEN_Z]
    if st[a, S_HEARD_T] > NEVER / 2 and st[a, S_HEARD_T] > known_t:
        known_t, kx, ky, kz = st[a, S_HEARD_T], st[a, S_HEARD_X], st[a, S_HEARD_Y], st[a, S_HEARD_Z]
    return known_t > NEVER / 2, kx, ky, kz


# Indoor cover: spots on a lattice under every roof low enough to be a room's (a wood's canopy is higher, and
# hides from above only), preferred to cover outside by this many metres of way: walls on every side and a
# roof overhead, where cover behind an obstacle hides from one direction.
ROOM_ROOF_BELOW_M = 4.0
INDOOR_SPACING_M = 2.5
INDOOR_INSET_M = 1.0
INDOOR_PREFERENCE_M = 8.0
COVER_SEARCH_M = 30.0  # cover farther than this is not looked for


def indoor_spots(roofs: np.ndarray, blocked: np.ndarray, unreachable: np.ndarray, cs: float) -> np.ndarray:
    """Where a body may crouch under a room's roof: ``(K, 2)`` points (x, y) on a lattice inside every roof
    lower than ROOM_ROOF_BELOW_M, on walkable cells of the map's connected piece (``unreachable`` False)."""
    spots = []
    for cx, cy, hl, hw, yaw, lo, _ in np.asarray(roofs, np.float64).reshape(-1, 7):
        if lo >= ROOM_ROOF_BELOW_M:
            continue
        c, s = math.cos(yaw), math.sin(yaw)
        for a in _lattice(hl):
            for b in _lattice(hw):
                x, y = cx + a * c - b * s, cy + a * s + b * c
                if not _blocked_at(blocked, cs, x, y) and not _blocked_at(unreachable, cs, x, y):
                    spots.append((x, y))
    return np.array(spots, np.float64).reshape(-1, 2)


def _lattice(half: float) -> np.ndarray:
    """Offsets along one side of a roof: every INDOOR_SPACING_M, centred, INDOOR_INSET_M clear of its edges."""
    n = max(0, int((2.0 * (half - INDOOR_INSET_M)) // INDOOR_SPACING_M))
    return (np.arange(n + 1) - 0.5 * n) * INDOOR_SPACING_M


@njit(cache=True)
def _hidden(top, ceiling, ground, cs, cx, cy, kx, ky, tz):
    """A crouched body at (cx, cy) is hidden from a threat at (kx, ky), eye height tz: the lines toward it
    from the body's eye and its silhouette edges (a torso's radius to either side) are blocked within 10 m
    (every surface point hidden, as ``part_point`` samples them)."""
    ux, uy = kx - cx, ky - cy
    un = math.sqrt(ux * ux + uy * uy)
    if un < 1e-6:
        return False
    ux, uy = ux / un, uy / un
    cz = ground_at(ground, cs, cx, cy) + EYE_HEIGHT[ST_CROUCH]
    reach = min(10.0, un)
    tzz = cz + (tz - cz) * reach / un
    for side in (0.0, -PARTS[ST_CROUCH, PART_TORSO, 2], PARTS[ST_CROUCH, PART_TORSO, 2]):
        sx, sy = cx - uy * side, cy + ux * side
        if line_of_sight(top, ceiling, cs, sx, sy, cz, sx + ux * reach, sy + uy * reach, tzz):
            return False
    return True


@njit(cache=True)
def _find_cover(st, prm, top, ceiling, ground, blocked, cs, a, ldist, lkind, indoor):
    """Cover from the threat (S_COVER_*): the nearest spot hidden from the last known position (``_hidden``)
    of those just behind the nearest obstacle of each lidar sector and, counted INDOOR_PREFERENCE_M nearer,
    of the ``indoor`` spots under rooms' roofs that a straight line at knee height reaches (from inside, or
    through the door: not through a wall or a window, nor round the house by a way that may cross the
    threat's sight)."""
    x, y = st[a, S_X], st[a, S_Y]
    yaw = st[a, S_YAW]
    lr = prm[P_LIDAR_RANGE]
    per_sector = sp.LIDAR_RAYS // sp.COVER_SECTORS
    known, kx, ky, kz = known_threat(st, a)
    st[a, S_COVER_FOUND] = 0.0
    if not known:
        return
    best_c = math.inf
    tz = kz + EYE_HEIGHT[ST_STAND]
    for s in range(sp.COVER_SECTORS):
        sd, si = lr, -1
        for i in range(s * per_sector, (s + 1) * per_sector):
            if lkind[i] > 0 and ldist[i] < sd:
                sd, si = ldist[i], i
        if si < 0 or sd > COVER_SEARCH_M:
            continue
        ang = yaw + LIDAR_ANGLES[si]
        hx, hy = x + math.cos(ang) * sd, y + math.sin(ang) * sd
        ux, uy = kx - hx, ky - hy
        un = math.sqrt(ux * ux + uy * uy)
        if un < 1e-6:
            continue
        cx, cy = hx - ux / un, hy - uy / un  # a metre behind the obstacle, seen from the threat
        if _blocked_at(blocked, cs, cx, cy) or not _hidden(top, ceiling, ground, cs, cx, cy, kx, ky, tz):
            continue
        cd = math.sqrt((cx - x) ** 2 + (cy - y) ** 2)
        if cd < best_c:
            best_c = cd
            st[a, S_COVER_X], st[a, S_COVER_Y], st[a, S_COVER_FOUND] = cx, cy, 1.0
    if indoor.shape[0] == 0:
        return
    # the indoor spots that would beat the best so far, nearest first: the first that serves is the best
    dist = np.sqrt((indoor[:, 0] - x) ** 2 + (indoor[:, 1] - y) ** 2)
    near = np.nonzero(dist < min(COVER_SEARCH_M, best_c + INDOOR_PREFERENCE_M))[0]
    knee = st[a, S_Z] + 0.5
    for i in near[np.argsort(dist[near])]:
        cx, cy = indoor[i, 0], indoor[i, 1]
        if (line_of_sight(top, ceiling, cs, x, y, knee, cx, cy, ground_at(ground, cs, cx, cy) + 0.5)
                and _hidden(top, ceiling, ground, cs, cx, cy, kx, ky, tz)):
            st[a, S_COVER_X], st[a, S_COVER_Y], st[a, S_COVER_FOUND] = cx, cy, 1.0
            return


@njit(cache=True)
def sense_kernel(st, prm, tops, levels, ceiling, kind, top, ground, blocked, cs, depth, depth_on, lidar, lidar_kind,
                 lidar_dist_height, column_dirs, indoor):
    """Cast every agent's rays: the depth image (of the agents with ``depth_on``), the lidar ring (with
    each ray's hit kept for the env vector), and the cover they show."""
    parts = np.empty((3, 5))
    tan_rows = np.empty(DEPTH_H)
    inv_cos = np.empty(DEPTH_H)
    roof_d = np.empty(DEPTH_H)
    for a in range(NUM_AGENTS):
        body_parts(st, 1 - a, parts)
        if depth_on[a]:
            _render_depth(st, prm, tops, levels, ceiling, cs, a, parts, depth[a], tan_rows, inv_cos, column_dirs,
                          roof_d)
        _cast_lidar(st, prm, tops, levels, ceiling, kind, ground, cs, a, parts, lidar[a], lidar_dist_height[a, 0],
                    lidar_kind[a], lidar_dist_height[a, 1])
        _find_cover(st, prm, top, ceiling, ground, blocked, cs, a, lidar_dist_height[a, 0], lidar_kind[a], indoor)
