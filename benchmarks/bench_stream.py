"""Live streaming over a real WebSocket: ``ohgesture serve`` in a subprocess, speech sent at real-time pace.

For the tiny demo model (ohgesture_tiny) and the paper-size OHGesture (ZEGGS settings, random weights:
one training step), DDIM 10 steps: time from the first audio sent to the first motion frame; lag p50
and p95 (the wall time a frame arrives minus the wall time its audio was sent); the lag's median minute
by minute (flat = keeps up); the server's peak memory; 4 concurrent streams on the tiny model; and the
look-ahead mode (0.5 s) where the stream engineer's training option exists.

    PYTHONPATH=src python benchmarks/bench_stream.py [--seconds 60] [--long-seconds 300]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from bench_generate import zeggs_cache
from common import data_dir, machine_line
from websockets.sync.client import connect

import ohgesture
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import write_corpus
from ohgesture.errors import ConfigError
from ohgesture.features.audio import SAMPLE_RATE, load_audio
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
CHUNK_SECONDS = 0.1
STEPS = 10


@dataclass
class Run:
    """One stream's record: when each piece of audio was sent, when each frame arrived."""

    fps: float = 0.0
    sends: list[tuple[float, float]] = field(default_factory=list)  # (wall time, seconds sent by then)
    arrivals: list[float] = field(default_factory=list)  # wall time of frame k
    first_audio: float = 0.0
    frames: int = 0
    error: str | None = None

    def lags(self) -> np.ndarray:
        """(N,) seconds: frame k's arrival minus the time the audio at k / fps had been sent."""
        walls, upto = np.array(self.sends).T
        index = np.minimum(np.searchsorted(upto, np.arange(len(self.arrivals)) / self.fps), len(walls) - 1)
        return np.array(self.arrivals) - walls[index]


def stream(url: str, speech: np.ndarray, start: dict) -> Run:
    """Send ``speech`` in 100 ms pieces at real-time pace while receiving; the run's record."""
    run = Run()
    pcm = np.clip(np.round(speech * 32767), -32768, 32767).astype("<i2")
    piece = round(CHUNK_SECONDS * SAMPLE_RATE)
    with connect(url, max_size=None, open_timeout=120) as ws:
        ws.send(json.dumps(start))
        ready = json.loads(ws.recv(timeout=300))
        run.fps = ready["fps"]

        def send() -> None:
            origin = time.perf_counter()
            run.first_audio = origin
            for i, at in enumerate(range(0, len(pcm), piece)):
                time.sleep(max(0.0, origin + i * CHUNK_SECONDS - time.perf_counter()))
                ws.send(pcm[at : at + piece].tobytes())
                run.sends.append((time.perf_counter(), min(len(pcm), at + piece) / SAMPLE_RATE))
            ws.send(json.dumps({"type": "end"}))

        sender = threading.Thread(target=send)
        sender.start()
        while True:
            message = json.loads(ws.recv(timeout=600))
            if message["type"] == "motion":
                run.arrivals.extend([time.perf_counter()] * message["count"])
            elif message["type"] == "done":
                run.frames = message["frames"]
                break
            else:
                run.error = message.get("message")
                break
        sender.join()
    return run


class Server:
    """``ohgesture serve`` on a free port of 127.0.0.1."""

    def __init__(self, checkpoint: Path, log: Path):
        source = Path(ohgesture.__file__).resolve().parents[1]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(source), os.environ.get("PYTHONPATH", "")])}
        command = [sys.executable, "-m", "ohgesture", "serve", "--checkpoint", str(checkpoint), "--port", "0",
                   "--max-sessions", "4", "--idle-timeout", "120"]
        self.log = log
        with log.open("w") as out:
            self.process = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=env)
        while not (found := re.search(r"http://127\.0\.0\.1:(\d+)/", log.read_text())):
            if self.process.poll() is not None:
                raise SystemExit(f"the server did not start:\n{log.read_text()}")
            time.sleep(0.2)
        self.url = f"ws://127.0.0.1:{found.group(1)}/v1/stream"

    def peak_memory_mb(self) -> float:
        status = Path(f"/proc/{self.process.pid}/status").read_text()
        return int(re.search(r"VmHWM:\s+(\d+) kB", status).group(1)) / 1024

    def stop(self) -> None:
        self.process.send_signal(signal.SIGTERM)
        self.process.wait(timeout=60)


