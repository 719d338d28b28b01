"""The legal values of every head, from the agent's state (``head_masks``)."""

from __future__ import annotations

from numba import njit

from envs import spaces as sp
from envs.body import body_fits
from envs.combat import _may_reload
from envs.layout import *  # noqa: F403 (the state layout is every kernel's vocabulary)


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
