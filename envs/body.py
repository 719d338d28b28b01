"""Bodies in the world: ground height, where a body fits, the eye, the body
parts and their surface points, and rays against them."""

from __future__ import annotations

import math

from numba import njit

from envs import spaces as sp
from envs.layout import *  # noqa: F403 (the state layout is every kernel's vocabulary)
from envs.raycast import line_of_sight, ray_disc


@njit(cache=True, inline="always")
def _clip(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True, inline="always")
def _wrap(a):
    """Angle in (-pi, pi]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def ground_at(ground, cs, x, y):
    """Bilinear ground height between cell centres."""
    ny, nx = ground.shape
    gx = _clip(x / cs - 0.5, 0.0, nx - 1.000001)
    gy = _clip(y / cs - 0.5, 0.0, ny - 1.000001)
    ix, iy = int(gx), int(gy)
    fx, fy = gx - ix, gy - iy
    ix1, iy1 = min(ix + 1, nx - 1), min(iy + 1, ny - 1)
    g0 = ground[iy, ix] * (1 - fx) + ground[iy, ix1] * fx
    g1 = ground[iy1, ix] * (1 - fx) + ground[iy1, ix1] * fx
    return g0 * (1 - fy) + g1 * fy


@njit(cache=True, inline="always")
def _blocked_at(blocked, cs, x, y):
    ny, nx = blocked.shape
    ix, iy = int(math.floor(x / cs)), int(math.floor(y / cs))
    if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
        return True
    return blocked[iy, ix]


@njit(cache=True)
def body_fits(blocked, cs, x, y, yaw, posture):
    """Whether a body of this posture may lie at (x, y) facing yaw. Upright,
    the body is its centre (the blocked grid keeps it AGENT_RADIUS from
    obstacles); prone, it is a capsule along the view from the legs to the
    head, every point of its axis kept as clear as a centre."""
    if posture != ST_PRONE:
        return not _blocked_at(blocked, cs, x, y)
    c, s = math.cos(yaw), math.sin(yaw)
    for o in PRONE_AXIS:
        if _blocked_at(blocked, cs, x + c * o, y + s * o):
            return False
    return True


@njit(cache=True)
def eye_position(st, a):
    """(x, y, z) of agent a's eye."""
    p = int(st[a, S_POSTURE])
    yaw = st[a, S_YAW]
    x, y = st[a, S_X], st[a, S_Y]
    lean = st[a, S_LEAN]
    if lean != 0 and p != ST_PRONE:
        side = LEAN_OFFSET if lean == sp.LEAN_LEFT else -LEAN_OFFSET
        x += -math.sin(yaw) * side
        y += math.cos(yaw) * side
    if p == ST_PRONE:
        x += math.cos(yaw) * PARTS[ST_PRONE, PART_HEAD, 3]
        y += math.sin(yaw) * PARTS[ST_PRONE, PART_HEAD, 3]
    return x, y, st[a, S_Z] + EYE_HEIGHT[p]


@njit(cache=True)
def body_parts(st, b, out):
    """Write agent b's parts into out[part] = (cx, cy, z0, z1, radius)."""
    p = int(st[b, S_POSTURE])
    yaw = st[b, S_YAW]
    fx, fy = math.cos(yaw), math.sin(yaw)
    lean = st[b, S_LEAN]
    side = 0.0
    if lean != 0 and p != ST_PRONE:
        side = LEAN_OFFSET if lean == sp.LEAN_LEFT else -LEAN_OFFSET
    for k in range(3):
        off = PARTS[p, k, 3]
        s = side if k != PART_LEGS else 0.0
        out[k, 0] = st[b, S_X] + fx * off - fy * s
        out[k, 1] = st[b, S_Y] + fy * off + fx * s
        out[k, 2] = st[b, S_Z] + PARTS[p, k, 0]
        out[k, 3] = st[b, S_Z] + PARTS[p, k, 1]
        out[k, 4] = PARTS[p, k, 2]


PART_POINTS = 5  # surface points per body part that visibility traces to


