"""The reward terms of a step (``REWARD_TERMS``), weighted."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.body import body_parts, eye_position
from envs.combat import _angle_to_target
from envs.layout import *  # noqa: F403 (the state layout is every kernel's vocabulary)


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
