"""Shared fixtures: small arenas built in code, so each test sees exactly the
geometry it is about."""

from __future__ import annotations

import math
import os

# One torch (and BLAS) thread per test process: on 2 cores more threads make everything slower. Set
# before torch is imported; subprocesses the tests start inherit it.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest

from envs import parallel_env
from envs.arena_map import ArenaMap
from envs.spaces import OBSTACLE_KINDS

SMALL = dict(map_size=(200.0, 160.0), max_steps=300)


def kind(name: str) -> int:
    return 1 + OBSTACLE_KINDS.index(name)


def box(kind_name: str, cx: float, cy: float, half_length: float, half_width: float, height: float,
        yaw: float = 0.0) -> list[float]:
    return [kind(kind_name), cx, cy, half_length, half_width, yaw, height]


def flat_map(obstacles: list[list[float]] = (), width: float = 100.0, height: float = 80.0) -> ArenaMap:
    cs = 0.5
    ground = np.zeros((int(height / cs), int(width / cs)), np.float32)
    return ArenaMap.from_arrays(width, height, cs, ground, np.array(obstacles, np.float32).reshape(-1, 7))


def scenario(arena_map: ArenaMap, **overrides):
    """A reset env on a hand-made map; place agents with env.core.place."""
    env = parallel_env(arena_map=arena_map, **overrides)
    # in far corners, facing away from each other: nobody has seen anybody yet
    corners = [(2.0, 2.0, -0.75 * math.pi), (arena_map.width - 2.0, arena_map.height - 2.0, 0.25 * math.pi)]
    env.reset(seed=0, options={"region": 0, "spawn": corners})
    return env


def face(env, a: int, b: int, part_height: float = 1.2) -> None:
    """Point agent a's view and barrel exactly at a height above b's feet."""
    from envs.sim import S_POSTURE, S_X, S_Y, S_Z, eye_position
    st = env.core.state
    ex, ey, ez = eye_position(st, a)
    dx, dy = st[b, S_X] - ex, st[b, S_Y] - ey
    dz = st[b, S_Z] + part_height - ez
    yaw = math.atan2(dy, dx)
    pitch = math.atan2(dz, math.hypot(dx, dy))
    env.core.place(a, st[a, S_X], st[a, S_Y], yaw=yaw, pitch=pitch, posture=int(st[a, S_POSTURE]))


@pytest.fixture
def small_env():
    env = parallel_env(**SMALL)
    env.reset(seed=0)
    return env
