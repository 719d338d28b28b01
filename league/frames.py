"""Pictures of a replay: the camera that follows the fight, and frames for videos.

    from league.frames import FrameRenderer
    renderer = FrameRenderer(replay, arena_map, size=(1280, 720))
    image = renderer.frame(t)           # (720, 1280, 3) uint8

Drawn with Pillow's ``ImageDraw`` straight onto a crop of the map picture
(``envs.render.map_picture``): faster than a matplotlib figure per frame by
an order of magnitude (``benchmarks/render.py``). ``camera_track`` is shared
with the browser viewer (``league.viewer``), so a video and the page frame a
match the same way.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from envs import spaces as sp
from envs.arena_map import ArenaMap
from envs.render import AGENT_COLOURS, KIND_COLOURS, PATH_COLOURS, SHOT_COLOUR, map_picture
from envs.sim import PART_HEAD, PART_LEGS, PARTS, ST_PRONE
from league.replay import Replay

HIT_COLOUR = (255, 40, 200)
DEAD_COLOUR = (70, 70, 70)
CONE_RANGE_M = 40.0  # the view cone is drawn this far; the agent sees up to view_range
MIN_VIEW_M = 50.0  # the follow camera shows at least this many metres across
CAMERA_MARGIN_M = 15.0  # and this much round both agents
MIN_MARGIN_M = 3.0  # ... and, however fast they part, never less than this
CAMERA_SMOOTHING = 0.08  # per frame, forward and backward (no lag): the camera glides instead of jumping
TRACER_FRAMES = 3  # a tracer fades over this many frames, a hit marker over twice as many
POSTURE_NAMES = ("stand", "crouch", "prone")
LEAN_NAMES = sp.HEADS[sp.H_LEAN].values
BACKDROP = (40, 44, 52)


def whole_map_view(width_m: float, height_m: float, aspect: float) -> tuple[float, float, float]:
    """Centre x, y and width in metres of a view that shows the whole map with a small border."""
    w = max(width_m, height_m * aspect) * 1.04
    return width_m / 2, height_m / 2, w


def camera_track(replay: Replay, aspect: float) -> np.ndarray:
    """(T + 1, 3) per frame: centre x, y and view width in metres of a camera that keeps both agents in
    sight, cropped close and zooming out as they part; smoothed both ways in time so it does not lag."""
    x, y = replay.agents[..., replay.field("x")], replay.agents[..., replay.field("y")]
    w_m, h_m = replay.meta["map"]["size"]
    widest = whole_map_view(w_m, h_m, aspect)[2]
    width = np.maximum(np.abs(x[:, 0] - x[:, 1]), np.abs(y[:, 0] - y[:, 1]) * aspect) + 2 * CAMERA_MARGIN_M * aspect
    track = np.stack([(x[:, 0] + x[:, 1]) / 2, (y[:, 0] + y[:, 1]) / 2, np.log(np.clip(width, MIN_VIEW_M, widest))], 1)
    for order in (slice(None), slice(None, None, -1)):
        view = track[order]
        for t in range(1, len(view)):
            view[t] += (1.0 - CAMERA_SMOOTHING) * (view[t - 1] - view[t])
    # smoothing may lag a sudden parting: never narrower than what keeps both agents in the frame
    reach = np.maximum(np.abs(x - track[:, :1]).max(1), np.abs(y - track[:, 1:2]).max(1) * aspect)
    track[:, 2] = np.minimum(np.maximum(np.exp(track[:, 2]), 2 * reach + 2 * MIN_MARGIN_M * aspect), widest)
    return track


@lru_cache(maxsize=4)
def _font(size: int, bold: bool = False) -> ImageFont.FreeTypeFont:
    import matplotlib  # ships DejaVu, so the frames look the same on every machine

    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / name), size)


def _rgba(colour, alpha: int) -> tuple[int, int, int, int]:
    return (int(colour[0]), int(colour[1]), int(colour[2]), alpha)


def clock(seconds: float) -> str:
    return f"{int(seconds // 60):02d}:{seconds % 60:04.1f}"


def heads_text(action: np.ndarray) -> list[str]:
    """The nine heads chosen, as three short lines of value names."""
    names = [sp.HEADS[h].values[int(v)] for h, v in enumerate(action)]
    return [f"fire {names[0]}  {names[1]}  {names[2]}",
            f"{names[3]}  {names[4]}  {names[5]}",
            f"posture {names[6]}  lean {names[7]}  {names[8]}"]


def stance_text(st: np.ndarray, f: dict[str, int]) -> str:
    """Posture, lean, ADS and sight of one agent's frame row, e.g. "crouch  lean left  ADS  sees the enemy"."""
    if st[f["alive"]] <= 0:
        return "dead"
    words = ["in the air" if st[f["airborne"]] > 0 else POSTURE_NAMES[int(st[f["posture"]])]]
    if int(st[f["lean"]]):
        words.append(f"lean {LEAN_NAMES[int(st[f['lean']])]}")
    if st[f["ads"]] > 0:
        words.append("ADS")
    if st[f["sees_other"]] > 0:
        words.append("sees the enemy")
    return "  ".join(words)


