"""One decision step: each agent's decision (aim, posture, special, desired
velocity), then sub-steps of movement with collision, navmesh steering,
jumping, reloading, shots and footsteps."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs import spaces as sp
from envs.body import _clip, _into_other_body, _local, _wrap, body_fits, body_parts, ground_at
from envs.combat import _may_reload, _shoot, _spread
from envs.layout import *  # noqa: F403 (the state layout is every kernel's vocabulary)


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
def step_kernel(st, world, actions, prm, top, ceiling, ground, blocked, cs, rand, shots, n_shot, jitter_out, nav_path):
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
                    ri = _shoot(st, world, a, b, prm, top, ceiling, cs, rand, ri % (NUM_RAND_SHOTS - RAND_PER_SHOT), parts[b],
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
