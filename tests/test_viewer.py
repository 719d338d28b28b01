"""The browser viewer (league.viewer) in a real browser: headless Chromium driven by Selenium.

CI installs Debian's chromium and chromium-driver (.ci/run); without them these tests skip."""

import math
import shutil
import time

import numpy as np
import pytest
from PIL import Image

from envs.render import AGENT_COLOURS
from league.frames import camera_track
from league.match import play_matches
from league.players import make_player_factory
from league.replay import Replay
from league.viewer import CAMERA_ASPECT
from league.watch import write

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER),
                                reason="no chromium / chromedriver executable (apt-get install chromium chromium-driver)")
WINDOW = (1200, 800)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """The page of a BT against random play on the small map (78 decisions, both alive at 4 s)."""
    out = tmp_path_factory.mktemp("viewer")
    play_matches(make_player_factory("bt_easy"), make_player_factory("random"), seeds=[0], regions=[0],
                 replays=out, map_size=(200.0, 160.0), max_steps=100)
    replay = Replay.load(out / "match_0000_seed_0.npz")
    return write(replay, out / "match.html"), replay


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={WINDOW[0]},{WINDOW[1]}", "--force-device-scale-factor=1"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


def open_page(browser, path, fragment: str = ""):
    browser.get(path.as_uri() + fragment)
    browser.refresh()  # a new fragment alone on the same file would not reload it
    deadline = time.time() + 20
    while not browser.execute_script("return Boolean(window.viewer && window.viewer.ready)"):
        assert time.time() < deadline, "the page never got ready"
        time.sleep(0.05)


def canvas_pixels(browser) -> np.ndarray:
    import io

    from selenium.webdriver.common.by import By

    png = browser.find_element(By.ID, "canvas").screenshot_as_png
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def agent_drawn_at(pixels: np.ndarray, x: float, y: float, colour) -> float:
    """The share of a 5 x 5 patch round (x, y) that is the colour."""
    patch = pixels[int(round(y)) - 2:int(round(y)) + 3, int(round(x)) - 2:int(round(x)) + 3].astype(float)
    return float((np.linalg.norm(patch - np.asarray(colour, float), axis=-1) < 40).mean())


def expected_screen(replay: Replay, t: int, size: tuple[int, int], view: str):
    """Where the page should draw both agents at frame t, worked out here from the replay alone."""
    w, h = size
    mw, mh = replay.meta["map"]["size"]
    if view == "map":
        cx, cy, width = mw / 2, mh / 2, max(mw, mh * w / h) * 1.04
    else:
        cx, cy, width = camera_track(replay, CAMERA_ASPECT)[t]
        width = max(width, width / CAMERA_ASPECT * w / h)
    s = w / width
    x, y = replay.agents[t, :, replay.field("x")], replay.agents[t, :, replay.field("y")]
    return (x - cx) * s + w / 2, h / 2 - (y - cy) * s


@pytest.mark.parametrize("view", ["map", "follow"])
def test_a_linked_moment_opens_paused_with_the_clock_and_both_agents_where_the_replay_puts_them(
        browser, page, view):
    path, replay = page
    open_page(browser, path, f"#t=4&paused&view={view}")
    browser.execute_script("document.getElementById('layer-hud').click()")  # the HUD boxes may cover an agent
    state = browser.execute_script("return [viewer.frame(), viewer.playing(), viewer.view(), "
                                   "document.getElementById('clock').textContent, "
                                   "canvas.clientWidth, canvas.clientHeight]")
    frame, playing, shown_view, clock, w, h = state
    assert (frame, playing, shown_view) == (40, False, view)
    assert clock.startswith("00:04.0 / 00:10.0")
    pixels = canvas_pixels(browser)
    assert pixels.shape[:2] == (h, w)
    xs, ys = expected_screen(replay, 40, (w, h), view)
    for a in range(2):
        assert agent_drawn_at(pixels, xs[a], ys[a], AGENT_COLOURS[a]) > 0.5, a
    # and nowhere near where the other frame of the match would put it
    far = expected_screen(replay, replay.steps, (w, h), view)
    moved = math.hypot(far[0][1] - xs[1], far[1][1] - ys[1])
    if moved > 10:
        assert agent_drawn_at(pixels, far[0][1], far[1][1], AGENT_COLOURS[1]) < 0.5


def test_the_page_starts_playing_and_steps_scrubs_and_changes_speed(browser, page):
    path, replay = page
    open_page(browser, path, "#t=1")
    time.sleep(0.6)
    assert browser.execute_script("return viewer.playing()") and browser.execute_script("return viewer.time()") > 1.2
    browser.execute_script("document.getElementById('fwd').click()")
    frame = browser.execute_script("return viewer.frame()")
    browser.execute_script("document.getElementById('fwd').click()")
    assert browser.execute_script("return [viewer.playing(), viewer.frame()]") == [False, frame + 1]
    browser.execute_script("document.getElementById('back').click(); document.getElementById('back').click()")
    assert browser.execute_script("return viewer.frame()") == frame - 1
    browser.execute_script("const s = document.getElementById('scrub'); s.value = 60;"
                           "s.dispatchEvent(new Event('input'))")
    assert browser.execute_script("return [viewer.frame(), document.getElementById('clock').textContent]") == [
        60, "00:06.0 / 00:10.0   step 60"]
    speeds = browser.execute_script("return [...document.getElementById('speed').options].map(o => o.value)")
    assert speeds == ["0.25", "0.5", "1", "2", "4", "8"]
    browser.execute_script("const s = document.getElementById('scrub'); s.value = 0; s.dispatchEvent(new Event('input'));"
                           "const v = document.getElementById('speed'); v.value = '8'; v.dispatchEvent(new Event('change'));"
                           "document.getElementById('play').click()")
    time.sleep(0.5)
    assert browser.execute_script("return viewer.time()") > 1.5  # at 1x, half a second plays 0.5 s


def test_layers_toggle_what_is_drawn(browser, page):
    path, replay = page
    open_page(browser, path, "#t=4&paused&view=map")
    browser.execute_script("document.getElementById('layer-hud').click()")
    with_cones = canvas_pixels(browser)
    browser.execute_script("document.getElementById('layer-cones').click()")
    without = canvas_pixels(browser)
    changed = (np.abs(with_cones.astype(int) - without.astype(int)).sum(axis=-1) > 10).mean()
    assert changed > 0.005
    assert browser.execute_script("return document.getElementById('hud0').style.display") == "none"
