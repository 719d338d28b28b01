"""A person against the agent: a page on 127.0.0.1 where you play one combatant in real time.

    python -m league.play --opponent policy:FILE|bt_hard|... [--side 0|1] [--region N] [--seed N]
                          [--league RUN_DIR] [--name NAME] [--port P] [--map-size W H] [--max-steps N]

Open the address it prints. Each time the page's Start button is pressed the
server plays one match at the arena's 10 decisions a second: you are
``human:<name>`` (a ``HumanPlayer``) on agent ``player_<side>``, the opponent
any player of ``league.players``, both through the match runner's ``Match``.
The page sends its keys and mouse; the server turns them into the nine action
heads, each checked against the head's mask (a masked choice falls back to a
legal one, ``legal_action``), steps the arena and sends back your depth image,
a minimap and your HUD. ``docs/play.md`` has the page and its keys.

Every finished match goes into the league store (``RUN_DIR/league.db``, or
``outputs/play/league.db``) through ``LeagueStore.record_match``, so people
get Elo ratings on the same leaderboard as the bots
(``python -m league.report RUN_DIR``). A match cut short (the browser closed
or lost) is kept with ``record_unfinished``: never scored, never a loss.
Replays (``league.replay``) and their viewer pages (``league.viewer``) are
written to ``RUN_DIR/play/`` (``outputs/play/replays/``) and served by the
same server; the page links to its match's.

The server is the ``websockets`` library (the page's HTTP requests are
answered from its ``process_request`` hook); it listens on 127.0.0.1 only.
"""

from __future__ import annotations

import argparse
import asyncio
import errno
import getpass
import http
import io
import json
import math
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
from websockets.asyncio.server import serve as ws_serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Response

from envs import spaces as sp
from envs.sim import (S_ADS, S_ALIVE, S_HEALTH, S_LEAN, S_MAG, S_PITCH, S_POSTURE, S_RELOAD_LEFT, S_RESERVE,
                      S_VISIBLE, S_X, S_Y, S_YAW, S_Z, eye_position)
from league.match import A, B, DRAW, LOSS, WIN, Match, MatchSpec
from league.players import GREEDY_SUFFIX, make_player_factory

PAGE = Path(__file__).with_name("play.html")
HOST = "127.0.0.1"
DEFAULT_DIR = Path("outputs") / "play"
NAME_PATTERN = re.compile(r"^[A-Za-z0-9_.-]{1,32}$")
REPLAY_FILE = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]*\.(npz|html)$")  # what /replays/ serves: no path
MOUSE_DEG_PER_PIXEL = 0.15  # the page's mouse sensitivity, sent to it with the config
_ORDERED_HEADS = (sp.H_GUN_YAW, sp.H_GUN_PITCH, sp.H_MOVE_TYPE)  # heads whose values lie on a scale


def legal_action(wanted: np.ndarray, head_masks: np.ndarray) -> np.ndarray:
    """The wanted nine heads with each masked value replaced by a legal one: on the heads whose values lie
    on a scale (barrel yaw and pitch, move type) the nearest legal value, elsewhere the head's
    do-nothing value (``NOOP_ACTION``) or, where that is masked too, its first legal value."""
    out = np.asarray(wanted, dtype=np.int64).copy()
    for h, (offset, size) in enumerate(zip(sp.HEAD_OFFSETS, sp.HEAD_SIZES)):
        legal = np.flatnonzero(head_masks[offset:offset + size])
        if out[h] in legal or len(legal) == 0:
            continue
        if h in _ORDERED_HEADS:
            # the pitch head's last value, level, is no step on its scale
            scale = legal[legal < sp.PITCH_LEVEL] if h == sp.H_GUN_PITCH else legal
            scale = scale if len(scale) else legal
            out[h] = scale[np.argmin(np.abs(scale - out[h]))]
        else:
            out[h] = sp.NOOP_ACTION[h] if sp.NOOP_ACTION[h] in legal else legal[0]
    return out


