"""The live page at ``GET /`` in a real headless Chromium, against a real server process.

From a WAV file and from the microphone (Chromium's fake capture device playing a WAV): the page
streams the speech, the figure moves as the frames arrive, the lag is read out, and nothing is
fetched from anywhere but the server.
"""

from __future__ import annotations

import io
import os
import time
from pathlib import Path

import numpy as np
import pytest
import serving

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--autoplay-policy=no-user-gesture-required"]


def _unavailable(reason: str) -> None:
    if os.environ.get("OHGESTURE_REQUIRE_DATA") == "1":
        pytest.fail(reason + "; OHGESTURE_REQUIRE_DATA=1 requires it")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def server(request, tmp_path_factory):
    return serving.shared_server(request.config, tmp_path_factory, *serving.SHARED_FLAGS)


@pytest.fixture(scope="module")
def talk(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("live") / "talk.wav"
    path.write_bytes(serving.wav_bytes(serving.speech(12.0)))
    return path


@pytest.fixture(scope="module")
def browser(talk):
    """Chromium whose microphone is a fake device playing ``talk`` (and that never asks for consent)."""
    if not CHROMIUM.exists():
        _unavailable(f"{CHROMIUM} not installed (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("the playwright package is not installed")
    microphone = ["--use-fake-ui-for-media-stream", "--use-fake-device-for-media-stream",
                  f"--use-file-for-fake-audio-capture={talk}"]
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS + microphone)
        yield launched
        launched.close()


class LivePage:
    """The page open in the browser, with every request and console error it caused."""

    def __init__(self, browser, url: str):
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.page = browser.new_page(viewport={"width": 800, "height": 800})
        self.page.on("request", lambda request: self.requests.append(request.url))
        self.page.on("console", lambda message: message.type == "error" and self.errors.append(message.text))
        self.page.on("pageerror", lambda error: self.errors.append(str(error)))
        self.page.goto(url)
        self.wait_for("document.getElementById('emotion').options.length > 1")

    def status(self) -> dict:
        return self.page.eval_on_selector("#status", "e => ({state: e.dataset.state, frames: "
                                                     "Number(e.dataset.frames), text: e.textContent})")

    def lag(self) -> dict:
        return self.page.eval_on_selector("#lag", "e => ({p95: e.dataset.p95, text: e.textContent})")

    def canvas(self) -> np.ndarray:
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(self.page.locator("#view").screenshot())).convert("RGB"),
                          dtype=np.int16)

    def wait_for(self, condition: str, timeout_s: float = 60.0) -> None:
        """Poll a JS expression (``wait_for_function`` would need the ``eval`` the page's CSP forbids)."""
        deadline = time.monotonic() + timeout_s
        while not self.page.evaluate(f"() => {condition}"):
            assert time.monotonic() < deadline, f"timed out waiting for {condition}: {self.status()}"
            time.sleep(0.05)

    def close(self) -> None:
        self.page.close()


def state_is(name: str) -> str:
    return f"document.getElementById('status').dataset.state === '{name}'"


@pytest.mark.slow
def test_a_wav_file_streams_and_moves_the_figure_live(browser, server, talk):
    page = LivePage(browser, server.url + "/")
    try:
        rest = page.canvas()
        page.page.select_option("#emotion", "happiness")
        page.page.set_input_files("#file", str(talk))
        page.wait_for("Number(document.getElementById('status').dataset.frames) > 0")
        moving = page.canvas()  # frames arrive while the speech is still being sent
        assert page.status()["state"] == "streaming"
        page.wait_for(state_is("done"))
        assert page.status() == {"state": "done", "frames": 180, "text": "done: 180 frames (12.00 s)"}
        lag = page.lag()
        assert float(lag["p95"]) > 0 and lag["text"].startswith("lag: ")
        assert np.abs(moving - rest).sum() > 0 and np.abs(page.canvas() - moving).sum() > 0
        assert all(url.startswith(server.url) for url in page.requests)
        assert page.errors == []
    finally:
        page.close()


@pytest.mark.slow
def test_the_microphone_streams_until_stopped(browser, server):
    page = LivePage(browser, server.url + "/")
    try:
        rest = page.canvas()
        page.page.click("#microphone")
        page.wait_for("Number(document.getElementById('status').dataset.frames) > 0")
        page.page.click("#stop")
        page.wait_for(state_is("done"))
        status = page.status()
        assert status["frames"] >= 40 and status["text"].startswith(f"done: {status['frames']} frames")
        assert float(page.lag()["p95"]) > 0
        assert np.abs(page.canvas() - rest).sum() > 0
        assert page.errors == []
    finally:
        page.close()
