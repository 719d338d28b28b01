"""Top-down RGB picture of a match: the map, both agents, their view cones, shots and navmesh paths."""

from __future__ import annotations

import math

import numpy as np

from envs import spaces as sp
from envs.arena_map import ArenaMap
from envs.sim import S_ALIVE, S_NAV_I, S_NAV_N, S_NAV_RUNNING, S_X, S_Y, S_YAW, ArenaCore

PIXELS_PER_METRE_MAX = 2.0
MAX_WIDTH_PX = 1200
AGENT_COLOURS = np.array([[40, 110, 230], [220, 50, 40]], np.uint8)
SHOT_COLOUR = np.array([255, 220, 40], np.uint8)
PATH_COLOURS = np.array([[120, 200, 255], [255, 150, 200]], np.uint8)  # each agent's navmesh path, lighter
# One colour per obstacle kind, OBSTACLE_KINDS order.
KIND_COLOURS = np.array([
    [0, 0, 0],  # open ground (unused: the ground is shaded by height)
    [120, 100, 90],  # building
    [150, 150, 150],  # wall
    [190, 170, 120],  # low wall
    [160, 120, 70],  # fence
    [170, 120, 60],  # crate
    [110, 110, 120],  # rock
    [40, 120, 50],  # tree
], np.uint8)
assert len(KIND_COLOURS) == len(sp.OBSTACLE_KINDS) + 1
ROOM_COLOUR = np.array([205, 185, 160], np.uint8)  # the floor under a roof: rooms seen through it

_background_cache: dict[int, tuple[np.ndarray, float]] = {}


def map_picture(m: ArenaMap, scale: float) -> np.ndarray:
    """The map from above at ``scale`` pixels per metre, (H, W, 3) uint8, north up: ground shaded by
    height, obstacles coloured by kind (KIND_COLOURS), the floor under roofs in ROOM_COLOUR (the roof
    left off, so that rooms show)."""
    w_px, h_px = max(int(m.width * scale), 1), max(int(m.height * scale), 1)
    # nearest-cell sampling, y flipped so north is up
    xs = np.minimum(((np.arange(w_px) + 0.5) / scale / m.cell_size).astype(int), m.kind.shape[1] - 1)
    ys = np.minimum(((np.arange(h_px)[::-1] + 0.5) / scale / m.cell_size).astype(int), m.kind.shape[0] - 1)
    kind = m.kind[np.ix_(ys, xs)]
    ground = m.ground[np.ix_(ys, xs)]
    g = (ground - ground.min()) / max(float(np.ptp(ground)), 1e-6)
    img = np.empty((h_px, w_px, 3), np.uint8)
    img[..., 0] = (150 + 40 * g).astype(np.uint8)
    img[..., 1] = (175 + 40 * g).astype(np.uint8)
    img[..., 2] = (120 + 30 * g).astype(np.uint8)
    under = m.ceiling[0][np.ix_(ys, xs)] - ground
    img[under < 4.0] = ROOM_COLOUR  # a room's roof (map_stats.ROOM_ROOF_M); higher ones are canopy
    canopy = (under >= 4.0) & np.isfinite(under)
    img[canopy] = (img[canopy] * 0.6 + np.array([25, 90, 30]) * 0.4).astype(np.uint8)
    solid = kind > 0
    img[solid] = KIND_COLOURS[kind[solid]]
    return img


def _background(core: ArenaCore) -> tuple[np.ndarray, float]:
    key = id(core.map)
    if key not in _background_cache:
        m = core.map
        scale = min(PIXELS_PER_METRE_MAX, MAX_WIDTH_PX / m.width)
        _background_cache.clear()
        _background_cache[key] = (map_picture(m, scale), scale)
    return _background_cache[key]


def _draw_line(img, scale, x0, y0, x1, y1, colour, width=1):
    h_px, w_px = img.shape[:2]
    n = int(max(abs(x1 - x0), abs(y1 - y0)) * scale) + 2
    xs = np.linspace(x0, x1, n) * scale
    ys = h_px - 1 - np.linspace(y0, y1, n) * scale
    for ox in range(-(width // 2), width // 2 + 1):
        for oy in range(-(width // 2), width // 2 + 1):
            px, py = (xs + ox).astype(int), (ys + oy).astype(int)
            ok = (px >= 0) & (px < w_px) & (py >= 0) & (py < h_px)
            img[py[ok], px[ok]] = colour


def _draw_disc(img, scale, x, y, radius_px, colour):
    h_px, w_px = img.shape[:2]
    cx, cy = x * scale, h_px - 1 - y * scale
    r = int(math.ceil(radius_px))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    keep = xx ** 2 + yy ** 2 <= radius_px ** 2
    px, py = (cx + xx[keep]).astype(int), (cy + yy[keep]).astype(int)
    ok = (px >= 0) & (px < w_px) & (py >= 0) & (py < h_px)
    img[py[ok], px[ok]] = colour


def render_top_down(core: ArenaCore) -> np.ndarray:
    """An (H, W, 3) uint8 picture, north up."""
    background, scale = _background(core)
    img = background.copy()
    st = core.state
    fov = math.radians(core.config.view_fov_deg)
    cone = min(40.0, core.config.view_range)
    for a in range(2):
        x, y, yaw = st[a, S_X], st[a, S_Y], st[a, S_YAW]
        colour = AGENT_COLOURS[a] if st[a, S_ALIVE] > 0 else np.array([60, 60, 60], np.uint8)
        for side in (-0.5, 0.5):
            ang = yaw + side * fov
            _draw_line(img, scale, x, y, x + cone * math.cos(ang), y + cone * math.sin(ang), colour // 2 + 100)
        if st[a, S_NAV_RUNNING] > 0:
            # the rest of the path being followed: from the agent through the corners still ahead
            px, py = x, y
            for cx, cy in core.nav_path[a, int(st[a, S_NAV_I]):int(st[a, S_NAV_N])]:
                _draw_line(img, scale, px, py, cx, cy, PATH_COLOURS[a], width=2)
                px, py = cx, cy
            _draw_disc(img, scale, px, py, max(3.0, scale), PATH_COLOURS[a])
        _draw_line(img, scale, x, y, x + 6 * math.cos(yaw), y + 6 * math.sin(yaw), colour, width=3)
        for shot in core.shots[a, : core.n_shots[a]]:
            _draw_line(img, scale, shot[0], shot[1], shot[3], shot[4], SHOT_COLOUR)
        _draw_disc(img, scale, x, y, max(5.0, 1.5 * scale), colour)
    return img
