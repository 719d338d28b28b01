"""Observation encoding: the ``basic``, ``opponent`` and ``env`` vectors
(``envs.spaces`` names every slot) and the one kernel that writes every
agent's observation, images and masks."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs import spaces as sp
from envs.body import _clip, _edge_distance, _local, _wrap, body_parts, eye_position, ground_at, ray_body
from envs.layout import *  # noqa: F403 (the state layout is every kernel's vocabulary)
from envs.masks import _write_masks
from envs.raycast import line_of_sight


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
    B[B_POSITION + 2] = z / sp.ALTITUDE_M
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
    B[B_RECOIL] = math.degrees(st[a, S_RECOIL_YAW]) / sp.ANGLE_DEG
    B[B_RECOIL + 1] = math.degrees(st[a, S_RECOIL_PITCH]) / sp.ANGLE_DEG
    B[B_SPREAD] = st[a, S_SPREAD] / sp.ANGLE_DEG
    if st[a, S_NAV_RUNNING] > 0:
        B[B_NAVMESH] = 1.0
        B[B_NAVMESH + 1] = max(1.0 - (t - st[a, S_NAV_T0]) / prm[P_NAV_LIMIT], 0.0)
        i, n = int(st[a, S_NAV_I]), int(st[a, S_NAV_N])
        if i < n:
            dx, dy = nav_path[i, 0] - x, nav_path[i, 1] - y
            B[B_NAVMESH + 2] = math.sqrt(dx * dx + dy * dy) / sp.NEAR_M
            _put_bearing(B, B_NAVMESH + 3, yaw, dx, dy)
            left = math.sqrt(dx * dx + dy * dy)
            for j in range(i + 1, n):
                left += math.sqrt((nav_path[j, 0] - nav_path[j - 1, 0]) ** 2 + (nav_path[j, 1] - nav_path[j - 1, 1]) ** 2)
            B[B_NAVMESH + 5] = left / sp.ROUTE_M
    B[B_TIME_LEFT] = 1.0 - world[W_STEP] / max_steps
    B[B_REGION + region] = 1.0
    B[B_REGION_POS] = 2.0 * (x - rx0) / (rx1 - rx0) - 1.0
    B[B_REGION_POS + 1] = 2.0 * (y - ry0) / (ry1 - ry0) - 1.0
    B[B_BOUNDS], B[B_BOUNDS + 1] = min(x / sp.NEAR_M, 1.0), min((w - x) / sp.NEAR_M, 1.0)
    B[B_BOUNDS + 2], B[B_BOUNDS + 3] = min(y / sp.NEAR_M, 1.0), min((h - y) / sp.NEAR_M, 1.0)
    for hd in range(sp.NUM_HEADS):
        B[B_PREV_ACTION + H_OFFSETS[hd] + prev_action[a, hd]] = 1.0
    g_e = ground_at(ground, cs, x + 0.5, y)
    g_w = ground_at(ground, cs, x - 0.5, y)
    g_n = ground_at(ground, cs, x, y + 0.5)
    g_s = ground_at(ground, cs, x, y - 0.5)
    B[B_SLOPE], B[B_SLOPE + 1] = g_e - g_w, g_n - g_s
    B[B_STATS] = st[a, S_SHOTS_TOTAL] / sp.SHOTS_FIRED
    B[B_STATS + 1] = st[a, S_HITS_TOTAL] / sp.HITS_DEALT
    B[B_STATS + 2] = st[a, S_DMG_TAKEN_TOTAL] / maxh
    B[B_IN_COMBAT] = 1.0 if combat else 0.0
    under_fire = t - st[a, S_INCOMING_T] <= 1.0
    B[B_UNDER_FIRE] = 1.0 if under_fire else 0.0
    B[B_SINCE_HIT] = _age(t, st[a, S_LAST_HIT_TAKEN_T], sp.RECENT_S)
    B[B_SINCE_SHOT] = _age(t, st[a, S_LAST_SHOT_T], sp.RECENT_S)
    B[B_AIR] = st[a, S_AIR_TIME] / prm[P_AIR_TIME]
    B[B_EYE] = (ez - z) / sp.EYE_HEIGHT_M
    B[B_BLOCKED] = st[a, S_BLOCKED]
    B[B_DISP], B[B_DISP + 1] = st[a, S_DISP_F] / sp.DISPLACEMENT_M, st[a, S_DISP_L] / sp.DISPLACEMENT_M
    B[B_DMG_TAKEN] = st[a, S_DMG_TAKEN_STEP] / maxh
    B[B_DMG_DEALT] = st[a, S_DMG_DEALT_STEP] / maxh
    B[B_SHOTS] = st[a, S_SHOTS_STEP] / sp.SHOTS_PER_STEP



@njit(cache=True)
def _observe_opponent(st, world, prm, top, ceiling, ground, cs, track, regions, a, O, parts):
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
            O[O_AIM_ERR + 2 * k] = math.degrees(_wrap(math.atan2(py, px) - yaw)) / sp.ANGLE_DEG
            O[O_AIM_ERR + 2 * k + 1] = math.degrees(math.atan2(pz, ph) - pitch) / sp.ANGLE_DEG
            O[O_PART_DIST + k] = math.sqrt(ph * ph + pz * pz) / sp.FAR_M
        _put_local(O, O_REL_L, yaw, bdx, bdy, bdz, sp.LOCAL_M)
        O[O_REL_W], O[O_REL_W + 1] = bdx / sp.LOCAL_M, bdy / sp.LOCAL_M
        O[O_DIST] = dist / sp.FAR_M
        _put_bearing(O, O_BEARING, yaw, bdx_e, bdy_e)
        O[O_ELEV] = math.degrees(math.atan2(bdz, max(dist, 1e-6))) / sp.ELEVATION_DEG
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
            O[O_DIST_CHANGE] = (dist - prev_d) / sp.DISTANCE_CHANGE_M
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
        _put_local(O, O_SEEN_L, yaw, sdx, sdy, sdz, sp.LOCAL_M)
        O[O_SEEN_W] = 2.0 * st[a, S_SEEN_X] / w - 1.0
        O[O_SEEN_W + 1] = 2.0 * st[a, S_SEEN_Y] / h - 1.0
        O[O_SEEN_DIST] = math.sqrt(sdx * sdx + sdy * sdy) / sp.FAR_M
        _put_bearing(O, O_SEEN_BEAR, yaw, sdx, sdy)
        known_t, kx, ky, kz = st[a, S_SEEN_T], st[a, S_SEEN_X], st[a, S_SEEN_Y], st[a, S_SEEN_Z]
    O[O_SEEN_AGE] = _age(t, st[a, S_SEEN_T], sp.MEMORY_S)
    O[O_HEARD_NOW] = st[a, S_HEARD_NOW]
    if st[a, S_HEARD_T] > NEVER / 2:
        hdx, hdy, hdz = st[a, S_HEARD_X] - x, st[a, S_HEARD_Y] - y, st[a, S_HEARD_Z] - z
        _put_local(O, O_HEARD_L, yaw, hdx, hdy, hdz, sp.LOCAL_M)
        O[O_HEARD_W] = 2.0 * st[a, S_HEARD_X] / w - 1.0
        O[O_HEARD_W + 1] = 2.0 * st[a, S_HEARD_Y] / h - 1.0
        O[O_HEARD_DIST] = math.sqrt(hdx * hdx + hdy * hdy) / sp.FAR_M
        _put_bearing(O, O_HEARD_BEAR, yaw, hdx, hdy)
        if st[a, S_HEARD_T] > known_t:
            known_t, kx, ky, kz = st[a, S_HEARD_T], st[a, S_HEARD_X], st[a, S_HEARD_Y], st[a, S_HEARD_Z]
    O[O_HEARD_AGE] = _age(t, st[a, S_HEARD_T], sp.MEMORY_S)
    if st[a, S_INCOMING_T] > NEVER / 2:
        _put_bearing(O, O_INC_BEAR, yaw, st[a, S_INCOMING_DX], st[a, S_INCOMING_DY])
    O[O_INC_AGE] = _age(t, st[a, S_INCOMING_T], sp.RECENT_S)
    known = known_t > NEVER / 2
    if known:
        _put_local(O, O_KNOWN_L, yaw, kx - x, ky - y, kz - z, sp.LOCAL_M)
        tz = ground_at(ground, cs, kx, ky) + EYE_HEIGHT[ST_STAND]
        O[O_KNOWN_LOS] = 1.0 if line_of_sight(top, ceiling, cs, ex, ey, ez, kx, ky, tz) else 0.0
        if rx0 <= kx <= rx1 and ry0 <= ky <= ry1:
            O[O_SAME_REGION] = 1.0
    O[O_KNOWN_AGE] = _age(t, known_t, sp.MEMORY_S)
    if known and abs(_wrap(math.atan2(ky - y, kx - x) - yaw)) <= 0.5 * prm[P_FOV]:
        O[O_IN_FOV] = 1.0
    for i in range(TRACK_LEN):
        if track[a, i, 2] > NEVER / 2:
            f, l = _local(yaw, track[a, i, 0] - x, track[a, i, 1] - y)
            O[O_TRACK + 3 * i] = f / sp.LOCAL_M
            O[O_TRACK + 3 * i + 1] = l / sp.LOCAL_M
            O[O_TRACK + 3 * i + 2] = min((t - track[a, i, 2]) / sp.MEMORY_S, 1.0)
        else:
            O[O_TRACK + 3 * i + 2] = 1.0
    if world[W_FIGHT_START] >= 0:
        O[O_COMBAT_T] = (t - world[W_FIGHT_START]) / sp.FIGHT_S
    O[O_HEARD_COUNT] = st[a, S_HEARD_COUNT] / sp.ROUNDS_HEARD



@njit(cache=True)
def _observe_env(st, world, prm, ground, obst_h2, ground2, cs, regions, a, E, ldist, lkind, lheight):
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
                oh = sp.OBSTACLE_HEIGHT_M  # beyond the edge reads as a wall of full height
                gh = 0.0
            E[E_OBST_H + idx] = oh / sp.OBSTACLE_HEIGHT_M
            E[E_GROUND_H + idx] = gh / sp.GROUND_M
            sum_g += gh
            sum_g2 += gh * gh
            if oh > 0.3:
                occupied += 1
            tallest = max(tallest, oh)
    n_local = LOCAL_GRID * LOCAL_GRID
    mean_g = sum_g / n_local
    E[E_TERRAIN] = mean_g / sp.GROUND_M
    E[E_TERRAIN + 1] = math.sqrt(max(sum_g2 / n_local - mean_g * mean_g, 0.0)) / sp.GROUND_M
    E[E_TALLEST] = tallest / sp.OBSTACLE_HEIGHT_M
    E[E_OCC] = occupied / n_local
    per_sector = sp.LIDAR_RAYS // sp.COVER_SECTORS
    for s in range(sp.COVER_SECTORS):
        sd, sh = lr, 0.0
        for i in range(s * per_sector, (s + 1) * per_sector):
            if lkind[i] > 0 and ldist[i] < sd:
                sd, sh = ldist[i], lheight[i]
        E[E_SECTORS + 2 * s] = sd / sp.NEAR_M
        E[E_SECTORS + 2 * s + 1] = sh / sp.GROUND_M
    if best_i >= 0:
        la = LIDAR_ANGLES[best_i]
        E[E_NEAREST] = best_d * math.cos(la) / sp.NEAR_M
        E[E_NEAREST + 1] = best_d * math.sin(la) / sp.NEAR_M
        E[E_NEAREST + 2] = best_d / sp.NEAR_M
        E[E_NEAREST + 3] = lheight[best_i] / sp.GROUND_M
        E[E_NEAREST_KIND + lkind[best_i] - 1] = 1.0
        E[E_CLEAR] = best_d / sp.CLEARANCE_M
    else:
        E[E_CLEAR] = 1.0
    E[E_IN_OPEN] = 1.0 if best_d > sp.CLEARANCE_M else 0.0
    # cover from the threat, as perception found it (sense_kernel)
    if st[a, S_COVER_FOUND] > 0:
        f, l = _local(yaw, st[a, S_COVER_X] - x, st[a, S_COVER_Y] - y)
        cd = math.sqrt(f * f + l * l)
        E[E_COVER], E[E_COVER + 1], E[E_COVER + 2], E[E_COVER + 3] = f / sp.NEAR_M, l / sp.NEAR_M, cd / sp.NEAR_M, 1.0
    E[E_BOUNDS_L] = min(_edge_distance(x, y, cyaw, syaw, w, h) / sp.LOCAL_M, 1.0)
    E[E_BOUNDS_L + 1] = min(_edge_distance(x, y, -syaw, cyaw, w, h) / sp.LOCAL_M, 1.0)
    E[E_BOUNDS_L + 2] = min(_edge_distance(x, y, -cyaw, -syaw, w, h) / sp.LOCAL_M, 1.0)
    E[E_BOUNDS_L + 3] = min(_edge_distance(x, y, syaw, -cyaw, w, h) / sp.LOCAL_M, 1.0)
    _put_bearing(E, E_CENTRE, yaw, 0.5 * w - x, 0.5 * h - y)
    E[E_REGION_B] = min(abs(x - rx0) / sp.LOCAL_M, 1.0)
    E[E_REGION_B + 1] = min(abs(rx1 - x) / sp.LOCAL_M, 1.0)
    E[E_REGION_B + 2] = min(abs(y - ry0) / sp.LOCAL_M, 1.0)
    E[E_REGION_B + 3] = min(abs(ry1 - y) / sp.LOCAL_M, 1.0)
    for k, ahead in enumerate(sp.GROUND_AHEAD_M):
        E[E_AHEAD_G + k] = (ground_at(ground, cs, x + cyaw * ahead, y + syaw * ahead) - z) / sp.GROUND_M
    for k in range(NUM_KINDS):
        E[E_LIDAR_KINDS + k] = kind_count[k] / sp.LIDAR_RAYS
    E[E_OPEN] = n_open / sp.LIDAR_RAYS
    E[E_AHEAD] = ldist[0] / sp.NEAR_M


@njit(cache=True)
def observe_kernel(st, world, prm, top, ceiling, ground, blocked, obst_h2, ground2, cs, track, prev_action, regions, basic, opp,
                   env, masks, max_steps, lidar_kind, lidar_dist_height, nav_path):
    """Write every agent's observation vectors and masks from the state and
    what ``sense_kernel`` cast (the images, the lidar's hits); writes no state."""
    parts = np.empty((3, 5))
    for a in range(NUM_AGENTS):
        basic[a, :] = 0.0
        opp[a, :] = 0.0
        env[a, :] = 0.0
        _observe_basic(st, world, prm, ground, cs, prev_action, regions, a, basic[a], max_steps, nav_path[a])
        body_parts(st, 1 - a, parts)
        _observe_opponent(st, world, prm, top, ceiling, ground, cs, track, regions, a, opp[a], parts)
        _observe_env(st, world, prm, ground, obst_h2, ground2, cs, regions, a, env[a],
                     lidar_dist_height[a, 0], lidar_kind[a], lidar_dist_height[a, 1])
        for v in (basic[a], opp[a], env[a]):
            for i in range(v.shape[0]):
                v[i] = _clip(v[i], -1.0, 1.0)
        _write_masks(st, world, prm, a, masks[a], blocked, cs)
