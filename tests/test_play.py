"""A person against the agent (league.play): the controls, the store's record, and the page in a real browser.

The browser test runs ``python -m league.play`` on 127.0.0.1 and drives Debian's headless chromium through
Selenium with tests/test_viewer.py's fixture; without chromium / chromedriver it skips."""

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from envs import spaces as sp
from league.play import HumanPlayer, PlaySession, legal_action, main
from league.replay import Replay
from league.report import board, markdown, report
from league.store import LeagueStore
from test_viewer import CHROMEDRIVER, CHROMIUM, browser  # noqa: F401 (the browser fixture)

ROOT = Path(__file__).resolve().parents[1]
# the small map; seed 4 spawns the two 72 m apart in region 0, so the match usually runs to its 40 decisions
SMALL = ["--map-size", "200", "160", "--max-steps", "40", "--seed", "4", "--region", "0"]


def all_legal() -> np.ndarray:
    return np.ones(sp.MASK_SIZE, np.int8)


def mask_out(masks: np.ndarray, head: str, value: str) -> np.ndarray:
    h = sp.HEAD_INDEX[head]
    masks[sp.HEAD_OFFSETS[h] + sp.value_index(head, value)] = 0
    return masks


def test_a_masked_choice_falls_back_to_a_legal_one_and_a_legal_one_is_kept():
    wanted = sp.NOOP_ACTION.copy()
    wanted[sp.H_MOVE_TYPE], wanted[sp.H_POSTURE], wanted[sp.H_SPECIAL], wanted[sp.H_FIRE] = (
        sp.MOVE_SPRINT, sp.POSTURE_PRONE, sp.SPECIAL_RELOAD, 1)
    assert (legal_action(wanted, all_legal()) == wanted).all()
    masks = all_legal()
    for head, value in (("move_type", "sprint"), ("posture", "prone"), ("special", "reload"), ("fire", "fire")):
        mask_out(masks, head, value)
    got = legal_action(wanted, masks)
    assert got[sp.H_MOVE_TYPE] == sp.MOVE_RUN  # the nearest speed on the scale
    assert got[sp.H_POSTURE] == sp.POSTURE_STAND and got[sp.H_SPECIAL] == sp.SPECIAL_NONE and got[sp.H_FIRE] == 0
    for h, (offset, size) in enumerate(zip(sp.HEAD_OFFSETS, sp.HEAD_SIZES)):
        assert masks[offset + got[h]], sp.HEAD_NAMES[h]


def test_the_mouse_turn_is_spent_a_head_value_at_a_time_and_keys_map_to_the_heads():
    human = HumanPlayer("tester")
    human.control({"forward": 1, "left": 1, "sprint": True, "yaw": -27.0, "pitch": 0.3, "lean": 1,
                   "posture": "crouch", "reload": True})
    human.control({"forward": 1, "left": 1, "sprint": True, "lean": 1, "posture": "crouch"})  # reload still owed
    first = human.act({"head_masks": all_legal()})
    names = {name: sp.HEADS[h].values[v] for h, (name, v) in enumerate(zip(sp.HEAD_NAMES, first))}
    assert names == {"fire": "hold", "gun_yaw": "yaw_-20", "gun_pitch": "pitch_+0.25", "move_type": "sprint",
                     "path_type": "atomic", "motion": "dir_45", "posture": "crouch", "lean": "left",
                     "special": "reload"}
    second = human.act({"head_masks": all_legal()})
    assert sp.GUN_YAW_DELTAS_DEG[second[sp.H_GUN_YAW]] == -5.0  # the 7 degrees left over, nearest value
    assert second[sp.H_SPECIAL] == sp.SPECIAL_NONE  # a press reaches one decision
    human.control({"pitch": 20.0})
    at_the_limit = all_legal()
    for value in sp.HEADS[sp.H_GUN_PITCH].values[4:7]:  # every upward change masked
        mask_out(at_the_limit, "gun_pitch", value)
    assert human.act({"head_masks": at_the_limit})[sp.H_GUN_PITCH] == sp.GUN_PITCH_DELTAS_DEG.index(0.0)
    assert human.owed[1] == 0.0  # the refused turn is not kept for later
    human.control({"fire": False})
    human.control({"fire": True})  # a click between two messages' worth of decisions
    human.control({"fire": False})
    assert human.act({"head_masks": all_legal()})[sp.H_FIRE] == 1
    assert human.act({"head_masks": all_legal()})[sp.H_FIRE] == 0


