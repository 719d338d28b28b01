"""Combat: the rifle's spread, reloading, the barrel's angle to the target,
the NSRL shooting rule's aim point, and a shot with its damage."""

from __future__ import annotations

import math

from numba import njit

from envs.body import eye_position, ray_body
from envs.layout import *  # noqa: F403 (the state layout is every kernel's vocabulary)
from envs.raycast import segment_hit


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
def _shoot(st, world, a, b, prm, top, ceiling, cs, rand, ri, parts_b, shots, n_shot, pending_damage):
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
    f = segment_hit(top, ceiling, cs, ox, oy, oz, ox + dx * rng, oy + dy * rng, oz + dz * rng)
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


@njit(cache=True)
def shots_and_hits(shots, n_shots, shots_out, hits_out):
    """The step's rounds for a report: each agent's ``n_shots`` rows of ``shots`` into ``shots_out`` (rows past
    them left as they are, zero in a fresh array), and the rounds that hit each body part counted into
    ``hits_out`` (agents, parts). In numpy this took a microsecond per agent that fired, and random play
    fires on most steps."""
    for a in range(shots.shape[0]):
        for k in range(n_shots[a]):
            for f in range(shots.shape[2]):
                shots_out[a, k, f] = shots[a, k, f]
            part = int(shots[a, k, SHOT_PART])
            if part >= 0:
                hits_out[a, part] += 1