class HumanPlayer:
    """A person at the page as a player of ``league.players``: ``control`` takes what the page sends,
    ``act`` turns the latest of it into the nine heads.

    Movement keys give ``motion`` (relative to the view) and ``move_type``; the mouse's turn, in degrees,
    builds up and is spent a head value at a time (the value of ``GUN_YAW_DELTAS_DEG`` nearest to what is
    owed, the rest carried to the next decision), pitch likewise. A click, a jump or a reload pressed
    between two decisions still reaches the next one."""

    MAX_OWED_DEG = 90.0  # a fast mouse flick turns at most this far ahead of the barrel

    def __init__(self, name: str):
        self.name = f"human:{name}"
        self.reset(None)

    def reset(self, seed: int | None) -> None:
        self.held = {"forward": 0, "left": 0, "sprint": False, "walk": False, "posture": "stand", "lean": 0,
                     "ads": False}
        self.pressed = {"fire": False, "jump": False, "reload": False, "level": False}
        self.owed = [0.0, 0.0]  # yaw, pitch degrees the mouse asked for and the barrel has not turned yet

    def control(self, message: dict) -> None:
        """One message from the page: the keys held now, the keys pressed and the mouse's turn since the last."""
        held = self.held
        held["forward"] = int(np.sign(_number(message.get("forward"))))
        held["left"] = int(np.sign(_number(message.get("left"))))
        held["lean"] = int(np.sign(_number(message.get("lean"))))  # 1 left, -1 right, as "left" moves
        for key in ("sprint", "walk", "ads"):
            held[key] = bool(message.get(key))
        if message.get("posture") in ("stand", "crouch", "prone"):
            held["posture"] = message["posture"]
        for key in self.pressed:  # fire: the trigger was down at some moment since the page's last message
            self.pressed[key] |= bool(message.get(key))
        for i, key in enumerate(("yaw", "pitch")):
            self.owed[i] = float(np.clip(self.owed[i] + _number(message.get(key)), -self.MAX_OWED_DEG,
                                         self.MAX_OWED_DEG))

    def act(self, observation: dict) -> np.ndarray:
        held, pressed = self.held, self.pressed
        wanted = sp.NOOP_ACTION.copy()
        wanted[sp.H_FIRE] = int(pressed["fire"])
        wanted[sp.H_GUN_YAW] = _nearest(sp.GUN_YAW_DELTAS_DEG, self.owed[0])
        wanted[sp.H_GUN_PITCH] = (sp.PITCH_LEVEL if pressed["level"]
                                  else _nearest(sp.GUN_PITCH_DELTAS_DEG, self.owed[1]))
        if held["forward"] or held["left"]:
            angle = math.degrees(math.atan2(held["left"], held["forward"])) % 360.0
            wanted[sp.H_MOTION] = int(round(angle / 22.5)) % len(sp.MOTION_ANGLES_DEG)
            wanted[sp.H_MOVE_TYPE] = (sp.MOVE_SPRINT if held["sprint"] else
                                      sp.MOVE_WALK if held["walk"] else sp.MOVE_RUN)
        wanted[sp.H_POSTURE] = (sp.POSTURE_JUMP if pressed["jump"] else
                                sp.value_index("posture", held["posture"]))
        wanted[sp.H_LEAN] = {0: sp.LEAN_NONE, 1: sp.LEAN_LEFT, -1: sp.LEAN_RIGHT}[held["lean"]]
        wanted[sp.H_SPECIAL] = (sp.SPECIAL_RELOAD if pressed["reload"] else
                                sp.SPECIAL_ADS if held["ads"] else sp.SPECIAL_NONE)
        action = legal_action(wanted, observation["head_masks"])
        for i, (head, deltas) in enumerate(((sp.H_GUN_YAW, sp.GUN_YAW_DELTAS_DEG),
                                            (sp.H_GUN_PITCH, sp.GUN_PITCH_DELTAS_DEG))):
            if action[head] != wanted[head] or action[head] == sp.PITCH_LEVEL:
                self.owed[i] = 0.0  # a turn the arena refused (the pitch limit, a prone body) is dropped, not kept
            else:
                self.owed[i] -= deltas[action[head]]
        self.pressed = dict.fromkeys(pressed, False)
        return action


def _nearest(values: tuple[float, ...], target: float) -> int:
    return int(np.argmin(np.abs(np.asarray(values) - target)))


def _number(value) -> float:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value) else 0.0


