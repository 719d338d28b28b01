"""Watch a match: render a replay, or play a new match and render it.

    python -m league.watch REPLAY [--out FILE] [--view follow|map] [--start S] [--end S] [--size WxH]
    python -m league.watch PLAYER --opponent PLAYER [--seed N] [--region R] [--map-size W H] [--max-steps N]
                           [--out FILE] ...

REPLAY is a ``.npz`` from ``league.evaluate --replays DIR`` (``docs/replays.md``).
PLAYER and the opponent are any players of ``league.players`` (``bt_hard``,
``policy:<weights file>``, ``onnx:<file>``, ``random``); the new match's replay
is saved beside the output. The output's suffix picks what is written:

- ``.mp4``: a video at the arena's 10 decisions a second (imageio's ffmpeg);
- ``.gif``: a clip, by default 640x360 at every other decision (a GIF holds
  every frame in memory: take a part of a long match with ``--start``/``--end``);
- ``.html``: one self-contained page that plays the replay in a browser
  (``league.viewer``; nothing is fetched, the data is inside);
- ``.png``: the frame at ``--start``, a still.

The follow camera (default) keeps both agents in the frame and zooms out as
they part; ``--view map`` shows the whole map.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from league.replay import Replay, ReplayError, arena_map_for

FORMATS = (".mp4", ".gif", ".html", ".png")
GIF_SIZE = (640, 360)


def play_and_record(player: str, opponent: str, replay_path: Path, seed: int = 0, region: int = 0,
                    **env_overrides) -> Replay:
    """One new match between two players (player as player_0), saved as a replay and returned."""
    import tempfile

    from league.match import play_matches
    from league.players import make_player_factory

    factories = make_player_factory(player), make_player_factory(opponent)
    with tempfile.TemporaryDirectory() as scratch:
        play_matches(*factories, seeds=[seed], regions=[region], swap_sides=False, replays=scratch, **env_overrides)
        replay = Replay.load(next(Path(scratch).glob("*.npz")))
    replay.save(replay_path)
    return replay


def write(replay: Replay, out: Path, view: str = "follow", start_s: float = 0.0, end_s: float | None = None,
          size: tuple[int, int] | None = None) -> Path:
    """Write the replay to ``out`` in the format its suffix names (FORMATS)."""
    from league.frames import FrameRenderer

    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{out}: unknown output format {suffix!r}; expected one of {', '.join(FORMATS)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    arena_map = arena_map_for(replay)
    if suffix == ".html":
        from league.viewer import write_viewer

        return write_viewer(replay, arena_map, out)
    start = min(max(int(round(start_s / replay.dt)), 0), replay.steps)
    end = replay.steps if end_s is None else min(max(int(round(end_s / replay.dt)), start), replay.steps)
    if suffix == ".gif":
        size, every = size or GIF_SIZE, 2
    else:
        size, every = size or (1280, 720), 1
    renderer = FrameRenderer(replay, arena_map, size, view)
    if suffix == ".png":
        from PIL import Image

        Image.fromarray(renderer.frame(start)).save(out)
        return out
    import imageio.v2 as imageio

    fps = 1.0 / (replay.dt * every)
    if suffix == ".mp4":
        # veryfast: 16 frames/s drawn and encoded on one core, against 10 at x264's default preset
        writer = imageio.get_writer(out, format="FFMPEG", fps=fps, codec="libx264", quality=7, macro_block_size=8,
                                    ffmpeg_log_level="error", ffmpeg_params=["-preset", "veryfast"])
    else:
        writer = imageio.get_writer(out, format="GIF", duration=1000.0 / fps, loop=0)
    with writer:
        for t in range(start, end + 1, every):
            writer.append_data(renderer.frame(t))
    return out


CLIP_SIZE = (480, 270)
CLIP_SECONDS = 20.0  # a clip in tensorboard: the match's first 20 s, every other decision


def clip_to_tensorboard(replay_path: Path, log_dir: Path, tag: str, step: int) -> None:
    """A replay's first ``CLIP_SECONDS`` as an animated GIF image in the tensorboard log at ``log_dir``.

    Tensorboard shows a GIF-encoded image summary as a moving picture; it is what ``add_video`` writes,
    without the moviepy dependency that torch's ``add_video`` needs."""
    import io

    import imageio.v2 as imageio
    from tensorboard.compat.proto.summary_pb2 import Summary
    from torch.utils.tensorboard import SummaryWriter

    from league.frames import FrameRenderer

    replay = Replay.load(replay_path)
    renderer = FrameRenderer(replay, arena_map_for(replay), CLIP_SIZE)
    last = min(replay.steps, int(round(CLIP_SECONDS / replay.dt)))
    buffer = io.BytesIO()
    with imageio.get_writer(buffer, format="GIF", duration=2000.0 * replay.dt, loop=0) as writer:
        for t in range(0, last + 1, 2):
            writer.append_data(renderer.frame(t))
    image = Summary.Image(height=CLIP_SIZE[1], width=CLIP_SIZE[0], colorspace=3, encoded_image_string=buffer.getvalue())
    with SummaryWriter(str(log_dir)) as tb:
        tb._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=image)]), global_step=step)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a size between 16x16 and 7680x4320")
    return w, h


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m league.watch", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source", help="a replay (.npz), or a player to play a new match with")
    parser.add_argument("--opponent", default=None, help="with a player: who it plays against")
    parser.add_argument("--out", default=None, help=f"output file, {', '.join(FORMATS)} (default: beside the "
                                                    f"replay, .mp4)")
    parser.add_argument("--view", choices=("follow", "map"), default="follow")
    parser.add_argument("--start", type=float, default=0.0, metavar="SECONDS", help="(a .png: the moment drawn)")
    parser.add_argument("--end", type=float, default=None, metavar="SECONDS")
    parser.add_argument("--size", type=_size, default=None, help="frame size WxH (default 1280x720; .gif 640x360)")
    new = parser.add_argument_group("a new match (PLAYER --opponent PLAYER)")
    new.add_argument("--seed", type=int, default=0)
    new.add_argument("--region", type=int, default=0, choices=range(8), metavar="0-7")
    new.add_argument("--map-size", type=float, nargs=2, default=None, metavar=("W", "H"), help="default 1000 400")
    new.add_argument("--max-steps", type=int, default=1500, help="decisions before a draw (10 a second)")
    args = parser.parse_args(argv)
    out = None if args.out is None else Path(args.out)
    if out is not None and out.suffix.lower() not in FORMATS:
        parser.error(f"--out {out}: unknown format {out.suffix!r}; expected one of {', '.join(FORMATS)}")
    source = Path(args.source)
    try:
        if args.opponent is None:
            if source.suffix != ".npz" and not source.exists():
                parser.error(f"{args.source}: no such replay; to play a new match, name an --opponent")
            replay = Replay.load(source)
            out = out or source.with_suffix(".mp4")
        else:
            from envs import make_config

            overrides = {"max_steps": args.max_steps}
            if args.map_size is not None:
                overrides["map_size"] = tuple(args.map_size)
            name = f"{_safe(args.source)}_vs_{_safe(args.opponent)}_seed{args.seed}"
            out = out or Path("outputs") / "watch" / f"{name}.mp4"
            replay_path = out.with_suffix(".npz")
            replay = play_and_record(args.source, args.opponent, replay_path, args.seed, args.region,
                                     arena=make_config(**overrides))
            print(f"{replay.meta['players'][0]} vs {replay.meta['players'][1]}: {replay.meta['outcome']} after "
                  f"{replay.steps} steps; replay {replay_path}")
        write(replay, out, args.view, args.start, args.end, args.size)
    except (ReplayError, ValueError) as e:
        sys.exit(f"watch: {e}")
    print(f"wrote {out}")


def _safe(spec: str) -> str:
    """A player name fit for a file name (``policy:runs/x.pt`` -> ``policy-x``)."""
    kind, _, rest = spec.partition(":")
    return f"{kind}-{Path(rest).stem}" if rest else kind


if __name__ == "__main__":
    main()