class FrameRenderer:
    """Frames of one replay at a given size; ``view="follow"`` (the camera track) or ``"map"`` (all of it)."""

    def __init__(self, replay: Replay, arena_map: ArenaMap, size: tuple[int, int] = (1280, 720),
                 view: str = "follow"):
        if view not in ("follow", "map"):
            raise ValueError(f"view={view!r}, expected 'follow' or 'map'")
        self.replay = replay
        self.width, self.height = size
        aspect = self.width / self.height
        self.unit = self.height / 720  # every size below is in pixels of a 720-line frame
        self.map_w, self.map_h = arena_map.width, arena_map.height
        # the map at one pixel per cell, with a border wide enough for the whole-map view
        self.px_per_m = 1.0 / arena_map.cell_size
        cx, cy, widest = whole_map_view(self.map_w, self.map_h, aspect)
        self.pad_x = math.ceil(max(widest - self.map_w, 0) / 2 + 5) * self.px_per_m
        self.pad_y = math.ceil(max(widest / aspect - self.map_h, 0) / 2 + 5) * self.px_per_m
        picture = map_picture(arena_map, self.px_per_m)
        canvas = np.empty((picture.shape[0] + 2 * int(self.pad_y), picture.shape[1] + 2 * int(self.pad_x), 3),
                          np.uint8)
        canvas[:] = BACKDROP
        canvas[int(self.pad_y):int(self.pad_y) + picture.shape[0], int(self.pad_x):int(self.pad_x) + picture.shape[1]] = picture
        self.background = Image.fromarray(canvas)
        if view == "follow":
            self.camera = camera_track(replay, aspect)
        else:
            self.camera = np.tile([cx, cy, widest], (replay.steps + 1, 1))
        self.f = {name: replay.field(name) for name in
                  ("x", "y", "yaw", "posture", "airborne", "lean", "ads", "health", "mag", "reserve",
                   "reload_left", "alive", "sees_other")}
        cfg = replay.meta["config"]
        self.fov = math.radians(cfg["view_fov_deg"])
        self.max_health = float(cfg["combatant"]["max_health"])
        self.duration = cfg["max_steps"] / cfg["decision_hz"]
        levels = int(replay.meta["depth_levels"])
        ramp = np.linspace(1.0, 0.0, levels + 1) ** 1.5  # near bright, far dark
        self.depth_lut = np.zeros((256, 3), np.uint8)
        self.depth_lut[: levels + 1] = (np.stack([ramp * 255, ramp * 235 + 20, ramp * 180 + 60], 1)).astype(np.uint8)

    # -- geometry ----------------------------------------------------------------

    def _view(self, t: int):
        cx, cy, w_m = self.camera[t]
        h_m = w_m * self.height / self.width
        # keep the view on the padded picture
        lo_x, hi_x = -self.pad_x / self.px_per_m + w_m / 2, self.map_w + self.pad_x / self.px_per_m - w_m / 2
        lo_y, hi_y = -self.pad_y / self.px_per_m + h_m / 2, self.map_h + self.pad_y / self.px_per_m - h_m / 2
        cx = min(max(cx, lo_x), hi_x) if lo_x <= hi_x else self.map_w / 2
        cy = min(max(cy, lo_y), hi_y) if lo_y <= hi_y else self.map_h / 2
        return cx, cy, w_m, h_m

    def to_screen(self, t: int, x, y):
        """Pixel coordinates of world points at frame t."""
        cx, cy, w_m, _ = self._view(t)
        s = self.width / w_m
        return (np.asarray(x) - cx) * s + self.width / 2, self.height / 2 - (np.asarray(y) - cy) * s

    # -- the frame ---------------------------------------------------------------

    def frame(self, t: int) -> np.ndarray:
        """Frame t as an (H, W, 3) uint8 array."""
        cx, cy, w_m, h_m = self._view(t)
        p = self.px_per_m
        box = ((cx - w_m / 2) * p + self.pad_x, (self.map_h - cy - h_m / 2) * p + self.pad_y,
               (cx + w_m / 2) * p + self.pad_x, (self.map_h - cy + h_m / 2) * p + self.pad_y)
        # a view pinned to the picture's edge lands on it up to rounding (the replay's float32 positions),
        # and Pillow refuses a box even a hair outside the picture
        w_px, h_px = self.background.size
        box = (min(max(box[0], 0.0), w_px), min(max(box[1], 0.0), h_px), min(max(box[2], 0.0), w_px),
               min(max(box[3], 0.0), h_px))
        img = self.background.resize((self.width, self.height), Image.NEAREST, box=box)
        draw = ImageDraw.Draw(img, "RGBA")
        scale = self.width / w_m  # pixels per metre
        self._draw_world(draw, t, scale)
        self._draw_hud(img, draw, t, scale)
        return np.asarray(img)

    def _draw_world(self, draw: ImageDraw.ImageDraw, t: int, scale: float) -> None:
        r, f = self.replay, self.f
        st = r.agents[t]
        u = self.unit
        sx, sy = self.to_screen(t, st[:, f["x"]], st[:, f["y"]])
        for a in range(2):
            if st[a, f["alive"]] <= 0:
                continue
            yaw = float(st[a, f["yaw"]])
            angles = yaw + np.linspace(-self.fov / 2, self.fov / 2, 13)
            cone = CONE_RANGE_M * scale
            points = [(sx[a], sy[a])] + list(zip(sx[a] + cone * np.cos(angles), sy[a] - cone * np.sin(angles)))
            draw.polygon(points, fill=_rgba(AGENT_COLOURS[a], 30), outline=_rgba(AGENT_COLOURS[a], 90))
        for a in range(2):  # navmesh paths ahead
            corners = r.path(t, a)
            if len(corners):
                px, py = self.to_screen(t, corners[:, 0], corners[:, 1])
                line = [(sx[a], sy[a])] + list(zip(px, py))
                draw.line(line, fill=_rgba(PATH_COLOURS[a], 230), width=max(2, round(2 * u)))
                d = 4 * u
                draw.ellipse((px[-1] - d, py[-1] - d, px[-1] + d, py[-1] + d), fill=_rgba(PATH_COLOURS[a], 255))
        for a in range(2):  # line of sight
            if st[a, f["sees_other"]] > 0 and st[a, f["alive"]] > 0:
                b = 1 - a
                draw.line([(sx[a], sy[a]), (sx[b], sy[b])], fill=_rgba(AGENT_COLOURS[a], 200),
                          width=max(1, round(1.5 * u)))
        for age in range(2 * TRACER_FRAMES - 1, -1, -1):  # tracers and hits, oldest first
            if t - age < 1:
                continue
            shots = r.shots_at(t - age)
            if not len(shots):
                continue
            ox, oy = self.to_screen(t, shots[:, 2], shots[:, 3])
            ix, iy = self.to_screen(t, shots[:, 5], shots[:, 6])
            fade = 1.0 - age / (2 * TRACER_FRAMES)
            for k in range(len(shots)):
                if age < TRACER_FRAMES:
                    alpha = int(255 * (1.0 - age / TRACER_FRAMES))
                    draw.line([(ox[k], oy[k]), (ix[k], iy[k])], fill=_rgba(SHOT_COLOUR, alpha),
                              width=max(1, round(1.5 * u)))
                if shots[k, 8] >= 0:
                    d = (5 + 3 * age) * u
                    draw.ellipse((ix[k] - d, iy[k] - d, ix[k] + d, iy[k] + d), outline=_rgba(HIT_COLOUR, int(255 * fade)),
                                 width=max(2, round(2 * u)))
        for a in range(2):  # bodies
            self._draw_body(draw, a, sx[a], sy[a], st[a], scale)

    def _draw_body(self, draw, a: int, x: float, y: float, st: np.ndarray, scale: float) -> None:
        f, u = self.f, self.unit
        alive = st[f["alive"]] > 0
        colour = tuple(int(c) for c in AGENT_COLOURS[a]) if alive else DEAD_COLOUR
        yaw = float(st[f["yaw"]])
        c, s = math.cos(yaw), -math.sin(yaw)  # screen y points down
        radius = max(0.45 * scale, 9 * u)
        if not alive:
            d = radius
            draw.line([(x - d, y - d), (x + d, y + d)], fill=colour, width=max(3, round(3 * u)))
            draw.line([(x - d, y + d), (x + d, y - d)], fill=colour, width=max(3, round(3 * u)))
            return
        if int(st[f["posture"]]) == ST_PRONE:  # lying along the view, legs to head
            legs, head = PARTS[ST_PRONE, PART_LEGS, 3], PARTS[ST_PRONE, PART_HEAD, 3]
            reach = max(scale, 8 * u)
            draw.line([(x + legs * c * reach, y + legs * s * reach), (x + head * c * reach, y + head * s * reach)],
                      fill=colour, width=max(round(0.5 * scale), round(8 * u)))
            radius *= 0.6
            draw.ellipse((x - radius, y - radius, x + radius, y + radius), fill=colour, outline=(255, 255, 255))
        else:
            if int(st[f["posture"]]) == 1:
                radius *= 0.8
            draw.ellipse((x - radius, y - radius, x + radius, y + radius), fill=colour, outline=(255, 255, 255),
                         width=max(1, round((3 if st[f["airborne"]] > 0 else 1.5) * u)))
        tip = radius + max(1.2 * scale, 10 * u)
        draw.line([(x + radius * c, y + radius * s), (x + tip * c, y + tip * s)], fill=(255, 255, 255),
                  width=max(2, round(3 * u)))

    # -- overlays ----------------------------------------------------------------

    def _draw_hud(self, img: Image.Image, draw: ImageDraw.ImageDraw, t: int, scale: float) -> None:
        r, u = self.replay, self.unit
        font, bold, small = _font(round(15 * u)), _font(round(16 * u), True), _font(round(13 * u))
        panel_w, line = round(330 * u), round(19 * u)
        for a in range(2):
            x0 = round(10 * u) if a == 0 else self.width - panel_w - round(10 * u)
            y0 = round(10 * u)
            self._draw_panel(draw, a, t, x0, y0, panel_w, line, font, bold, small)
            self._draw_depth(img, draw, a, t, small)
        # the clock, and the outcome under it at the end
        lines = [f"{clock(r.time(t))} / {clock(self.duration)}   step {t}"]
        if t == r.steps:
            lines.append(r.meta["outcome"])
        y = 8 * u
        for k, text in enumerate(lines):
            face = bold if k == 0 else font
            w = draw.textlength(text, font=face)
            x = (self.width - w) / 2
            draw.rectangle((x - 8 * u, y, x + w + 8 * u, y + line + 6 * u), fill=(0, 0, 0, 170))
            draw.text((x, y + 3 * u), text, font=face, fill=(255, 255, 255))
            y += line + 8 * u
        self._draw_scale_bar(draw, scale, small)
        self._draw_legend(draw, small)

    def _draw_panel(self, draw, a, t, x0, y0, w, line, font, bold, small) -> None:
        r, f, u = self.replay, self.f, self.unit
        st = r.agents[t, a]
        colour = tuple(int(c) for c in AGENT_COLOURS[a])
        draw.rectangle((x0, y0, x0 + w, y0 + 9.4 * line), fill=(0, 0, 0, 170))
        x, y = x0 + 8 * u, y0 + 5 * u
        draw.text((x, y), f"player_{a}  {r.meta['players'][a]}", font=bold, fill=colour)
        y += line * 1.15
        health = max(float(st[f["health"]]), 0.0)
        bar = w - 16 * u
        draw.rectangle((x, y + 2 * u, x + bar, y + line - 4 * u), fill=(80, 20, 20, 255))
        draw.rectangle((x, y + 2 * u, x + bar * min(health / self.max_health, 1.0), y + line - 4 * u),
                       fill=(60, 200, 80, 255))
        draw.text((x + 4 * u, y), f"health {health:.0f}", font=small, fill=(255, 255, 255))
        y += line
        reload_left = float(st[f["reload_left"]])
        ammo = f"ammo {int(st[f['mag']])} / {int(st[f['reserve']])}" + (f"   reloading {reload_left:.1f} s"
                                                                        if reload_left > 0 else "")
        draw.text((x, y), ammo, font=font, fill=(255, 255, 255))
        y += line
        draw.text((x, y), stance_text(st, f), font=font, fill=(255, 255, 255))
        y += line
        branch = r.branch_name(t, a)
        if branch:
            draw.text((x, y), f"behaviour tree: {branch}", font=font, fill=(255, 230, 150))
        y += line * 1.1
        draw.text((x, y), "heads chosen", font=small, fill=(180, 180, 180))
        y += line * 0.9
        if t >= 1:
            for text in heads_text(r.actions[t - 1, a]):
                draw.text((x, y), text, font=small, fill=(220, 220, 220))
                y += line * 0.9

    def _draw_depth(self, img: Image.Image, draw, a: int, t: int, small) -> None:
        u = self.unit
        depth = self.replay.depth[t, a]
        w, h = round(3 * depth.shape[1] * u), round(3 * depth.shape[0] * u)
        inset = Image.fromarray(self.depth_lut[depth]).resize((w, h), Image.NEAREST)
        x0 = round(10 * u) if a == 0 else self.width - w - round(10 * u)
        y0 = self.height - h - round(10 * u)
        img.paste(inset, (x0, y0))
        draw.rectangle((x0, y0, x0 + w - 1, y0 + h - 1), outline=tuple(int(c) for c in AGENT_COLOURS[a]),
                       width=max(2, round(2 * u)))
        draw.text((x0 + 4 * u, y0 - 17 * u), f"player_{a}'s depth view", font=small, fill=(255, 255, 255),
                  stroke_width=2, stroke_fill=(0, 0, 0))

    def _draw_scale_bar(self, draw, scale: float, small) -> None:
        u = self.unit
        target = 150 * u / scale  # metres that 150 px show
        metres = max(m for m in (1, 2, 5, 10, 20, 50, 100, 200, 500) if m <= max(target, 1))
        length = metres * scale
        x0, y0 = (self.width - length) / 2, self.height - 62 * u
        draw.rectangle((x0 - 8 * u, y0 - 20 * u, x0 + length + 8 * u, y0 + 10 * u), fill=(0, 0, 0, 120))
        draw.line([(x0, y0), (x0 + length, y0)], fill=(255, 255, 255), width=max(3, round(3 * u)))
        for x in (x0, x0 + length):
            draw.line([(x, y0 - 6 * u), (x, y0 + 6 * u)], fill=(255, 255, 255), width=max(2, round(2 * u)))
        text = f"{metres} m"
        draw.text(((self.width - draw.textlength(text, font=small)) / 2, y0 - 19 * u), text, font=small,
                  fill=(255, 255, 255))

    def _draw_legend(self, draw, small) -> None:
        u = self.unit
        items = [("player_0", AGENT_COLOURS[0]), ("player_1", AGENT_COLOURS[1]), ("view cone / sight", (230, 230, 230)),
                 ("tracer", SHOT_COLOUR), ("hit", HIT_COLOUR), ("navmesh path", PATH_COLOURS[0])]
        items += [(name.replace("_", " "), KIND_COLOURS[k + 1]) for k, name in enumerate(sp.OBSTACLE_KINDS)]
        widths = [draw.textlength(name, font=small) + 22 * u for name, _ in items]
        x = (self.width - sum(widths)) / 2
        y = self.height - 28 * u
        draw.rectangle((x - 6 * u, y - 4 * u, x + sum(widths) + 2 * u, y + 18 * u), fill=(0, 0, 0, 150))
        for (name, colour), w in zip(items, widths):
            draw.rectangle((x, y + 2 * u, x + 12 * u, y + 14 * u), fill=tuple(int(c) for c in colour))
            draw.text((x + 16 * u, y), name, font=small, fill=(255, 255, 255))
            x += w