class PlaySession:
    """The league side of play: the arena, the opponent, the store, where replays go, and the matches played."""

    def __init__(self, opponent: str, name: str = "player", side: int = 0, region: int | None = None,
                 seed: int | None = None, league: str | Path | None = None, **env_overrides):
        from envs import parallel_env
        from league.report import DB_NAME
        from league.store import LeagueStore

        if not NAME_PATTERN.match(name):
            raise ValueError(f"--name {name!r}: use 1-32 letters, digits, '_', '.' or '-'")
        if side not in (0, 1):
            raise ValueError(f"--side {side!r}: expected 0 (player_0) or 1 (player_1)")
        if region is not None and region not in range(8):
            raise ValueError(f"--region {region!r}: expected a spawn region 0-7")
        self.opponent_spec = opponent
        make_opponent = make_player_factory(opponent)  # a ValueError naming the known players
        self.human = HumanPlayer(name)
        self.side, self.region, self.seed = side, region, seed
        run_dir = Path(league) if league is not None else DEFAULT_DIR
        if league is not None and not (run_dir / DB_NAME).is_file():
            raise ValueError(f"--league {run_dir}: not a league run's directory (no {DB_NAME}); leave --league out "
                             f"to play into your own store, {DEFAULT_DIR / DB_NAME}")
        self.store = LeagueStore(run_dir / DB_NAME)
        self.replays = run_dir / "play" if league is not None else run_dir / "replays"
        self.env = parallel_env(**env_overrides)
        self.opponent = make_opponent()
        self.opponent_name = self._register_opponent(in_run=league is not None)
        if self.store.player(self.human.name) is None:
            self.store.add_player(self.human.name, "human")
        self.played = 0

    def _register_opponent(self, in_run: bool) -> str:
        """The opponent's name in the store. A run's store is the run's own (its matchmaking reads the players'
        kinds), so there the opponent must be one of its players or an anchored BT level; a personal store
        registers any opponent the first time it plays."""
        from league.elo import BT_ANCHORS

        store, spec = self.store, self.opponent_spec
        name, path = getattr(self.opponent, "name", spec), None
        if spec.startswith(("policy:", "onnx:")):
            path = str(Path(spec.split(":", 1)[1].removesuffix(GREEDY_SUFFIX).split("@")[0]).resolve())
            known = [p.name for p in store.players() if p.path == path]
            if known:  # a snapshot of this run, or a file played before: rated as itself
                return known[0]
            if store.player(name) is not None:  # another file of the same name: this one goes by its path
                name = f"{spec.split(':', 1)[0]}:{path}"
        elif name in BT_ANCHORS:
            store.add_player(name, "bt", anchored_rating=BT_ANCHORS[name])  # as league runs register it
            return name
        elif store.player(name) is not None:
            return name
        if in_run:
            raise ValueError(f"--league {store.path.parent}: {spec} is not one of the run's players (its snapshots "
                             f"under snapshots/, {', '.join(BT_ANCHORS)}); play it without --league, in your own "
                             f"store {DEFAULT_DIR / 'league.db'}")
        kind = "snapshot" if path is not None else ("random" if spec == "random" else "bt")
        store.add_player(name, kind, path=path)
        return name

    def new_match(self) -> Match:
        seed = self.seed + self.played if self.seed is not None else int(time.time() * 1000) % 2 ** 31
        region = self.region if self.region is not None else int(np.random.default_rng(seed).integers(8))
        # the person is player A of the Match; side_a puts them on player_<side>
        return Match(self.env, (self.human, self.opponent), (self.human.name, self.opponent_name),
                     MatchSpec(seed, region, self.side), self.played, record_replay=True)

    def finish(self, match: Match) -> dict:
        """A match that ended: recorded, rated, its replay and viewer page written. Returns the page's summary."""
        record = match.outcome
        stored = self.store.record_match(self.human.name, self.opponent_name, record.score_a, side_a=self.side,
                                         region=record.region, length=record.length, frames=0, seed=record.seed,
                                         purpose="eval")
        result = {WIN: "you won", LOSS: "you lost", DRAW: "a draw"}[record.outcome]
        replay = match.replay()
        pages = self._save(match, replay)
        self.played += 1
        rating = self.store.player(self.human.name).rating
        return {"type": "end", "result": result, "outcome": replay.meta["outcome"], "steps": record.length,
                "match_id": stored.id, "rating": round(rating, 1), **pages}

    def cut_short(self, match: Match, reason: str) -> dict:
        """A match that stopped before its end: kept as unfinished (not scored), its replay saved."""
        length = self.env.core.step_count
        kept = self.store.record_unfinished(self.human.name, self.opponent_name, side_a=self.side,
                                            region=match.region, length=length, seed=match.seed, reason=reason)
        replay = match.replay()
        replay.meta["outcome"] = f"unfinished ({reason}) after {length} steps"
        pages = self._save(match, replay)
        self.played += 1
        return {"type": "unfinished", "reason": reason, "steps": length, "unfinished_id": kept.id, **pages}

    def _save(self, match: Match, replay) -> dict:
        from league.viewer import write_viewer

        when = time.strftime("%Y%m%d-%H%M%S")
        stem = f"{_file_safe(self.human.name)}_vs_{_file_safe(self.opponent_name)}_{when}_seed{match.seed}"
        npz = replay.save(self.replays / f"{stem}.npz")
        page = write_viewer(replay, self.env.arena_map, self.replays / f"{stem}.html")
        return {"replay": f"/replays/{npz.name}", "viewer": f"/replays/{page.name}", "replay_file": str(npz.resolve())}

    def page_config(self) -> dict:
        cfg = self.env.config
        return {"you": self.human.name, "opponent": self.opponent_name, "side": self.side,
                "decision_hz": cfg.decision_hz, "max_steps": cfg.max_steps,
                "map_size": [self.env.arena_map.width, self.env.arena_map.height],
                "fov_deg": cfg.view_fov_deg, "vfov_deg": cfg.depth_vfov_deg, "depth_shape": list(sp.DEPTH_SHAPE),
                "max_health": float(cfg.combatant.max_health), "mouse_deg_per_pixel": MOUSE_DEG_PER_PIXEL,
                "postures": ["stand", "crouch", "prone"]}

    def frame(self, match: Match, action: np.ndarray | None) -> dict:
        """What the page draws after a decision: the person's depth image, HUD, minimap marks and shots."""
        core, cfg = self.env.core, self.env.config
        st = core.state
        me, other = self.side, 1 - self.side
        depth = np.round(np.clip(core.depth[me], 0.0, 1.0) * 255).astype(np.uint8)
        seen = bool(st[me, S_VISIBLE] > 0 and st[other, S_ALIVE] > 0)
        frame = {
            "type": "frame", "step": int(core.step_count), "t": core.step_count / cfg.decision_hz,
            "depth": _b64(depth.tobytes()),
            "me": {"x": float(st[me, S_X]), "y": float(st[me, S_Y]), "yaw": float(st[me, S_YAW]),
                   "pitch": math.degrees(float(st[me, S_PITCH])), "health": float(st[me, S_HEALTH]),
                   "mag": int(st[me, S_MAG]), "reserve": int(st[me, S_RESERVE]),
                   "reloading": bool(st[me, S_RELOAD_LEFT] > 0), "posture": int(st[me, S_POSTURE]),
                   "lean": int(st[me, S_LEAN]), "ads": bool(st[me, S_ADS] > 0), "alive": bool(st[me, S_ALIVE] > 0)},
            "other": None, "shots": [], "totals": {"shots": match.shots[A], "hits": match.hits[A],
                                                   "hits_taken": match.hits[B]},
            "heads": None if action is None else [sp.HEADS[h].values[v] for h, v in enumerate(action)],
        }
        if seen:
            ex, ey, ez = eye_position(st, me)
            dx, dy = float(st[other, S_X]) - ex, float(st[other, S_Y]) - ey
            turn = math.atan2(dy, dx) - float(st[me, S_YAW])
            bearing = math.atan2(math.sin(turn), math.cos(turn))
            elevation = math.atan2(float(st[other, S_Z]) + 1.0 - ez, math.hypot(dx, dy)) - float(st[me, S_PITCH])
            frame["other"] = {"x": float(st[other, S_X]), "y": float(st[other, S_Y]),
                              "yaw": float(st[other, S_YAW]), "bearing_deg": math.degrees(bearing),
                              "elevation_deg": math.degrees(elevation)}
        for a in range(2):
            for shot in core.shots[a, :int(core.n_shots[a])]:
                frame["shots"].append({"mine": a == me, "from": [float(shot[0]), float(shot[1])],
                                       "to": [float(shot[3]), float(shot[4])], "part": int(shot[6])})
        return frame


