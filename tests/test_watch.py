"""python -m league.watch: videos, stills and pages of a replay, or of a new match."""

import dataclasses

import imageio.v2 as imageio
import numpy as np
import pytest

from envs.render import AGENT_COLOURS
from league.frames import FrameRenderer, camera_track
from league.match import play_matches
from league.players import make_player_factory
from league.replay import Replay, arena_map_for
from league.watch import main, write


@pytest.fixture(scope="module")
def fight(tmp_path_factory):
    """A BT against random play on the small map: 78 decisions, shots, hits, navmesh paths and a kill."""
    out = tmp_path_factory.mktemp("fight")
    play_matches(make_player_factory("bt_easy"), make_player_factory("random"), seeds=[0], regions=[0],
                 replays=out, map_size=(200.0, 160.0), max_steps=100)
    path = out / "match_0000_seed_0.npz"
    return path, Replay.load(path)


@pytest.fixture(scope="module")
def arena_map(fight):
    return arena_map_for(fight[1])


def near(pixels: np.ndarray, colour, tolerance: float = 40.0) -> np.ndarray:
    return np.linalg.norm(pixels[..., :3].astype(float) - np.asarray(colour, float), axis=-1) < tolerance


def test_a_replay_becomes_an_mp4_with_one_1280x720_frame_per_decision(fight, tmp_path):
    _, replay = fight
    out = write(replay, tmp_path / "match.mp4", start_s=5.0)
    with imageio.get_reader(out) as reader:
        frames = [frame for frame in reader]
        fps = reader.get_meta_data()["fps"]
    assert len(frames) == replay.steps + 1 - 50 and frames[0].shape == (720, 1280, 3) and fps == pytest.approx(10.0)


def test_a_gif_clip_is_640x360_at_every_other_decision_of_the_chosen_span(fight, tmp_path):
    _, replay = fight
    out = write(replay, tmp_path / "clip.gif", start_s=1.0, end_s=3.0)
    frames = imageio.mimread(out)
    assert len(frames) == 11 and frames[0].shape[:2] == (360, 640)


def test_the_follow_camera_keeps_both_agents_in_the_frame_and_zooms_out_as_they_part(fight, arena_map):
    _, replay = fight
    # the recorded match, and the same with player_1 walking away from player_0 from 5 m to 150 m
    parting = dataclasses.replace(replay, agents=replay.agents.copy())
    x0, y0 = replay.agents[0, 0, 0], replay.agents[0, 0, 1]
    parting.agents[:, 0, :2] = x0, y0
    parting.agents[:, 1, 0] = np.clip(x0 + np.linspace(5, 150, replay.steps + 1), 0, 199)
    parting.agents[:, 1, 1] = y0
    for r in (replay, parting):
        renderer = FrameRenderer(r, arena_map)
        x, y = r.agents[..., r.field("x")], r.agents[..., r.field("y")]
        for t in range(r.steps + 1):
            sx, sy = renderer.to_screen(t, x[t], y[t])
            assert ((sx > 0) & (sx < 1280) & (sy > 0) & (sy < 720)).all(), t
    width = camera_track(parting, 16 / 9)[:, 2]
    assert width[-1] > 2 * width[0] and (np.diff(width) >= -1e-9).all()


def test_a_view_pinned_to_the_maps_edge_draws_though_float32_rounding_puts_it_a_hair_outside(fight, arena_map):
    # a quickstart run died on this in its evaluation clip: the camera of a float32 replay, pinned to the map's
    # north edge, asked Pillow for a box at y = -7.6e-6 ("box offset can't be negative")
    _, replay = fight
    renderer = FrameRenderer(replay, arena_map, size=(480, 270))
    renderer.camera = np.tile(np.array([189.92592, 119.33663, 185.16718], np.float32), (replay.steps + 1, 1))
    cx, cy, w_m, h_m = renderer._view(0)
    assert (arena_map.height - cy - h_m / 2) * renderer.px_per_m + renderer.pad_y < 0  # the rounding, reproduced
    assert renderer.frame(0).shape == (270, 480, 3)


def test_a_frame_draws_each_agent_in_its_colour_where_the_replay_puts_it(fight, arena_map):
    _, replay = fight
    t = 40
    for view in ("follow", "map"):
        renderer = FrameRenderer(replay, arena_map, view=view)
        image = renderer.frame(t)
        for a in range(2):
            sx, sy = renderer.to_screen(t, replay.agents[t, a, replay.field("x")], replay.agents[t, a, replay.field("y")])
            patch = image[int(sy) - 2:int(sy) + 3, int(sx) - 2:int(sx) + 3]
            assert near(patch, AGENT_COLOURS[a]).mean() > 0.5, (view, a)


def test_watch_plays_a_new_match_and_saves_its_replay_beside_a_still(tmp_path, capsys):
    main(["bt_easy", "--opponent", "random", "--map-size", "200", "160", "--max-steps", "30", "--start", "2",
          "--out", str(tmp_path / "new.png")])
    replay = Replay.load(tmp_path / "new.npz")
    assert replay.meta["players"] == ["bt_easy", "random"] and replay.steps <= 30
    assert imageio.imread(tmp_path / "new.png").shape == (720, 1280, 3)
    assert "wrote" in capsys.readouterr().out


def test_the_page_is_one_self_contained_file(fight, tmp_path):
    path, _ = fight
    main([str(path), "--out", str(tmp_path / "match.html")])
    page = (tmp_path / "match.html").read_text()
    assert "data:image/png;base64," in page and "__REPLAY_JSON__" not in page
    assert "http://" not in page and "https://" not in page and "<link" not in page


@pytest.mark.parametrize("argv, message", [
    (["missing.npz"], "no such replay file"),
    (["bt_easy"], "no such replay; to play a new match, name an --opponent"),
    (["bt_easy", "--opponent", "no_such_player", "--out", "x.png"], "unknown player 'no_such_player'"),
])
def test_bad_input_gets_a_one_line_message(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(argv)
    said = str(e.value) if e.value.code != 2 else capsys.readouterr().err.strip().splitlines()[-1]
    assert message in said and "\n" not in said


def test_a_corrupt_replay_or_an_unknown_format_is_refused(tmp_path, fight, capsys):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"\x00" * 100)
    with pytest.raises(SystemExit, match="not a replay or damaged"):
        main([str(junk)])
    with pytest.raises(SystemExit):
        main([str(fight[0]), "--out", str(tmp_path / "match.avi")])
    assert "unknown format '.avi'" in capsys.readouterr().err
