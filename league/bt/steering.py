"""Local steering round obstacles from the lidar ring, a small Bug2.

Go straight at the goal while the way is open. When it is blocked, follow
the obstacle on one side until the way to the goal is open again *and* the
agent is nearer the goal than where it met the obstacle (leaving earlier
sends it back into the same dead end). An obstacle met again soon after is
followed on the same side, so a corner does not turn the agent round. When a
side takes too long, or the agent makes no headway, it follows the other
side for twice as long, and so on. A direction the last move was stopped in
counts as closed whatever the lidar says (the lidar grazes corners that the
agent's body does not pass).

The navmesh, once the env has it, takes over whole paths; this only has to
get round what is in front.
"""

from __future__ import annotations

import math

import numpy as np

from envs import spaces as sp
from league.bt.percept import RAY_DEG, Percept

MOTION_DEG = sp.MOTION_ANGLES_DEG
NUM_MOTIONS = len(MOTION_DEG)
STEP_DEG = 360.0 / NUM_MOTIONS
# A direction is open when the lidar sees nothing this near (or nothing before the goal).
OPEN_M = 2.0
# Leave an obstacle for the goal only this much nearer the goal than where it was met.
PROGRESS_M = 1.0
# Follow one side of an obstacle this long at first, then the other side twice as long, ...
FOLLOW_S = 8.0
# An obstacle met within this long of leaving the last one is followed on the same side.
SAME_SIDE_S = 3.0
# Moving less than STUCK_M in STUCK_S while trying to move is no headway.
STUCK_M = 0.5
STUCK_S = 1.0


class Steering:
    """The motion value for a wanted heading, with the obstacle-following state it keeps."""

    def __init__(self, decision_hz: float, rng: np.random.Generator):
        self.rng = rng
        self.follow_ticks = int(FOLLOW_S * decision_hz)
        self.same_side_ticks = int(SAME_SIDE_S * decision_hz)
        self.side = 0  # 0: heading straight; +1: turning left (counter-clockwise) round an obstacle; -1: right
        self.follow_left = 0  # ticks until the side is switched
        self.follow_budget = 0  # ticks the current side was given
        self.met_at_m = 0.0  # distance to the goal where the obstacle was met
        self.last_side = 0  # the side of the last obstacle followed
        self.since_follow = 0  # ticks since the last obstacle was left
        self.last_motion_deg: float | None = None  # the last move's direction in the current view frame
        # odometry of the last STUCK_S of moving (world-frame metres, relative)
        self.odometry = np.zeros((int(STUCK_S * decision_hz), 2))
        self.odometry_at = 0
        self.moving_ticks = 0

    def motion(self, p: Percept, heading_deg: float, goal_m: float, yaw_delta_deg: float) -> int:
        """Motion value (relative to the view after a turn of yaw_delta_deg) for heading_deg and a goal
        goal_m away (both in the view frame before the turn)."""
        clearance = p.ray_clearance()
        need = min(OPEN_M, goal_m)
        stopped = self.last_motion_deg if p.blocked else None
        no_headway = self._no_headway(p)

        def open_(m: int) -> bool:
            frame_deg = MOTION_DEG[m] + yaw_delta_deg  # candidate m's direction in the current frame
            if stopped is not None and abs((frame_deg - stopped + 180.0) % 360.0 - 180.0) < 0.5 * STEP_DEG:
                return False
            return clearance[int(round(frame_deg / RAY_DEG)) % clearance.shape[0]] >= need

        m0 = int(round((heading_deg - yaw_delta_deg) / STEP_DEG)) % NUM_MOTIONS
        if self.side != 0 and open_(m0) and goal_m < self.met_at_m - PROGRESS_M:
            self.last_side, self.side, self.since_follow = self.side, 0, 0
        chosen = m0
        if self.side == 0:
            self.since_follow += 1
            if not open_(m0):
                self._meet_obstacle(open_, m0, goal_m)
        if self.side != 0:
            self.follow_left -= 1
            if self.follow_left <= 0 or no_headway:
                self.side = -self.side
                self.follow_budget *= 2
                self.follow_left = self.follow_budget
                self.odometry_at = self.moving_ticks = 0
            chosen = next((m for m in ((m0 + self.side * k) % NUM_MOTIONS for k in range(1, NUM_MOTIONS))
                           if open_(m)), m0)
        self.last_motion_deg = MOTION_DEG[chosen]
        return chosen

    def idle(self) -> None:
        """No move this tick: forget the obstacle being followed."""
        self.side = self.last_side = 0
        self.last_motion_deg = None
        self.moving_ticks = 0

    def _meet_obstacle(self, open_, m0: int, goal_m: float) -> None:
        left = next((k for k in range(1, NUM_MOTIONS // 2 + 1) if open_((m0 + k) % NUM_MOTIONS)), None)
        right = next((k for k in range(1, NUM_MOTIONS // 2 + 1) if open_((m0 - k) % NUM_MOTIONS)), None)
        if left is None and right is None:
            return
        if self.last_side != 0 and self.since_follow <= self.same_side_ticks:
            self.side = self.last_side
        elif right is None or (left is not None and (left < right or (left == right and self.rng.random() < 0.5))):
            self.side = 1
        else:
            self.side = -1
        self.follow_left = self.follow_budget = self.follow_ticks
        self.met_at_m = goal_m

    def _no_headway(self, p: Percept) -> bool:
        """Record the last move; True when a full window of moving went less than STUCK_M."""
        n = self.odometry.shape[0]
        prev = self.odometry[(self.odometry_at - 1) % n]
        dx, dy = p.local_to_world(p.displacement[0], p.displacement[1])
        here = (prev[0] + dx, prev[1] + dy)
        oldest = self.odometry[self.odometry_at % n].copy()
        self.odometry[self.odometry_at % n] = here
        self.odometry_at += 1
        self.moving_ticks += 1
        return self.moving_ticks > n and math.hypot(here[0] - oldest[0], here[1] - oldest[1]) < STUCK_M