def _b64(data: bytes) -> str:
    import base64

    return base64.b64encode(data).decode("ascii")


def _file_safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name)


class PlayServer:
    """Serves the page, the map, the replays, and one match at a time over a websocket at /play."""

    def __init__(self, session: PlaySession):
        self.session = session
        self.busy = False
        self.stopping = False  # set when the server shuts down: a match then cut short was cut by it
        self.map_png = _map_png(session.env.arena_map)

    def http(self, connection, request):
        """Plain HTTP requests (everything but the /play websocket), answered from the handshake hook."""
        path = request.path.split("?", 1)[0]
        if path == "/play":
            return None  # the websocket handshake goes on
        if path == "/":
            body = PAGE.read_text().replace("__CONFIG_JSON__", json.dumps(self.session.page_config()))
            return _response(http.HTTPStatus.OK, "text/html; charset=utf-8", body.encode())
        if path == "/map.png":
            return _response(http.HTTPStatus.OK, "image/png", self.map_png)
        name = path.removeprefix("/replays/")
        file = self.session.replays / name
        if name != path and REPLAY_FILE.match(name) and file.is_file():
            kind = "text/html; charset=utf-8" if file.suffix == ".html" else "application/octet-stream"
            return _response(http.HTTPStatus.OK, kind, file.read_bytes())
        return connection.respond(http.HTTPStatus.NOT_FOUND, f"{path}: not here\n")

    async def play(self, websocket) -> None:
        """One connection: wait for start, then a match at the arena's rate until it ends or the page goes."""
        if self.busy:
            await websocket.send(json.dumps({"type": "busy", "message": "another page is playing on this server "
                                                                        "(one match at a time); close it first"}))
            return
        self.busy = True
        session, human = self.session, self.session.human
        match, clock = None, None
        try:
            async for text in websocket:
                try:
                    message = json.loads(text)
                except ValueError:
                    continue  # not from the page: nothing to act on
                if not isinstance(message, dict):
                    continue
                if message.get("type") == "start" and match is None:
                    match = session.new_match()
                    await websocket.send(json.dumps({"type": "start", "seed": match.seed, "region": match.region}))
                    await websocket.send(json.dumps(session.frame(match, None)))
                    clock = asyncio.get_running_loop().create_task(self._run(websocket, match))
                elif message.get("type") == "controls":
                    human.control(message)
                elif message.get("type") == "again" and match is not None and match.over:
                    match = None
                    human.reset(None)
        except ConnectionClosed:
            pass
        finally:
            self.busy = False
            if clock is not None:
                clock.cancel()  # between two decisions: the clock only ever waits in its sleep
            if match is not None and not match.over:
                reason = "the server stopped" if self.stopping else "the browser disconnected"
                summary = session.cut_short(match, reason)
                seconds = session.env.core.step_count / session.env.config.decision_hz
                print(f"play: {reason} {seconds:.1f} s into the match; kept as unfinished (not rated) in "
                      f"{session.store.path}, replay {summary['replay_file']}", flush=True)

    async def _run(self, websocket, match: Match) -> None:
        """The match's clock: one decision every 1 / decision_hz seconds; a late tick is not made up."""
        session = self.session
        period = 1.0 / session.env.config.decision_hz
        loop = asyncio.get_running_loop()
        next_tick = loop.time() + period
        try:
            while not match.over:
                await asyncio.sleep(max(next_tick - loop.time(), 0.0))
                next_tick = max(next_tick + period, loop.time())
                actions = match.step()
                await websocket.send(json.dumps(session.frame(match, actions[match.agents[A]])))
            if match.over:
                summary = session.finish(match)
                print(f"play: {session.human.name} vs {session.opponent_name}: {summary['result']} after "
                      f"{summary['steps']} steps; rating {summary['rating']:.0f}; replay {summary['replay_file']}",
                      flush=True)
                await websocket.send(json.dumps(summary))
        except ConnectionClosed:
            pass