def test_human_players_are_rated_on_the_leaderboard_and_an_unfinished_match_is_never_a_loss(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        store.add_player("bt_easy", "bt", anchored_rating=800.0)
        store.add_player("human:ada", "human")
        store.record_match("human:ada", "bt_easy", 1.0, side_a=0, region=0, length=50, frames=0, seed=1,
                           purpose="eval")
        rating = store.player("human:ada").rating
        kept = store.record_unfinished("human:ada", "bt_easy", side_a=0, region=1, length=12, seed=2,
                                       reason="the browser disconnected")
        assert store.player("human:ada").rating == rating and len(store.matches()) == 1
        assert store.unfinished_matches() == [kept] and kept.length == 12
        b = board(store.players(), store.matches(), bootstrap=0, min_games=1)
    human = next(r for r in b.rows if r.player.name == "human:ada")
    assert (human.player.kind, human.wins, human.games) == ("human", 1, 1)
    assert "| human:ada | human |" in markdown(b, min_games=1)
    assert any(r.player.name == "human:ada" for r in report(tmp_path, bootstrap=0))


def test_an_unknown_opponent_and_a_port_in_use_each_get_a_clear_message(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as unknown:
        main(["--opponent", "bt_nobody", "--port", "0"])
    assert "unknown player 'bt_nobody'" in str(unknown.value)
    with pytest.raises(SystemExit) as not_a_run:
        main(["--opponent", "random", "--league", str(tmp_path), "--port", "0"])
    assert "not a league run's directory (no league.db)" in str(not_a_run.value)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(SystemExit) as in_use:
            main(["--opponent", "random", "--port", str(port), *SMALL])
    assert f"port {port} on 127.0.0.1 is already in use" in str(in_use.value)


def start_server(workdir: Path, max_steps: int, *options: str) -> tuple[subprocess.Popen, str]:
    """python -m league.play against random play on the small map, in workdir, on any free port."""
    args = [a if a != "40" else str(max_steps) for a in SMALL]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    server = subprocess.Popen([sys.executable, "-m", "league.play", "--opponent", "random", "--port", "0",
                               "--name", "tester", *args, *options],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=workdir)
    deadline = time.time() + 60
    for line in server.stdout:
        found = re.search(r"open (http://127\.0\.0\.1:\d+/)", line)
        if found:
            return server, found.group(1)
        assert time.time() < deadline, "the server never said where it listens"
    raise AssertionError(f"the server stopped before listening (rc {server.wait()})")


def stop_server(server: subprocess.Popen) -> str:
    server.send_signal(signal.SIGINT)
    out, _ = server.communicate(timeout=20)
    return out


def wait_for(browser, script: str, timeout: float) -> None:
    deadline = time.time() + timeout
    while not browser.execute_script(script):
        assert time.time() < deadline, f"never: {script}"
        time.sleep(0.05)


needs_browser = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER),
                                   reason="no chromium / chromedriver executable (apt-get install chromium "
                                          "chromium-driver)")


@needs_browser
def test_a_person_in_the_browser_moves_and_fires_and_the_finished_match_is_in_the_store(tmp_path, browser):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    server, url = start_server(tmp_path, max_steps=40)
    try:
        browser.get(url)
        wait_for(browser, "return Boolean(window.play && window.play.ready)", 10)
        assert "Space" in browser.find_element(By.ID, "keys").text  # the key map is on the page
        browser.find_element(By.ID, "start").click()
        view = browser.find_element(By.ID, "view")
        ActionChains(browser).key_down("w").perform()
        wait_for(browser, "return play.frames >= 5", 10)
        ActionChains(browser).click(view).perform()
        ActionChains(browser).click_and_hold(view).perform()  # the trigger held: a burst
        time.sleep(0.6)
        ActionChains(browser).release(view).perform()
        ActionChains(browser).key_up("w").perform()
        wait_for(browser, "return play.ended", 10)  # at most 40 decisions at 10 a second
        end = browser.execute_script("return play.end")
        assert end["type"] == "end" and 0 < end["steps"] <= 40
        link = browser.find_element(By.ID, "replay-link").get_attribute("href")
        browser.get(link)
        wait_for(browser, "return Boolean(window.viewer && window.viewer.ready)", 20)
    finally:
        out = stop_server(server)
    assert "stopped after 1 match(es)" in out, out
    replay = Replay.load(end["replay_file"])
    you = replay.meta["players"].index("human:tester")
    x, y = replay.agents[:, you, replay.field("x")], replay.agents[:, you, replay.field("y")]
    assert np.hypot(x[-1] - x[0], y[-1] - y[0]) > 1.0  # W moved the person's agent
    fired = replay.actions[:, you, sp.H_FIRE] == 1
    assert fired.sum() >= 3 and (replay.shots[:, 1] == you).sum() >= 3  # and it fired, the held trigger a burst
    with LeagueStore(tmp_path / "outputs" / "play" / "league.db") as store:  # the personal store
        (match,) = store.matches()
        assert (match.player_a, match.player_b, match.length) == ("human:tester", "random", end["steps"])
        assert store.player("human:tester").kind == "human"