@njit(cache=True)
def part_point(parts, k, ex, ey, i):
    """Surface point i (0..PART_POINTS-1) of body part k as seen from an eye at (ex, ey): the near face at mid
    height, the left and right silhouette at mid height, and the near rim of the top and of the bottom.
    Tracing only the centre missed a part that showed an edge round cover; visibility and the spawn check
    trace to these same points, so "hidden" at spawn and "not visible" in the observation agree."""
    cx, cy, z0, z1, r = parts[k, 0], parts[k, 1], parts[k, 2], parts[k, 3], parts[k, 4]
    ux, uy = ex - cx, ey - cy
    n = math.sqrt(ux * ux + uy * uy)
    if n < 1e-6:
        ux, uy = 1.0, 0.0
    else:
        ux, uy = ux / n, uy / n
    zm = 0.5 * (z0 + z1)
    if i == 0:
        return cx + ux * r, cy + uy * r, zm
    if i == 1:
        return cx - uy * r, cy + ux * r, zm
    if i == 2:
        return cx + uy * r, cy - ux * r, zm
    if i == 3:
        return cx + ux * r, cy + uy * r, z1
    # 5 cm up: the legs' bottom is on the ground, which the height grid may hold a little higher
    return cx + ux * r, cy + uy * r, z0 + 0.05


@njit(cache=True)
def part_in_sight(top, ceiling, cs, ex, ey, ez, parts, k):
    """Some surface point of body part k is in line of sight from the eye."""
    for i in range(PART_POINTS):
        px, py, pz = part_point(parts, k, ex, ey, i)
        if line_of_sight(top, ceiling, cs, ex, ey, ez, px, py, pz):
            return True
    return False


@njit(cache=True)
def ray_body(parts, ox, oy, oz, dx, dy, dz):
    """First body part a 3-D unit ray hits: (distance, part) or (inf, -1).

    Each part is a vertical cylinder; the ray meets it where its horizontal
    projection enters the disc, or at the cylinder's cap height inside it."""
    horiz = math.sqrt(dx * dx + dy * dy)
    best_t, best_k = math.inf, -1
    if horiz < 1e-9:
        return best_t, best_k
    hx, hy = dx / horiz, dy / horiz
    for k in range(3):
        cx, cy, z0, z1, r = parts[k, 0], parts[k, 1], parts[k, 2], parts[k, 3], parts[k, 4]
        th = ray_disc(ox, oy, hx, hy, cx, cy, r)
        if th < 0.0:
            continue
        # horizontal exit distance
        ex, ey = cx - ox, cy - oy
        along = ex * hx + ey * hy
        perp2 = max(ex * ex + ey * ey - along * along, 0.0)
        th_out = along + math.sqrt(max(r * r - perp2, 0.0))
        t_in, t_out = th / horiz, th_out / horiz
        z_in, z_out = oz + dz * t_in, oz + dz * t_out
        if z0 <= z_in <= z1:
            t_hit = t_in
        elif min(z_in, z_out) <= z1 and max(z_in, z_out) >= z0:
            # enters through a cap
            z_cap = z1 if z_in > z1 else z0
            t_hit = (z_cap - oz) / dz if dz != 0.0 else t_in
        else:
            continue
        if t_hit < best_t:
            best_t, best_k = t_hit, k
    return best_t, best_k


@njit(cache=True, inline="always")
def _local(yaw, vx, vy):
    c, s = math.cos(yaw), math.sin(yaw)
    return vx * c + vy * s, -vx * s + vy * c


@njit(cache=True)
def _edge_distance(x, y, dx, dy, w, h):
    """Distance from (x, y) along the unit direction to the map's edge."""
    t = math.inf
    if dx > 1e-9:
        t = min(t, (w - x) / dx)
    elif dx < -1e-9:
        t = min(t, -x / dx)
    if dy > 1e-9:
        t = min(t, (h - y) / dy)
    elif dy < -1e-9:
        t = min(t, -y / dy)
    return max(t, 0.0)


BODY_SEPARATION = 1.0  # metres between the two agents' centres that a move may not close below


@njit(cache=True, inline="always")
def _into_other_body(st, a, nx, ny):
    """Moving a to (nx, ny) would bring it closer to the other agent than BODY_SEPARATION, and closer than
    it is now (so two agents placed closer than that can still move apart)."""
    b = 1 - a
    if st[b, S_ALIVE] == 0:
        return False
    d_new = (nx - st[b, S_X]) ** 2 + (ny - st[b, S_Y]) ** 2
    d_now = (st[a, S_X] - st[b, S_X]) ** 2 + (st[a, S_Y] - st[b, S_Y]) ** 2
    return d_new < BODY_SEPARATION ** 2 and d_new < d_now
