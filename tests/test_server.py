"""``ohgesture serve`` over HTTP: a real server process on 127.0.0.1, talked to with httpx.

Generation must give what ``ohgesture generate`` gives for the same inputs and seed (run here on the
server's thread count, as docs/serving.md promises); bad uploads get 400 naming the problem, uploads
over the limits 413; a token guards every ``/v1/`` route; the process refuses unsafe or impossible
start-ups with one line, and stops cleanly on SIGTERM and SIGINT.
"""

from __future__ import annotations

import io
import json
import signal
import socket

import numpy as np
import pytest
import serving
import torch
from websockets.sync.client import connect

from ohgesture.cli import main
from ohgesture.export import metres_per_unit, read_gltf
from ohgesture.motion import read_bvh

GENERATE = {"emotion": "happiness", "emotion_to": "sadness", "mix": "0.3", "guidance": "1.5", "steps": "3",
            "seed": "5", "speaker": "ava", "smooth": "4"}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return serving.tiny_checkpoint(tmp_path_factory)


@pytest.fixture(scope="module")
def server(request, tmp_path_factory):
    return serving.shared_server(request.config, tmp_path_factory, *serving.SHARED_FLAGS)


@pytest.fixture(scope="module")
def client(server):
    with server.client() as client:
        yield client


@pytest.fixture(scope="module")
def talk(tmp_path_factory):
    path = tmp_path_factory.mktemp("talk") / "talk.wav"
    path.write_bytes(serving.wav_bytes(serving.speech(5.3)))
    return path


def post(client, audio: bytes, name: str = "talk.wav", **fields):
    return client.post("/v1/generate", files={"audio": (name, audio)}, data=fields)


def generate_here(client, *argv: str) -> int:
    """``ohgesture generate ARGV`` in this process, on the server's torch thread count (``GET /v1/model``):
    a batch's float sums are split across threads, so their last bits depend on the count."""
    threads = torch.get_num_threads()
    torch.set_num_threads(client.get("/v1/model").json()["threads"])
    try:
        return main(["generate", *argv])
    finally:
        torch.set_num_threads(threads)


def test_health_and_the_model_description(client, checkpoint):
    assert client.get("/v1/health").json() == {"status": "ok"}
    info = client.get("/v1/model").json()
    skeleton = read_bvh(checkpoint / "skeleton.bvh").skeleton
    assert info["joints"] == skeleton.names and info["parents"] == skeleton.parents.tolist()
    np.testing.assert_allclose(info["offsets"], skeleton.offsets)
    assert (info["family"], info["fps"], info["clip_frames"], info["text"]) == ("ohgesture", 15.0, 40, False)
    assert "happiness" in info["emotions"] and info["audio_features"] == ["acoustic"]
    assert info["speakers"] == ["ava"] and "exact" in info["stream_modes"]


def test_generated_bvh_is_byte_for_byte_what_the_command_writes(client, checkpoint, talk, tmp_path):
    out = tmp_path / "cli.bvh"
    flags = [item for key, value in GENERATE.items() for item in (f"--{key.replace('_', '-')}", value)]
    assert generate_here(client, "--checkpoint", str(checkpoint), "--audio", str(talk), *flags,
                         "--out", str(out)) == 0
    response = post(client, talk.read_bytes(), **GENERATE)
    assert response.status_code == 200, response.text
    assert response.content == out.read_bytes()
    assert 'filename="talk.bvh"' in response.headers["content-disposition"]
    assert read_bvh(out).num_frames == round(5.3 * 15)


def test_every_sampler_and_spacing_of_the_command_is_served_as_the_command_runs_it(client, checkpoint, talk,
                                                                                   tmp_path):
    out = tmp_path / "dpmpp.bvh"
    assert generate_here(client, "--checkpoint", str(checkpoint), "--audio", str(talk), "--sampler", "dpmpp",
                         "--spacing", "linear", "--steps", "3", "--seed", "5", "--out", str(out)) == 0
    response = post(client, talk.read_bytes(), sampler="dpmpp", spacing="linear", steps="3", seed="5")
    assert response.status_code == 200, response.text
    assert response.content == out.read_bytes()
    assert response.content != post(client, talk.read_bytes(), sampler="dpmpp", steps="3", seed="5").content
    assert response.content != post(client, talk.read_bytes(), sampler="ddim", spacing="linear", steps="3",
                                    seed="5").content