def _response(status: http.HTTPStatus, content_type: str, body: bytes) -> Response:
    headers = Headers([("Content-Type", content_type), ("Content-Length", str(len(body))),
                       ("Cache-Control", "no-store"), ("Connection", "close")])
    return Response(status.value, status.phrase, headers, body)


def _map_png(arena_map) -> bytes:
    from PIL import Image

    from envs.render import map_picture

    buffer = io.BytesIO()
    Image.fromarray(map_picture(arena_map, 2.0)).save(buffer, format="PNG", optimize=True)
    return buffer.getvalue()


async def serve(server: PlayServer, port: int, ready=None) -> None:
    """Serve until cancelled (Ctrl-C); ``ready(url)`` once listening."""
    # Short timeouts, on the loopback: shutting down waits for every open socket, and a browser keeps spare
    # ones it opened ahead (that never send a request) and may not answer the closing handshake.
    async with ws_serve(server.play, HOST, port, process_request=server.http, max_size=2 ** 16,
                        open_timeout=2.0, close_timeout=1.0) as listening:
        url = f"http://{HOST}:{listening.sockets[0].getsockname()[1]}/"
        if ready is not None:
            ready(url)
        await listening.serve_forever()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m league.play", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--opponent", required=True, help="any player of league.players: bt_easy, bt_medium, "
                                                          "bt_hard, random, policy:FILE[@preset], onnx:FILE")
    parser.add_argument("--side", type=int, default=0, choices=(0, 1), help="you play player_<side>")
    parser.add_argument("--region", type=int, default=None, choices=range(8), metavar="0-7",
                        help="spawn region (default: drawn from each match's seed)")
    parser.add_argument("--seed", type=int, default=None, help="the first match's seed (default: from the clock)")
    parser.add_argument("--league", default=None, metavar="RUN_DIR",
                        help=f"record matches in RUN_DIR/league.db (default {DEFAULT_DIR}/league.db)")
    parser.add_argument("--name", default=None, help="you are human:<name> on the leaderboard (default: your "
                                                     "login name)")
    parser.add_argument("--port", type=int, default=8017, help="port on 127.0.0.1 (default 8017; 0: any free one)")
    parser.add_argument("--map-size", type=float, nargs=2, default=None, metavar=("W", "H"), help="default 1000 400")
    parser.add_argument("--max-steps", type=int, default=None, help="decisions before a draw (10 a second)")
    args = parser.parse_args(argv)
    overrides = {}
    if args.map_size is not None:
        overrides["map_size"] = tuple(args.map_size)
    if args.max_steps is not None:
        overrides["max_steps"] = args.max_steps
    name = args.name or _login_name()
    try:
        session = PlaySession(args.opponent, name, args.side, args.region, args.seed, args.league, **overrides)
    except (ValueError, FileNotFoundError) as e:
        sys.exit(f"play: {e}")

    def ready(url: str) -> None:
        print(f"play: {session.human.name} (player_{args.side}) against {session.opponent_name}: open {url} in a "
              f"browser; matches go to {session.store.path}; Ctrl-C stops", flush=True)

    server = PlayServer(session)
    loop = asyncio.new_event_loop()
    task = loop.create_task(serve(server, args.port, ready))

    def stop() -> None:
        server.stopping = True  # before the connections close: a match they cut short was cut by the server
        task.cancel()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop)
    try:
        loop.run_until_complete(task)
    except asyncio.CancelledError:
        print(f"play: stopped after {session.played} match(es); the leaderboard: python -m league.report "
              f"{session.store.path.parent}", flush=True)
    except OSError as e:
        if e.errno == errno.EADDRINUSE:
            sys.exit(f"play: port {args.port} on {HOST} is already in use (another league.play?); pass --port "
                     f"with a free one, or --port 0 to take any free port")
        raise
    finally:
        session.store.close()
        loop.close()


def _login_name() -> str:
    try:
        name = re.sub(r"[^A-Za-z0-9_.-]", "", getpass.getuser())[:32]
    except (KeyError, OSError):
        name = ""
    return name or "player"


if __name__ == "__main__":
    main()
