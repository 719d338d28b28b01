"""The browser viewer: one self-contained HTML page that plays a replay.

    python -m league.watch REPLAY --out match.html

The page (template ``league/viewer.html``) holds the replay's frames as JSON
and the map as a PNG data URI, and draws them on a canvas: nothing is fetched,
no server runs. ``#t=SECONDS`` opens it at a moment, ``&paused`` keeps it
still, ``&view=map`` shows the whole map instead of the follow camera (the
same camera as the videos, ``league.frames.camera_track``). Depth images stay
out of the page: they would make it tens of megabytes.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

import numpy as np
from PIL import Image

from envs import spaces as sp
from envs.arena_map import ArenaMap
from envs.render import AGENT_COLOURS, PATH_COLOURS, SHOT_COLOUR, map_picture
from envs.sim import PART_HEAD, PART_LEGS, PARTS, ST_PRONE
from league.frames import CONE_RANGE_M, HIT_COLOUR, LEAN_NAMES, POSTURE_NAMES, TRACER_FRAMES, camera_track, clock
from league.replay import AGENT_FIELDS, Replay

TEMPLATE = Path(__file__).with_name("viewer.html")
CAMERA_ASPECT = 16 / 9  # the follow camera is fitted to this aspect; the page widens it to its own


def page_data(replay: Replay, arena_map: ArenaMap) -> dict:
    """Everything the page draws, as JSON-ready lists (positions to the centimetre)."""
    cfg = replay.meta["config"]
    shots = replay.shots
    shot_start = np.searchsorted(shots[:, 0], np.arange(replay.steps + 2)) if len(shots) else \
        np.zeros(replay.steps + 2, int)
    buffer = io.BytesIO()
    Image.fromarray(map_picture(arena_map, 1.0 / arena_map.cell_size)).save(buffer, format="PNG", optimize=True)
    paths = [np.round(replay.path_corners[a:b], 2).ravel().tolist()
             for a, b in zip(replay.path_start[:-1], replay.path_start[1:])]
    return {
        "meta": {
            "steps": replay.steps, "dt": replay.dt, "duration": cfg["max_steps"] / cfg["decision_hz"],
            "players": replay.meta["players"], "outcome": replay.meta["outcome"], "fields": list(AGENT_FIELDS),
            "map_size": replay.meta["map"]["size"], "fov": math.radians(cfg["view_fov_deg"]),
            "cone_range": CONE_RANGE_M, "max_health": float(cfg["combatant"]["max_health"]),
            "tracer_frames": TRACER_FRAMES, "camera_aspect": CAMERA_ASPECT,
            "heads": [list(h.values) for h in sp.HEADS], "postures": list(POSTURE_NAMES), "leans": list(LEAN_NAMES),
            "branches": replay.meta["branches"],
            "prone_legs": float(PARTS[ST_PRONE, PART_LEGS, 3]), "prone_head": float(PARTS[ST_PRONE, PART_HEAD, 3]),
            "colours": {"agents": AGENT_COLOURS.tolist(), "paths": PATH_COLOURS.tolist(),
                        "shot": SHOT_COLOUR.tolist(), "hit": list(HIT_COLOUR)},
        },
        "agents": [round(float(v), 3) for v in replay.agents.ravel()],
        "actions": replay.actions.ravel().tolist(),
        # frame, agent, origin x, y, impact x, y, part (-1 a miss)
        "shots": np.round(shots[:, [0, 1, 2, 3, 5, 6, 8]], 2).ravel().tolist(),
        "shot_start": shot_start.tolist(),
        "paths": paths, "path_id": replay.path_id.ravel().tolist(), "branch": replay.branch.ravel().tolist(),
        "camera": np.round(camera_track(replay, CAMERA_ASPECT), 2).ravel().tolist(),
        "map_png": "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii"),
    }


def write_viewer(replay: Replay, arena_map: ArenaMap, out: str | Path) -> Path:
    """Write the page for a replay; returns its path."""
    out = Path(out)
    data = json.dumps(page_data(replay, arena_map), separators=(",", ":")).replace("</", "<\\/")
    players = replay.meta["players"]
    title = (f"{players[0]} vs {players[1]}, seed {replay.meta['seed']}, region {replay.meta['region']}: "
             f"{replay.meta['outcome']} at {clock(replay.time(replay.steps))}")
    page = TEMPLATE.read_text().replace("__TITLE__", html.escape(title)).replace("__REPLAY_JSON__", data)
    out.write_text(page)
    return out
