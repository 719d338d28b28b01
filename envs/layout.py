"""The simulation's vocabulary: the state columns, world scalars, parameters,
postures, body parts, reward terms and observation offsets that every kernel
indexes by name.

Per agent, the state is one row of ``state[agent, column]`` (float64), the
``S_*`` columns; the unpacking of each ``range`` fails at import unless its
count matches the names, and ``NUM_STATE``/``NUM_PARAMS`` follow the last
name. Frame: x east, y north, z up, metres; yaw counter-clockwise from +x;
"local" vectors are (forward, left, up) in the agent's view frame.
"""

from __future__ import annotations

import numpy as np

from envs import spaces as sp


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
SHOT_PART = SHOT_FIELDS.index("part")  # the column naming the part a round hit (-1: none)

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

# what ``from envs.layout import *`` gives a kernel module: the named constants
__all__ = [name for name in dir() if name.isupper() and not name.startswith("_")]
