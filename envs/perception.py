"""What each agent perceives: the opponent's visibility and the memory of it
(``perceive_kernel``), the first-person depth image and the lidar ring."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs import spaces as sp
from envs.body import _clip, _wrap, body_parts, eye_position, ground_at, part_in_sight
from envs.layout import *  # noqa: F403 (the state layout is every kernel's vocabulary)
from envs.raycast import depth_column, lidar_ray, ray_disc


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
