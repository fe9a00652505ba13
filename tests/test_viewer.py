"""The offline viewer page: its embedded data, and the page itself driven in a real headless Chromium."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from ohgesture import read_bvh
from ohgesture.cli import main
from ohgesture.features.audio import SAMPLE_RATE, load_audio
from ohgesture.render import build_viewer
from ohgesture.render.page import viewer_html

REPO = Path(__file__).resolve().parents[1]
WAVE = REPO / "examples" / "wave.bvh"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def zeggs(data_dir: Path) -> tuple[Path, Path]:
    folder = data_dir / "zeggs"
    return folder / "067_Speech_2_x_1_0_30fps.bvh", folder / "067_Speech_2_x_1_0.wav"


def embedded_motion(page: str) -> dict:
    return json.loads(re.search(r'<script type="application/json" id="motion">(.*?)</script>', page).group(1))


def embedded_audio(page: str) -> np.ndarray:
    encoded = re.search(r'src="data:audio/wav;base64,([^"]+)"', page).group(1)
    samples, rate = sf.read(io.BytesIO(base64.b64decode(encoded)), dtype="float32")
    assert rate == SAMPLE_RATE
    return samples


def test_embedded_positions_are_the_motions_to_the_stored_precision(data_dir):
    motion = read_bvh(zeggs(data_dir)[0]).slice(0, 60)
    payload = embedded_motion(viewer_html(motion))
    positions = np.array(payload["positions"]).reshape(payload["frames"], -1, 3) * payload["unit"]

    np.testing.assert_allclose(positions, motion.global_positions(), atol=0.5 * payload["unit"] + 1e-9)
    assert payload["parents"] == motion.skeleton.parents.tolist()
    assert payload["fps"] == motion.fps
    assert all(isinstance(v, int) for v in payload["positions"][:100])  # compact: integers, not floats


def test_embedded_speech_is_the_recording_cut_to_the_motion(data_dir):
    bvh, wav = zeggs(data_dir)
    motion = read_bvh(bvh).slice(0, 75)  # 2.5 s
    samples = embedded_audio(viewer_html(motion, audio=wav))

    assert len(samples) == round(2.5 * SAMPLE_RATE)
    np.testing.assert_allclose(samples, load_audio(wav)[: len(samples)], atol=1.5 / 32768)


def test_title_is_escaped_and_the_page_names_nothing_to_fetch():
    page = viewer_html(read_bvh(WAVE), title="<b>{{script}}</b>")
    assert "<title>&lt;b&gt;{{script}}&lt;/b&gt;</title>" in page
    assert "<audio" not in page
    assert not re.search(r"(src|href)=\"(?!data:)", page)


def test_view_command_writes_a_page_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "wave.html"
    assert main(["view", str(WAVE), "--out", str(out)]) == 0
    assert "<title>wave.bvh</title>" in out.read_text()
    assert main(["view", str(WAVE), "--out", str(out)]) == 2
    assert "exists already" in capsys.readouterr().err
    assert embedded_motion(out.read_text())["style"] == "body"
    assert main(["view", str(WAVE), "--out", str(out), "--style", "sticks", "--force"]) == 0
    assert embedded_motion(out.read_text())["style"] == "sticks"


@pytest.mark.parametrize("problem", ["bad motion", "bad audio", "unwritable output"])
def test_view_command_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, problem):
    motion, audio, out = WAVE, [], tmp_path / "out" / "page.html"
    if problem == "bad motion":
        motion = tmp_path / "cut.bvh"
        motion.write_text(WAVE.read_text()[:300])
    elif problem == "bad audio":
        (tmp_path / "speech.wav").write_bytes(b"RIFF not really a wave file")
        audio = ["--audio", str(tmp_path / "speech.wav")]
    else:
        (tmp_path / "out").write_text("a file where the folder should be")

    assert main(["view", str(motion), *audio, "--out", str(out)]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("ohgesture view: error: ") and "\n" not in message
    assert not out.exists() and not list(tmp_path.rglob(".page.html*"))


# --- in a real browser ------------------------------------------------------------------------------


def _unavailable(reason: str) -> None:
    if os.environ.get("OHGESTURE_REQUIRE_DATA") == "1":
        pytest.fail(reason + "; OHGESTURE_REQUIRE_DATA=1 requires it")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        _unavailable(f"{CHROMIUM} not installed (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("the playwright package is not installed")
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield launched
        launched.close()


class Viewer:
    """One viewer page open in the browser, with every request and console error it caused."""

    def __init__(self, browser, path: Path):
        self.url = path.resolve().as_uri()
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.page = browser.new_page(viewport={"width": 640, "height": 480})
        self.page.on("request", lambda request: self.requests.append(request.url))
        self.page.on("console", lambda message: message.type == "error" and self.errors.append(message.text))
        self.page.on("pageerror", lambda error: self.errors.append(str(error)))
        self.page.goto(self.url)

    def value(self, selector: str, expression: str):
        return self.page.eval_on_selector(selector, f"element => {expression}")

    def seek(self, seconds: float) -> None:
        self.page.eval_on_selector(
            "#scrub", f"s => {{ s.value = {seconds}; s.dispatchEvent(new Event('input')); }}")

    def canvas(self) -> np.ndarray:
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(self.page.locator("#view").screenshot())).convert("RGB"),
                          dtype=np.int16)

    def wait_for(self, condition: str, timeout_s: float = 5.0) -> None:
        """Poll a JS expression (``wait_for_function`` would need the ``eval`` the page's CSP forbids)."""
        deadline = time.monotonic() + timeout_s
        while not self.page.evaluate(f"() => {condition}"):
            assert time.monotonic() < deadline, f"timed out waiting for {condition}"
            time.sleep(0.02)


@pytest.fixture(scope="module")
def zeggs_page(browser, data_dir, tmp_path_factory):
    bvh, wav = zeggs(data_dir)
    path = build_viewer(read_bvh(bvh).slice(0, 120), tmp_path_factory.mktemp("viewer") / "zeggs.html",
                        audio=wav, title="ZEGGS 067")
    viewer = Viewer(browser, path)
    yield viewer
    viewer.page.close()


def differs(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that changed."""
    return float(np.mean(np.abs(a - b).max(axis=-1) > 40))


def test_page_loads_offline_without_errors(zeggs_page):
    assert zeggs_page.value("#time", "element.value") == "0.00 / 4.00 s"
    assert all(url == zeggs_page.url or url.startswith("data:") for url in zeggs_page.requests)
    assert zeggs_page.requests[0] == zeggs_page.url
    assert zeggs_page.errors == []


def test_scrubbing_sets_the_readout_and_the_audio_and_changes_the_picture(zeggs_page):
    zeggs_page.seek(0.5)
    early = zeggs_page.canvas()
    zeggs_page.seek(2.5)
    assert zeggs_page.value("#time", "element.value") == "2.50 / 4.00 s"
    assert zeggs_page.value("#speech", "element.currentTime") == pytest.approx(2.5, abs=0.01)
    assert differs(early, zeggs_page.canvas()) > 0.001
    zeggs_page.seek(0.5)
    assert differs(early, zeggs_page.canvas()) == 0.0  # the same time draws the same picture


def test_play_advances_the_scrubber_with_the_audio_and_pause_stops_it(zeggs_page):
    zeggs_page.seek(0.0)
    zeggs_page.page.click("#play")
    zeggs_page.wait_for("Number(document.getElementById('scrub').value) > 0.5")
    zeggs_page.page.click("#play")
    stopped = float(zeggs_page.value("#scrub", "element.value"))
    audio_time, paused = zeggs_page.value("#speech", "[element.currentTime, element.paused]")
    assert paused and audio_time == pytest.approx(stopped, abs=0.1)
    time.sleep(0.3)
    assert float(zeggs_page.value("#scrub", "element.value")) == stopped
    assert zeggs_page.value("#play", "element.textContent") == "Play"
    assert zeggs_page.errors == []


def test_space_toggles_playing(zeggs_page):
    zeggs_page.seek(1.0)
    zeggs_page.page.focus("#scrub")
    zeggs_page.page.keyboard.press("Space")
    zeggs_page.wait_for("Number(document.getElementById('scrub').value) > 1.3")
    zeggs_page.page.keyboard.press("Space")
    assert zeggs_page.value("#speech", "element.paused")


def test_dragging_orbits_and_the_wheel_zooms(zeggs_page):
    zeggs_page.seek(1.0)
    before = zeggs_page.canvas()
    box = zeggs_page.page.locator("#view").bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    mouse = zeggs_page.page.mouse
    mouse.move(x, y)
    mouse.down()
    mouse.move(x + 150, y + 20, steps=5)
    mouse.up()
    orbited = zeggs_page.canvas()
    assert differs(before, orbited) > 0.001
    mouse.wheel(0, -400)
    assert differs(orbited, zeggs_page.canvas()) > 0.001
    zeggs_page.page.dblclick("#view")
    assert differs(before, zeggs_page.canvas()) == 0.0  # double-click restores the starting view


def test_page_without_audio_plays_to_the_end_on_the_wall_clock(browser, tmp_path):
    viewer = Viewer(browser, build_viewer(read_bvh(WAVE), tmp_path / "wave.html"))
    try:
        first = viewer.canvas()
        viewer.page.click("#play")
        viewer.wait_for("document.getElementById('play').textContent === 'Play'")  # 0.47 s, then it stops
        assert viewer.value("#time", "element.value") == "0.47 / 0.47 s"
        viewer.seek(0.2)
        assert differs(first, viewer.canvas()) > 0.001  # the arm is up mid-wave
        assert viewer.errors == [] and viewer.requests == [viewer.url]
    finally:
        viewer.page.close()


def test_the_body_style_draws_a_mannequin_and_sticks_draws_bones(browser, data_dir, tmp_path):
    motion = read_bvh(zeggs(data_dir)[0]).slice(0, 30)
    ink = {}
    for style in ("body", "sticks"):
        viewer = Viewer(browser, build_viewer(motion, tmp_path / f"{style}.html", style=style))
        try:
            picture = viewer.canvas()
            ink[style] = float(np.mean(np.abs(picture - picture[0, 0]).max(axis=-1) > 40))
            assert viewer.errors == []
        finally:
            viewer.page.close()
    assert embedded_motion(viewer_html(motion))["body"]["head"] >= 0
    assert "body" not in embedded_motion(viewer_html(motion, style="sticks"))
    assert ink["body"] > 3 * ink["sticks"] > 0  # limbs as thick as limbs cover far more of the picture