def test_npz_and_json_hold_the_commands_arrays(client, checkpoint, talk, tmp_path):
    npz = tmp_path / "cli.npz"
    assert generate_here(client, "--checkpoint", str(checkpoint), "--audio", str(talk), "--steps", "2",
                         "--seed", "9", "--out", str(tmp_path / "cli.bvh"), "--npz", str(npz)) == 0
    expected = np.load(npz)
    served = np.load(io.BytesIO(post(client, talk.read_bytes(), steps="2", seed="9", format="npz").content))
    assert set(served.files) == set(expected.files)
    for name in expected.files:
        assert np.array_equal(served[name], expected[name]), name
    payload = post(client, talk.read_bytes(), steps="2", seed="9", format="json").json()
    assert payload["frames"] == len(payload["rotations"]) == len(payload["root"]) == round(5.3 * 15)
    assert payload["joints"] == expected["joints"].tolist() and payload["fps"] == 15.0
    assert np.array_equal(np.float32(payload["rotations"]), expected["rotations"])
    assert np.array_equal(payload["root"], expected["root"])


def test_glb_is_byte_for_byte_what_the_command_writes_and_reads_back_as_the_bvh(client, checkpoint, talk,
                                                                               tmp_path):
    out = tmp_path / "cli.glb"
    assert generate_here(client, "--checkpoint", str(checkpoint), "--audio", str(talk), "--steps", "2",
                         "--seed", "9", "--out", str(out)) == 0
    response = post(client, talk.read_bytes(), steps="2", seed="9", format="glb")
    assert response.headers["content-type"] == "model/gltf-binary"
    assert response.content == out.read_bytes()
    bvh = tmp_path / "served.bvh"
    bvh.write_bytes(post(client, talk.read_bytes(), steps="2", seed="9").content)
    motion = read_bvh(bvh)  # angles rounded to 1e-6 degrees, hence the tolerance below
    back = read_gltf(out)
    assert back.num_frames == motion.num_frames
    np.testing.assert_allclose(back.global_positions(), motion.global_positions() * metres_per_unit(
        motion.skeleton, None), atol=1e-5)


