"""Frames/s of league.watch's renderer, one core, 1280x720 (goal: 10 or more).

    python benchmarks/render.py [--steps N] [--map-size W H] [--size WxH] [--encode]

Plays bt_hard against bt_easy for up to N decisions on the default map (a fight,
paths, tracers), saves the replay, then times drawing every frame of it with
the follow camera and with the whole map; ``--encode`` also times writing the
.mp4 (drawing plus imageio's ffmpeg, which runs in a process of its own). Prints
the replay's size too, per minute of match.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from league.frames import FrameRenderer
from league.replay import arena_map_for
from league.watch import play_and_record, write


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=600, help="decisions of the match to record")
    parser.add_argument("--map-size", type=float, nargs=2, default=(1000.0, 400.0))
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--encode", action="store_true", help="also time writing the .mp4")
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    scratch = Path(tempfile.mkdtemp(prefix="render-"))
    from envs import make_config

    replay = play_and_record("bt_hard", "bt_easy", scratch / "match.npz", seed=0, region=0,
                             config=make_config(map_size=tuple(args.map_size), max_steps=args.steps))
    megabytes = (scratch / "match.npz").stat().st_size / 1e6
    print(f"replay: {replay.steps} decisions, {megabytes:.2f} MB ({megabytes / (replay.steps / 600):.2f} MB per "
          f"minute of match); {replay.meta['outcome']}")
    arena_map = arena_map_for(replay)
    for view in ("follow", "map"):
        renderer = FrameRenderer(replay, arena_map, size, view)
        renderer.frame(0)
        t0 = time.perf_counter()
        for t in range(replay.steps + 1):
            renderer.frame(t)
        rate = (replay.steps + 1) / (time.perf_counter() - t0)
        print(f"draw {view:6s} {size[0]}x{size[1]}: {rate:6.1f} frames/s ({1e3 / rate:5.1f} ms a frame)")
    if args.encode:
        t0 = time.perf_counter()
        write(replay, scratch / "match.mp4")
        rate = (replay.steps + 1) / (time.perf_counter() - t0)
        print(f"draw and encode .mp4: {rate:6.1f} frames/s, {(scratch / 'match.mp4').stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
