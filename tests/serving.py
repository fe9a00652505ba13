"""Helpers of the server tests: a tiny trained checkpoint, and ``ohgesture serve`` in a subprocess.

Each server is started once per test session for its settings and shared by the tests that use them
(the memo below), on a free port of 127.0.0.1 picked by the system (``--port 0``, read back from the
line the command prints).
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import soundfile as sf
from websockets.exceptions import ConnectionClosed

import ohgesture
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import SAMPLE_RATE, synthesize_take, write_corpus
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

REPO = Path(__file__).resolve().parents[1]
SOURCE = Path(ohgesture.__file__).resolve().parents[1]  # the server runs the code the tests import
_memo: dict = {}


def tiny_checkpoint(tmp_path_factory) -> Path:
    """A tiny OHGesture checkpoint trained for a few steps on a synthetic corpus (enough for protocols)."""
    if "checkpoint" not in _memo:
        root = tmp_path_factory.mktemp("serve_corpus")
        write_corpus(root, takes=4, seconds=4, seed=3)
        cache = tmp_path_factory.mktemp("serve_cache")
        preprocess("folder", root, cache, PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
        config = load_config(TrainConfig, REPO / "configs" / "ohgesture_tiny.yaml",
                             ["train.steps=5", "train.batch_size=4"])
        run = tmp_path_factory.mktemp("serve_run")
        Trainer(config, cache, run).fit()
        _memo["checkpoint"] = run / "checkpoint"
    return _memo["checkpoint"]


def speech(seconds: float, seed: int = 11) -> np.ndarray:
    """Synthetic speech, 16 kHz float32."""
    return synthesize_take(50, seconds=seconds, seed=seed).audio[: round(seconds * SAMPLE_RATE)]


def wav_bytes(samples: np.ndarray, rate: int = SAMPLE_RATE, subtype: str = "PCM_16") -> bytes:
    buffer = io.BytesIO()
    sf.write(buffer, samples, rate, format="WAV", subtype=subtype)
    return buffer.getvalue()


def pcm16(samples: np.ndarray) -> bytes:
    """Little-endian PCM16 bytes, as a stream client sends them."""
    return np.clip(np.round(samples * 32767), -32768, 32767).astype("<i2").tobytes()


@dataclass
class Server:
    process: subprocess.Popen
    port: int
    log: Path
    token: str | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/v1/stream"

    def client(self, **headers) -> httpx.Client:
        if self.token:
            headers.setdefault("Authorization", f"Bearer {self.token}")
        return httpx.Client(base_url=self.url, headers=headers, timeout=120)

    def output(self) -> str:
        return self.log.read_text()

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 30) -> int:
        """Send ``sig`` and wait for the process to end; its exit status."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
        try:
            return self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


def start_server(checkpoint: Path, log: Path, *flags: str, token: str | None = None,
                 env: dict | None = None, cwd: Path | None = None) -> Server:
    """``ohgesture serve`` on 127.0.0.1, a free port, printing into ``log``; returned once it answers.

    ``env``: variables to set for the server (on top of ours); ``cwd``: the folder it runs in."""
    path = os.pathsep.join([str(SOURCE), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path, **(env or {})}
    command = [sys.executable, "-m", "ohgesture", "serve", "--checkpoint", str(checkpoint),
               "--host", "127.0.0.1", "--port", "0", *flags, *(["--token", token] if token else [])]
    with log.open("w") as out:
        process = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=cwd)
    deadline = time.monotonic() + 90
    while not (found := re.search(r"http://127\.0\.0\.1:(\d+)/", log.read_text())):
        if time.monotonic() > deadline or process.poll() is not None:
            process.kill()
            raise RuntimeError(f"the server did not start: {log.read_text()}")
        time.sleep(0.1)
    server = Server(process, int(found.group(1)), log, token)
    with server.client() as client:
        while True:
            try:
                if client.get("/v1/health").status_code == 200:
                    return server
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline or process.poll() is not None:
                server.stop(signal.SIGKILL)
                raise RuntimeError(f"the server did not answer its health check: {log.read_text()}")
            time.sleep(0.1)


def shared_server(config, tmp_path_factory, *flags: str, token: str | None = None) -> Server:
    """One server per set of flags for the whole test session, stopped when the session ends."""
    key = (flags, token)
    if key not in _memo:
        log = tmp_path_factory.mktemp("serve_log") / "serve.log"
        server = start_server(tiny_checkpoint(tmp_path_factory), log, *flags, token=token)
        _memo[key] = server
        config.add_cleanup(server.stop)
    return _memo[key]


# The settings of the server most tests share: small limits, so that going over them is cheap.
SHARED_FLAGS = ("--max-sessions", "2", "--idle-timeout", "3", "--max-upload-mb", "1",
                "--max-audio-minutes", "0.5")


def until_close(ws, timeout: float = 60) -> list[dict]:
    """Every message the server sends until it closes the stream (its code is then ``ws.close_code``)."""
    messages = []
    while True:
        try:
            messages.append(json.loads(ws.recv(timeout=timeout)))
        except ConnectionClosed:
            return messages