@needs_browser
def test_a_browser_that_leaves_mid_match_leaves_an_unfinished_match_not_a_loss_in_the_run_s_store(tmp_path,
                                                                                                  browser):
    with LeagueStore(tmp_path / "league.db") as store:  # a league run's store, with random play among its players
        store.add_player("random", "random")
    server, url = start_server(tmp_path, 600, "--league", str(tmp_path))
    try:
        browser.get(url)
        wait_for(browser, "return Boolean(window.play && window.play.ready)", 10)
        browser.execute_script("document.getElementById('start').click()")
        wait_for(browser, "return play.frames >= 5", 10)
        browser.get("about:blank")
        time.sleep(1.0)
    finally:
        out = stop_server(server)
    assert "the browser disconnected" in out and "kept as unfinished (not rated)" in out, out
    with LeagueStore(tmp_path / "league.db") as store:
        assert store.matches() == []
        (kept,) = store.unfinished_matches()
        assert (kept.player_a, kept.player_b) == ("human:tester", "random") and 0 < kept.length < 600
        assert len(list((tmp_path / "play").glob(f"human-tester_vs_random_*_seed{kept.seed}.npz"))) == 1  # its replay


def test_a_run_s_store_takes_only_its_own_players_as_opponents(tmp_path):
    with LeagueStore(tmp_path / "league.db") as store:
        store.add_player("learner", "learner")
    with pytest.raises(ValueError, match="random is not one of the run's players"):
        PlaySession("random", league=tmp_path, map_size=(200.0, 160.0))
    session = PlaySession("bt_easy", "ada", league=tmp_path, map_size=(200.0, 160.0))
    assert session.opponent_name == "bt_easy" and session.store.player("bt_easy").anchored_rating == 800.0
    assert session.store.player("human:ada").kind == "human"
    session.store.close()


def test_a_session_plays_the_person_on_side_1_and_records_the_match_from_their_side(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    session = PlaySession("random", "bo", side=1, region=2, seed=4, map_size=(200.0, 160.0), max_steps=20)
    match = session.new_match()
    assert match.agents[0] == "player_1" and match.region == 2
    start = session.frame(match, None)["me"]
    session.human.control({"forward": 1})
    while not match.over:
        match.step()
    moved = session.frame(match, None)["me"]
    assert (moved["x"], moved["y"]) != (start["x"], start["y"])
    summary = session.finish(match)
    (stored,) = session.store.matches()
    assert (stored.player_a, stored.side_a, stored.region, stored.length) == ("human:bo", 1, 2, summary["steps"])
    replay = Replay.load(summary["replay_file"])
    assert replay.meta["players"] == ["random", "human:bo"]  # by agent: the person on player_1
    session.store.close()


def test_the_server_plays_a_match_over_its_websocket_without_a_browser(tmp_path):
    import json

    from websockets.sync.client import connect

    server, url = start_server(tmp_path, max_steps=15)
    try:
        with connect(url.replace("http://", "ws://") + "play", open_timeout=10) as socket_:
            socket_.send(json.dumps({"type": "start"}))
            frames, message = 0, {}
            while message.get("type") not in ("end", "unfinished"):
                message = json.loads(socket_.recv(timeout=10))
                if message["type"] == "frame":
                    frames += 1
                    socket_.send(json.dumps({"type": "controls", "forward": 1, "fire": True}))
    finally:
        out = stop_server(server)
    assert message["type"] == "end" and frames == message["steps"] + 1, out  # the frame after the reset, then one a step
    assert message["viewer"].startswith("/replays/") and "stopped after 1 match(es)" in out


def test_two_weights_files_of_one_name_are_two_players_in_a_personal_store(tmp_path, monkeypatch):
    import types

    import league.play

    monkeypatch.chdir(tmp_path)
    # the naming alone: a stand-in for the policy player, named as PolicyPlayer names it (by the file's name)
    monkeypatch.setattr(league.play, "make_player_factory",
                        lambda spec: lambda: types.SimpleNamespace(name=f"snapshot:{Path(spec).name}"))
    names = []
    for run in ("a", "b", "a"):
        session = PlaySession(f"policy:{run}/snap-1.pt@small", "ada", map_size=(200.0, 160.0))
        names.append(session.opponent_name)
        session.store.close()
    assert names[0] == names[2] == "snapshot:snap-1.pt@small"
    assert names[1] == f"policy:{tmp_path / 'b' / 'snap-1.pt'}"
