"""The live stream ``WS /v1/stream`` of a real server process, with a real WebSocket client.

Streamed frames are the frames ``POST /v1/generate`` gives for the same speech and seed with
``schedule=sequential`` (mode ``exact``), every frame once and in order. Each kind of bad input ends
only its own stream, with an error message and a 4xxx close, and a new stream works after it.
"""

from __future__ import annotations

import contextlib
import io
import json
import socket
import time

import numpy as np
import pytest
import serving
import soundfile as sf
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

START = {"sample_rate": 16000, "emotion": "happiness", "steps": 3, "seed": 4}


@pytest.fixture(scope="module")
def server(request, tmp_path_factory):
    return serving.shared_server(request.config, tmp_path_factory, *serving.SHARED_FLAGS)


def stream(server, samples: np.ndarray, start: dict, pieces: list[int]) -> list[dict]:
    """Send ``samples`` (float, or int16 as they are) cut at ``pieces`` (sample indices), then end;
    every message up to the close."""
    with connect(server.ws_url, max_size=None) as ws:
        ws.send(json.dumps(start))
        for piece in np.split(samples, pieces):
            ws.send(piece.astype("<i2").tobytes() if piece.dtype == np.int16 else serving.pcm16(piece))
        ws.send(json.dumps({"type": "end"}))
        messages = serving.until_close(ws)
        assert ws.close_code == 1000, messages[-1]
    return messages


def assert_a_new_stream_works(server) -> None:
    speech = serving.speech(1.0)
    messages = stream(server, speech, {"sample_rate": 16000, "steps": 1}, [8000])
    assert messages[0]["type"] == "ready" and messages[-1] == {"type": "done", "frames": 15}


def refused(server, *sends, url: str | None = None) -> tuple[dict, int]:
    """Open a stream, send each item (text or bytes); the one error message and the close code."""
    with connect(url or server.ws_url) as ws:
        for item in sends:
            ws.send(item)
        messages = serving.until_close(ws)
        assert messages[-1]["type"] == "error" and all(m["type"] != "error" for m in messages[:-1])
        return messages[-1], ws.close_code


def test_streamed_frames_are_the_offline_frames_each_once_in_order(server):
    wav = serving.wav_bytes(serving.speech(5.3, seed=2))
    speech, _ = sf.read(io.BytesIO(wav), dtype="int16")  # the very samples of the file generate reads
    pieces = np.cumsum(np.random.default_rng(0).integers(1, 6000, size=20))
    messages = stream(server, speech, START, [p for p in pieces if p < len(speech)])
    ready, motion, done = messages[0], messages[1:-1], messages[-1]
    assert ready["type"] == "ready" and ready["settings"]["emotion"] == "happiness"
    assert done == {"type": "done", "frames": round(5.3 * 15)}
    assert [m["start"] for m in motion] == list(np.cumsum([0] + [m["count"] for m in motion[:-1]]))
    assert all(m["count"] == len(m["rotations"]) == len(m["root"]) and m["fps"] == 15.0 for m in motion)
    with server.client() as client:
        fields = {"emotion": "happiness", "steps": "3", "seed": "4", "format": "json",
                  "schedule": "sequential"}
        offline = client.post("/v1/generate", files={"audio": ("a.wav", wav)},
                              data=fields).json()
    rotations = np.concatenate([m["rotations"] for m in motion])  # (T, J, 4)
    assert rotations.shape == (done["frames"], len(ready["joints"]), 4)
    assert ready["joints"] == offline["joints"]
    np.testing.assert_allclose(rotations, offline["rotations"], atol=1e-6)
    np.testing.assert_allclose(np.concatenate([m["root"] for m in motion]), offline["root"], atol=1e-6)


def test_a_stream_samples_with_dpmpp_and_linear_spacing_as_generate_does(server):
    wav = serving.wav_bytes(serving.speech(3.0, seed=5))
    speech, _ = sf.read(io.BytesIO(wav), dtype="int16")
    settings = {"sampler": "dpmpp", "spacing": "linear", "steps": 3}
    messages = stream(server, speech, {"sample_rate": 16000, **settings}, [20000])
    assert {key: messages[0]["settings"][key] for key in settings} == settings
    with server.client() as client:
        fields = {**settings, "steps": "3", "format": "json", "schedule": "sequential"}
        offline = client.post("/v1/generate", files={"audio": ("a.wav", wav)}, data=fields).json()
    rotations = np.concatenate([m["rotations"] for m in messages if m["type"] == "motion"])
    np.testing.assert_allclose(rotations, offline["rotations"], atol=1e-6)


def test_audio_at_another_rate_gives_frames_for_its_duration(server):
    speech = serving.speech(2.0)[::2]  # 8 kHz
    messages = stream(server, speech, {"sample_rate": 8000, "steps": 1}, [4000])
    assert messages[-1] == {"type": "done", "frames": 30}
    assert sum(m["count"] for m in messages if m["type"] == "motion") == 30


