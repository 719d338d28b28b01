"""Depth image and lidar against an independent brute-force ray march.

The reference marches each ray in 1 cm steps over the same height grid and
stops at the first point below a column's top. It is written here, apart from
the kernel (envs/raycast.py), so that the two cannot share a mistake. Scenes
are random poses on the paper's default map, with its relief and obstacles.
"""

import math

import numpy as np
import pytest
from numba import njit

from envs import sim
from envs import spaces as sp
from envs.parallel_env import parallel_env

STEP_M = 0.01
SCENES = 24


@njit(cache=True)
def _march(top, cs, x, y, z, dx, dy, slope, max_d):
    """Horizontal distance to the first 1 cm sample at or below a column's top
    along (x, y, z) + s (dx, dy, slope), or -1 when none within max_d or the map."""
    ny, nx = top.shape
    n = int(max_d / STEP_M)
    for i in range(n + 1):
        s = i * STEP_M
        ix, iy = int(math.floor((x + dx * s) / cs)), int(math.floor((y + dy * s) / cs))
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
            return -1.0
        if top[iy, ix] >= z + slope * s:
            return s
    return -1.0


@njit(cache=True)
def _reference_depth(top, cs, ex, ey, ez, yaw, pitch, vfov, hfov, depth_range, out):
    rows, cols = out.shape
    for c in range(cols):
        # column c looks at this angle left of the view, the image's left edge first
        a = yaw + 0.5 * hfov * (1.0 - (2.0 * c + 1.0) / cols)
        dx, dy = math.cos(a), math.sin(a)
        for r in range(rows):
            elev = pitch + 0.5 * vfov - (r + 0.5) * vfov / rows
            s = _march(top, cs, ex, ey, ez, dx, dy, math.tan(elev), depth_range)
            out[r, c] = depth_range if s < 0 else min(s / math.cos(elev), depth_range)


@njit(cache=True)
def _reference_lidar(top, cs, x, y, z, yaw, lidar_range, out):
    for i in range(out.shape[0]):
        a = yaw + 2.0 * math.pi * i / out.shape[0]
        s = _march(top, cs, x, y, z, math.cos(a), math.sin(a), 0.0, lidar_range)
        out[i] = lidar_range if s < 0 else s


@pytest.fixture(scope="module")
def scenes():
    """(kernel depth, reference depth, kernel lidar, reference lidar) over random standing poses."""
    env = parallel_env()
    env.reset(seed=0)
    core, cfg = env.core, env.config
    top, cs = core.map.top, core.cell_size
    rng = np.random.default_rng(7)
    out = []
    while len(out) < SCENES:
        x, y = rng.uniform(5, core.map.width - 5), rng.uniform(5, core.map.height - 5)
        try:
            core.place(0, x, y, yaw=rng.uniform(-math.pi, math.pi), pitch=math.radians(rng.uniform(-8, 8)))
        except ValueError:
            continue  # inside an obstacle
        core.state[1, sim.S_ALIVE] = 0.0  # nobody else in the picture
        core._observe()
        st = core.state
        ex, ey, ez = sim.eye_position(st, 0)
        ref_depth = np.zeros(sp.DEPTH_SHAPE)
        _reference_depth(top, cs, ex, ey, ez, st[0, sim.S_YAW], st[0, sim.S_PITCH], math.radians(cfg.depth_vfov_deg),
                         math.radians(cfg.view_fov_deg), cfg.depth_range, ref_depth)
        ref_lidar = np.zeros(sp.LIDAR_RAYS)
        _reference_lidar(top, cs, st[0, sim.S_X], st[0, sim.S_Y], st[0, sim.S_Z] + sim.STEP_LIFT_LIDAR,
                         st[0, sim.S_YAW], cfg.lidar_range, ref_lidar)
        out.append((core.depth[0] * cfg.depth_range, ref_depth, core.lidar[0, :, 0] * cfg.lidar_range, ref_lidar))
    return cfg, out


def test_lidar_matches_the_brute_force_march_out_to_its_range(scenes):
    cfg, out = scenes
    got = np.concatenate([s[2] for s in out])
    ref = np.concatenate([s[3] for s in out])
    assert np.mean(np.abs(got - ref) <= 0.5) >= 0.95
    open_rays = ref >= cfg.lidar_range
    assert open_rays.sum() > 50  # the scenes do hold rays that hit nothing
    assert np.mean(got[open_rays] < cfg.lidar_range - 0.5) <= 0.01  # no false hits
    assert np.all(got <= ref + 0.05)  # never through a wall


def test_depth_matches_the_brute_force_march_out_to_its_range(scenes):
    cfg, out = scenes
    got = np.concatenate([s[0].ravel() for s in out])
    ref = np.concatenate([s[1].ravel() for s in out])
    far = (ref > 48.0) & (ref < cfg.depth_range)
    assert far.sum() > 100  # the far range is in the sample
    close = np.abs(got - ref) <= 0.02 * ref + STEP_M
    assert close.mean() >= 0.95 and close[far].mean() >= 0.95
    sky = ref >= cfg.depth_range
    assert sky.sum() > 1000
    assert np.mean(got[sky] < 0.98 * cfg.depth_range) <= 0.01  # open sky reads open
    assert np.all(got <= ref * 1.02 + 2 * STEP_M)  # never through a wall
