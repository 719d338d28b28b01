"""The action a behaviour tree builds in one tick, and its translation into
the nine heads: nearest barrel steps, a motion direction steered round what
the lidar sees, and every head legal under the observation's masks."""

from __future__ import annotations

import math

import numpy as np

from envs import spaces as sp
from league.bt.percept import Percept
from league.bt.steering import Steering

YAW_STEPS = sp.GUN_YAW_DELTAS_DEG
PITCH_STEPS = sp.GUN_PITCH_DELTAS_DEG

# What to send instead of an illegal value, in order of preference; then the first legal one.
_FALLBACK = {
    sp.H_FIRE: (0,),
    sp.H_MOVE_TYPE: {sp.MOVE_SPRINT: (sp.MOVE_RUN, sp.MOVE_WALK, sp.MOVE_STILL),
                     sp.MOVE_RUN: (sp.MOVE_WALK, sp.MOVE_STILL), sp.MOVE_WALK: (sp.MOVE_STILL,)},
    sp.H_PATH_TYPE: (sp.PATH_NAVMESH_KEEP, sp.PATH_ATOMIC),
    sp.H_POSTURE: (sp.POSTURE_CROUCH, sp.POSTURE_STAND, sp.POSTURE_JUMP),
    sp.H_LEAN: (sp.LEAN_NONE,),
    sp.H_SPECIAL: (sp.SPECIAL_NONE,),
}


def nearest_step(steps: tuple[float, ...], want: float) -> float:
    """The barrel step (degrees) nearest a wanted change."""
    return min(steps, key=lambda d: abs(d - want))


def wrap_deg(a: float) -> float:
    """Angle in (-180, 180]."""
    return (a + 180.0) % 360.0 - 180.0


class Command:
    """What the tree wants this tick, in physical terms; ``to_action`` makes it heads."""

    __slots__ = ("fire", "turn_deg", "pitch_deg", "move", "path", "heading_deg", "goal_m", "posture", "lean",
                 "special")

    def __init__(self) -> None:
        self.fire = False
        self.turn_deg = 0.0  # wanted barrel yaw change, positive left
        self.pitch_deg = 0.0  # wanted barrel pitch change, positive up
        self.move = sp.MOVE_STILL
        self.path = sp.PATH_ATOMIC
        self.heading_deg: float | None = None  # wanted move direction in the current view frame; None: stay
        self.goal_m = math.inf  # distance to where the move leads (obstacles beyond it do not matter)
        self.posture = sp.POSTURE_STAND
        self.lean = sp.LEAN_NONE
        self.special = sp.SPECIAL_NONE

    def walk_to(self, f: float, l: float, speed: int) -> None:
        """Move toward a local point (forward, left metres)."""
        self.heading_deg = math.degrees(math.atan2(l, f))
        self.goal_m = math.hypot(f, l)
        self.move = speed

    def to_action(self, percept: Percept, steering: Steering, out: np.ndarray) -> np.ndarray:
        """Write the nine heads into out (int64, HEAD_NAMES order), each legal under the masks."""
        masks = percept.masks.tolist()
        yaw_i = _nearest_legal(YAW_STEPS, self.turn_deg, masks, sp.HEAD_OFFSETS[sp.H_GUN_YAW])
        pitch_i = _nearest_legal(PITCH_STEPS, self.pitch_deg, masks, sp.HEAD_OFFSETS[sp.H_GUN_PITCH])
        out[sp.H_FIRE] = _legal(masks, sp.H_FIRE, 1 if self.fire else 0)
        out[sp.H_GUN_YAW] = yaw_i
        out[sp.H_GUN_PITCH] = pitch_i
        if self.heading_deg is None or self.move == sp.MOVE_STILL:
            motion, move = sp.MOTION_NONE, sp.MOVE_STILL
            steering.idle()
        else:
            motion = steering.motion(percept, self.heading_deg, self.goal_m, YAW_STEPS[yaw_i])
            move = self.move
        out[sp.H_MOVE_TYPE] = _legal(masks, sp.H_MOVE_TYPE, move)
        out[sp.H_PATH_TYPE] = _legal(masks, sp.H_PATH_TYPE, self.path)
        out[sp.H_MOTION] = _legal(masks, sp.H_MOTION, motion)
        out[sp.H_POSTURE] = _legal(masks, sp.H_POSTURE, self.posture)
        out[sp.H_LEAN] = _legal(masks, sp.H_LEAN, self.lean)
        out[sp.H_SPECIAL] = _legal(masks, sp.H_SPECIAL, self.special)
        return out


def _legal(masks: list, head: int, value: int) -> int:
    off = sp.HEAD_OFFSETS[head]
    if masks[off + value]:
        return value
    prefer = _FALLBACK.get(head, ())
    if isinstance(prefer, dict):
        prefer = prefer.get(value, ())
    for v in prefer:
        if masks[off + v]:
            return v
    for v in range(sp.HEAD_SIZES[head]):
        if masks[off + v]:
            return v
    return value  # no legal value (the env never masks a whole head): keep the wish


def _nearest_legal(deltas: tuple[float, ...], want: float, masks: list, off: int) -> int:
    best, best_err = -1, math.inf
    for i, d in enumerate(deltas):
        err = abs(d - want)
        if masks[off + i] and err < best_err:
            best, best_err = i, err
    if best < 0:  # no legal step (the env never masks them all): the nearest one
        best = min(range(len(deltas)), key=lambda i: abs(deltas[i] - want))
    return best