@pytest.mark.parametrize(("first", "problem"), [
    ("hello", "start message: "),
    ('["sample_rate", 16000]', "start message: "),
    ("{}", "start message: sample_rate: Field required"),
    ('{"sample_rate": 16000, "colour": "red"}', "start message: colour: Extra inputs are not permitted"),
    ('{"sample_rate": 16000, "steps": 0}', "steps: Input should be greater than or equal to 1"),
    ('{"sample_rate": 16000, "mode": "psychic"}', "start message: mode 'psychic' is not one this model"),
    ('{"sample_rate": 16000, "mode": "lookahead"}', "'lookahead' is not one this model streams in (exact)"),
    ('{"sample_rate": 16000, "lookahead": 0.5}', "lookahead is for mode='lookahead'"),
    ('{"sample_rate": 16000, "emotion": "joy"}', "unknown beat label 'joy'; valid: neutral"),
])
def test_a_malformed_start_message_is_refused(server, first, problem):
    error, code = refused(server, first)
    assert problem in error["message"] and code == 4400
    assert_a_new_stream_works(server)


def test_audio_before_the_start_message_is_refused(server):
    error, code = refused(server, serving.pcm16(serving.speech(0.2)))
    assert error["message"].startswith("audio arrived before the start message") and code == 4400
    assert_a_new_stream_works(server)


def test_a_text_message_where_audio_is_expected_is_refused(server):
    error, code = refused(server, json.dumps(START), serving.pcm16(serving.speech(0.5)), '{"type": "pause"}')
    assert error["message"].startswith("a text message where audio was expected") and code == 4400
    assert_a_new_stream_works(server)


def test_an_odd_number_of_pcm_bytes_is_refused(server):
    error, code = refused(server, json.dumps(START), serving.pcm16(serving.speech(0.5))[:-1])
    assert error["message"] == "a binary message of 15999 bytes: PCM16 audio comes in whole 2-byte samples"
    assert code == 4400
    assert_a_new_stream_works(server)


def test_a_client_gone_silent_is_closed_after_the_idle_timeout(server):
    for sends in ([], [json.dumps(START), serving.pcm16(serving.speech(0.5))]):
        error, code = refused(server, *sends)
        assert error["message"] == "nothing received for 3 s; closing the stream" and code == 4408
    assert_a_new_stream_works(server)


def test_more_streams_than_the_limit_are_refused_at_once(server):
    with connect(server.ws_url) as first, connect(server.ws_url) as second:
        for ws in (first, second):
            ws.send(json.dumps(START))
            assert json.loads(ws.recv(timeout=60))["type"] == "ready"  # both places are free by now
        with connect(server.ws_url) as third:
            [error] = serving.until_close(third, timeout=10)
            assert error["message"] == "the server is serving its limit of 2 streams; try again later"
            assert third.close_code == 4429
    assert_a_new_stream_works(server)


def first_replies(server, count: int) -> list[str]:
    """Open ``count`` streams at once; the type of each one's first reply ("closed" if none came)."""
    with contextlib.ExitStack() as streams:
        replies = []
        for _ in range(count):
            ws = streams.enter_context(connect(server.ws_url))
            try:
                ws.send(json.dumps(START))
                replies.append(json.loads(ws.recv(timeout=60))["type"])
            except ConnectionClosed:
                replies.append("closed")
        return replies


def test_a_client_that_disconnects_mid_stream_frees_its_place(server):
    for _ in range(2):  # as many as the limit: both places must come back
        with connect(server.ws_url) as ws:
            ws.send(json.dumps(START))
            assert json.loads(ws.recv(timeout=60))["type"] == "ready"
            ws.send(serving.pcm16(serving.speech(3.0)))
            ws.socket.shutdown(socket.SHUT_RDWR)  # gone without a closing handshake
    deadline = time.monotonic() + 60
    while (replies := first_replies(server, 2)) != ["ready", "ready"] and time.monotonic() < deadline:
        time.sleep(0.5)  # the work already pushed finishes before a place is given back
    assert replies == ["ready", "ready"]
    assert_a_new_stream_works(server)
    assert "Traceback" not in server.output()


def test_a_stream_longer_than_the_audio_limit_is_refused(server):
    # The shared server accepts 0.5 minutes; 31 s of silence in one-second messages goes over it.
    second = serving.pcm16(np.zeros(16000, np.float32))
    error, code = refused(server, json.dumps({**START, "steps": 1}), *[second] * 31)
    assert error["message"] == "the stream's audio is longer than the 0.5 minutes this server accepts"
    assert code == 4413
    assert_a_new_stream_works(server)