def tiny_cache(folder: Path) -> Path:
    if not (folder / "tiny_cache").exists():
        write_corpus(folder / "corpus", takes=4, seconds=6, seed=0)
        preprocess("folder", folder / "corpus", folder / "tiny_cache",
                   PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    return folder / "tiny_cache"


def checkpoint(config: str, cache: Path, out: Path, *overrides: str) -> Path:
    """A model of ``config`` after one or two training steps: its speed, not its skill."""
    Trainer(load_config(TrainConfig, CONFIGS / config, list(overrides)), cache, out).fit()
    return out / "checkpoint"


TINY = ("train.steps=2", "train.batch_size=4")
PAPER = ("train.steps=1", "train.batch_size=2", "data.text=false", "data.stride=20")  # as bench_generate
LOOKAHEAD = "data.audio_lookahead=0.5"  # half the training windows hide the audio after a random frame


def row(name: str, runs: list[Run], seconds: float, memory: float) -> str:
    lags = np.concatenate([r.lags() for r in runs])
    first = max(r.arrivals[0] - r.first_audio for r in runs)
    minutes = [np.median(r.lags()[int(m * 60 * r.fps) : int((m + 1) * 60 * r.fps)])
               for r in runs[:1] for m in range(max(1, int(seconds // 60)))]
    complete = all(r.error is None and r.frames == round(seconds * r.fps) == len(r.arrivals) for r in runs)
    return (f"| {name} | {len(runs)} | {seconds:g} | {first:.2f} | {np.percentile(lags, 50):.2f} | "
            f"{np.percentile(lags, 95):.2f} | {' / '.join(f'{m:.2f}' for m in minutes)} | {memory:.0f} | "
            f"{'yes' if complete else 'NO: ' + str([r.error for r in runs])} |")


def measure(name: str, checkpoint: Path, speech: np.ndarray, streams: int, start: dict, log: Path) -> str:
    server = Server(checkpoint, log)
    try:
        stream(server.url, speech[:SAMPLE_RATE], start)  # warm-up: first-call start-up is not streaming
        runs: list[Run] = [Run()] * streams
        workers = [threading.Thread(target=lambda i=i: runs.__setitem__(i, stream(server.url, speech, start)))
                   for i in range(streams)]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
        return row(name, runs, len(speech) / SAMPLE_RATE, server.peak_memory_mb())
    finally:
        server.stop()


def looped(speech: np.ndarray, seconds: float) -> np.ndarray:
    return np.resize(speech, round(seconds * SAMPLE_RATE)).astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the short streams")
    parser.add_argument("--long-seconds", type=float, default=300.0, help="length of the long stream")
    args = parser.parse_args()
    cpu = re.search(r"model name\s*:\s*(.+)", Path("/proc/cpuinfo").read_text())
    print(f"# {machine_line()}, {cpu.group(1) if cpu else 'CPU model unknown'}, "
          f"load average at start {os.getloadavg()[0]:.1f}")
    speech = load_audio(data_dir() / "zeggs" / "067_Speech_2_x_1_0.wav")
    start = {"sample_rate": SAMPLE_RATE, "emotion": "neutral", "steps": STEPS, "sampler": "ddim"}
    print(f"ZEGGS speech (looped) sent at real-time pace in {CHUNK_SECONDS * 1000:.0f} ms pieces, "
          f"DDIM {STEPS} steps, exact mode unless said")
    print("| model | streams | seconds | first frame (s) | lag p50 (s) | lag p95 (s) | lag p50 by minute (s) "
          "| server peak memory (MB) | every frame once |")
    print("|---|---|---|---|---|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        tiny = checkpoint("ohgesture_tiny.yaml", tiny_cache(folder), folder / "tiny", *TINY)
        short, long = looped(speech, args.seconds), looped(speech, args.long_seconds)
        print(measure("tiny (ohgesture_tiny, 15 fps, 40-frame clips)", tiny, short, 1, start,
                      folder / "a.log"), flush=True)
        print(measure("tiny, 4 concurrent streams", tiny, short, 4, start, folder / "b.log"), flush=True)
        zeggs = zeggs_cache(folder)
        paper = checkpoint("ohgesture_zeggs.yaml", zeggs, folder / "paper", *PAPER)
        print(measure("paper-size OHGesture (ZEGGS, 20 fps, 88-frame clips)", paper, long, 1, start,
                      folder / "c.log"), flush=True)
        ahead = {**start, "mode": "lookahead", "lookahead": 0.5}
        try:
            tiny_ahead = checkpoint("ohgesture_tiny.yaml", tiny_cache(folder), folder / "tiny_ahead", *TINY,
                                    LOOKAHEAD)
            paper_ahead = checkpoint("ohgesture_zeggs.yaml", zeggs, folder / "paper_ahead", *PAPER, LOOKAHEAD)
        except ConfigError as error:
            print(f"| look-ahead 0.5 s | not measured: {error} |", flush=True)
            return
        print(measure("tiny, look-ahead 0.5 s", tiny_ahead, short, 1, ahead, folder / "d.log"), flush=True)
        print(measure("paper-size OHGesture, look-ahead 0.5 s", paper_ahead, short, 1, ahead,
                      folder / "e.log"), flush=True)


if __name__ == "__main__":
    main()