def test_bad_uploads_get_400_naming_the_file_and_the_problem(client, talk):
    audio = talk.read_bytes()
    cases = [
        (post(client, b"HIERARCHY\nROOT Hips\n", "take.bvh"), "audio 'take.bvh': not a readable audio file"),
        (post(client, b"", "empty.wav"), "audio 'empty.wav': not a readable audio file"),
        (post(client, serving.wav_bytes(np.zeros(0, np.float32)), "none.wav"), "contains no audio samples"),
        (post(client, audio[: len(audio) // 2], "cut.wav"), "audio 'cut.wav': truncated"),
        (post(client, audio, emotion="joy"), "unknown beat label 'joy'; valid: neutral"),
        (post(client, audio, steps="many"), "steps: Input should be a valid integer"),
        (post(client, audio, sampler="euler"), "sampler: Input should be 'ddpm', 'ddim' or 'dpmpp'"),
        (post(client, audio, spacing="even"), "spacing: Input should be 'auto', 'sqrt' or 'linear'"),
        (post(client, audio, format="fbx"), "format 'fbx' is not one of bvh, npz, json, glb"),
        (post(client, audio, mix="0.5"), "emotion_to and mix go together"),
        (post(client, audio, colour="red"), "colour: Extra inputs are not permitted"),
        (client.post("/v1/generate", files={"speech": ("a.wav", audio)}), "unknown file field(s) speech"),
        (client.post("/v1/generate", data={"steps": "2"}), "send the request as multipart/form-data"),
        (client.post("/v1/generate", content=b"{}", headers={"content-type": "application/json"}),
         "multipart/form-data"),
    ]
    for response, problem in cases:
        assert response.status_code == 400, (problem, response.text)
        assert problem in response.json()["detail"], response.text
    assert post(client, audio, steps="1").status_code == 200  # and the server goes on serving


def test_uploads_over_the_limits_get_413(client):
    big = serving.wav_bytes(serving.speech(40.0))  # 1.3 MB, over the 1 MB limit
    response = post(client, big)
    assert response.status_code == 413 and "more than the limit of 1048576" in response.json()["detail"]
    long = serving.wav_bytes(np.zeros(8000 * 40, np.float32), rate=8000, subtype="PCM_U8")  # 40 s, 320 kB
    response = post(client, long, "long.wav")
    assert response.status_code == 413
    assert response.json()["detail"] == "audio 'long.wav': 40.0 s of audio, more than the limit of 30 s"
    assert post(client, serving.wav_bytes(serving.speech(1.0)), steps="1").status_code == 200


@pytest.fixture(scope="module")
def guarded(checkpoint, tmp_path_factory):
    """A server with a token and the default limits, whose temporary folder and working folder are
    ``scratch``, an empty folder: a request that wrote anything on the disk would show there."""
    scratch = tmp_path_factory.mktemp("scratch")
    log = tmp_path_factory.mktemp("guarded") / "serve.log"
    server = serving.start_server(checkpoint, log, token="s3cret", env={"TMPDIR": str(scratch)}, cwd=scratch)
    server.scratch = scratch
    yield server
    server.stop()


@pytest.mark.slow
def test_a_request_writes_nothing_on_the_servers_disk(guarded):
    stereo = np.stack([serving.speech(16.0)] * 2, axis=1)
    upload = serving.wav_bytes(np.repeat(stereo, 3, axis=0), rate=48000)  # 3 MB: Starlette would spool it
    assert len(upload) > 3_000_000
    with guarded.client() as client:
        response = post(client, upload, "big.wav", steps="1", format="npz")
    assert response.status_code == 200
    assert np.load(io.BytesIO(response.content))["rotations"].shape[0] == round(16.0 * 15)
    assert list(guarded.scratch.iterdir()) == []


@pytest.mark.slow
def test_with_a_token_every_api_route_and_stream_needs_it(guarded, talk):
    server = guarded
    with server.client(Authorization="") as anonymous, server.client(Authorization="Bearer wrong") as wrong, \
            server.client() as allowed:
        for client in (anonymous, wrong):
            assert client.get("/v1/health").status_code == 401
            assert client.get("/v1/model").status_code == 401
            response = post(client, talk.read_bytes())
            assert response.status_code == 401 and "bearer token" in response.json()["detail"]
            assert response.headers["www-authenticate"] == "Bearer"
        assert anonymous.get("/").status_code == 200  # the page itself holds nothing
        assert allowed.get("/v1/health").json() == {"status": "ok"}
        assert post(allowed, talk.read_bytes(), steps="1").status_code == 200
    start = json.dumps({"sample_rate": 16000})
    for url, headers in ((server.ws_url, {}), (server.ws_url + "?token=wrong", {})):
        with connect(url, additional_headers=headers) as ws:
            [message] = serving.until_close(ws)
            assert message["type"] == "error" and message["message"].startswith("missing or wrong token")
            assert ws.close_code == 4401
    for url, headers in ((server.ws_url + "?token=s3cret", {}),
                         (server.ws_url, {"Authorization": "Bearer s3cret"})):
        with connect(url, additional_headers=headers) as ws:
            ws.send(start)
            assert json.loads(ws.recv())["type"] == "ready"


def test_listening_beyond_loopback_needs_a_token(checkpoint, capsys):
    assert main(["serve", "--checkpoint", str(checkpoint), "--host", "0.0.0.0"]) == 2
    error = capsys.readouterr().err.strip()
    assert error == "ohgesture serve: error: listening on 0.0.0.0 (not loopback) needs --token, so that " \
                    "only clients with the token can use the model"


def test_a_port_in_use_is_one_line(checkpoint, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["serve", "--checkpoint", str(checkpoint), "--port", str(port)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1
    assert error[0].startswith(f"ohgesture serve: error: cannot listen on 127.0.0.1:{port} (")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_tells_open_streams_and_exits_cleanly(sig, checkpoint, tmp_path):
    server = serving.start_server(checkpoint, tmp_path / "serve.log")
    try:
        with connect(server.ws_url) as ws, connect(server.ws_url) as waiting:  # one not started yet
            ws.send(json.dumps({"sample_rate": 16000}))
            assert json.loads(ws.recv())["type"] == "ready"
            ws.send(serving.pcm16(serving.speech(1.0)))
            server.process.send_signal(sig)
            for client in (ws, waiting):
                messages = serving.until_close(client)
                assert messages[-1] == {"type": "error", "message": "the server is shutting down"}
                assert client.close_code == 4503
        assert server.process.wait(timeout=30) == 0
        assert f"stopped ({sig.name})" in server.output()
    finally:
        server.stop(signal.SIGKILL)
