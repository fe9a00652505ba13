"""One live stream (``WS /v1/stream``): start message, audio in, final motion frames out.

The model's work (``GestureStream.push`` / ``end``, and turning the chunks into JSON) runs on a thread
of the session's own, so the event loop keeps reading every session's audio and answering health
checks. Audio is pushed a quarter of a second or more at a time; what arrives while the thread is busy
is queued and handed over in one piece at the next push, so a stream that falls behind catches up
instead of piling up work.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections.abc import Awaitable, Callable
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from typing import Any

import numpy as np
from starlette.websockets import WebSocket, WebSocketDisconnect

from ohgesture.errors import OhgestureError
from ohgesture.pipeline import GesturePipeline
from ohgesture.server.auth import authorised
from ohgesture.server.protocol import (
    CLOSE_BAD_MESSAGE,
    CLOSE_BUSY,
    CLOSE_IDLE,
    CLOSE_INTERNAL,
    CLOSE_NORMAL,
    CLOSE_SHUTDOWN,
    CLOSE_TOO_LONG,
    CLOSE_UNAUTHORISED,
    StartMessage,
    StreamError,
    done_message,
    error_message,
    is_end,
    motion_message,
    parse_start,
    pcm16,
    ready_message,
)
from ohgesture.server.settings import ServeSettings

logger = logging.getLogger("ohgesture.server")
END = None  # queued after the last audio when the client sends the end message
# Each push has a fixed cost besides its audio's (20 s in 100 ms pieces cost twice the CPU of 1 s pieces
# on this project's 2-core machine): smaller pieces wait for more, which delays a frame by at most this.
PUSH_SECONDS = 0.25


class Sessions:
    """The open streams: at most ``limit`` at once; :meth:`stop_all` ends them (at shutdown)."""

    def __init__(self, limit: int):
        self.limit = limit
        self.stops: set[asyncio.Event] = set()

    def open(self) -> asyncio.Event | None:
        """A new session's stop signal, or None when ``limit`` sessions are open already."""
        if len(self.stops) >= self.limit:
            return None
        stop = asyncio.Event()
        self.stops.add(stop)
        return stop

    def close(self, stop: asyncio.Event) -> None:
        self.stops.discard(stop)

    async def stop_all(self, timeout: float = 10.0) -> None:
        """Tell every session to end (each sends its error and closes), and wait for them to go."""
        for stop in self.stops:
            stop.set()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while self.stops and loop.time() < deadline:
            await asyncio.sleep(0.05)


def dumps(message: dict) -> str:
    return json.dumps(message, separators=(",", ":"))


async def serve_stream(websocket: WebSocket, pipe: GesturePipeline, info: dict, settings: ServeSettings,
                       sessions: Sessions) -> None:
    """Run one stream to its end; any failure ends only this stream, with an error and a 4xxx close."""
    await websocket.accept()
    if not authorised(websocket, settings.token, allow_query=True):
        await _fail(websocket, StreamError(CLOSE_UNAUTHORISED, "missing or wrong token (send "
                                           "'Authorization: Bearer TOKEN' or '?token=TOKEN')"))
        return
    stop = sessions.open()
    if stop is None:
        await _fail(websocket, StreamError(CLOSE_BUSY, f"the server is serving its limit of "
                                           f"{sessions.limit} streams; try again later"))
        return
    executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ohgesture-stream")

    async def release() -> None:
        # A push still running finishes before the place is given to someone else.
        await asyncio.to_thread(executor.shutdown, wait=True)
        sessions.close(stop)

    try:
        await _run(websocket, pipe, info, settings, stop, executor)
    except StreamError as error:
        await _fail(websocket, error)
    except WebSocketDisconnect:
        logger.info("a stream's client went away")
    except Exception as error:
        logger.exception("stream failed")
        await _fail(websocket, StreamError(CLOSE_INTERNAL, f"internal error: {error}"))
    else:
        await release()  # before the close, so a client that reconnects at once finds its place free
        await websocket.close(CLOSE_NORMAL)
    finally:
        await release()


async def _run(websocket: WebSocket, pipe: GesturePipeline, info: dict, settings: ServeSettings,
               stop: asyncio.Event, executor: ThreadPoolExecutor) -> None:
    first = await _unless_stopped(stop, _receive(websocket, settings.idle_timeout))
    start = parse_start(first.get("text"))
    if start.mode not in info["stream_modes"]:
        raise StreamError(CLOSE_BAD_MESSAGE, f"start message: mode {start.mode!r} is not one this model "
                                             f"streams in ({', '.join(info['stream_modes'])})")
    stream = await _unless_stopped(stop, _off_loop(executor, partial(_open_stream, pipe, start)))
    await websocket.send_text(dumps(ready_message(info, start)))
    queue: asyncio.Queue[np.ndarray | None] = asyncio.Queue()
    receiver = asyncio.create_task(_receive_audio(websocket, queue, settings.idle_timeout,
                                                  settings.max_audio_seconds, start.sample_rate))
    generator = asyncio.create_task(_generate(websocket, stream, queue, executor, start.sample_rate))
    try:
        await _unless_stopped(stop, _first_failure_or(generator, receiver))
    finally:
        receiver.cancel()
        generator.cancel()


async def _unless_stopped(stop: asyncio.Event, work: Awaitable[Any]) -> Any:
    """The result of ``work``, unless the server stops first (then ``work`` is cancelled)."""
    task = asyncio.ensure_future(work)
    stopped = asyncio.create_task(stop.wait())
    try:
        done, _ = await asyncio.wait({task, stopped}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        stopped.cancel()
        task.cancel()  # a no-op once it is done
    if task not in done:
        raise StreamError(CLOSE_SHUTDOWN, "the server is shutting down")
    return task.result()


async def _first_failure_or(main: asyncio.Task, helper: asyncio.Task) -> None:
    """Wait for ``main``; an exception of ``helper`` (which may finish first, quietly) ends it sooner."""
    pending = {main, helper}
    while main in pending:
        done, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            task.result()  # re-raises a stream error or the client's disconnect


def _open_stream(pipe: GesturePipeline, start: StartMessage):
    from ohgesture.streaming import GestureStream

    return GestureStream(pipe, sample_rate=start.sample_rate, mode=start.mode, lookahead=start.lookahead,
                         emotion=start.emotion, emotion_to=start.emotion_to, mix=start.mix,
                         guidance=start.guidance, steps=start.steps, spacing=start.spacing,
                         sampler=start.sampler, seed=start.seed, speaker=start.speaker)


async def _off_loop(executor: ThreadPoolExecutor, work: Callable[[], Any]) -> Any:
    """``work()`` on the session's thread; the user's own mistakes become the stream's error message."""
    try:
        return await asyncio.get_running_loop().run_in_executor(executor, work)
    except OhgestureError as error:
        raise StreamError(CLOSE_BAD_MESSAGE, str(error)) from None


async def _receive(websocket: WebSocket, idle_timeout: float) -> dict:
    """The next message from the client (``{"text": ...}`` or ``{"bytes": ...}``)."""
    try:
        message = await asyncio.wait_for(websocket.receive(), idle_timeout)
    except TimeoutError:
        problem = f"nothing received for {idle_timeout:g} s; closing the stream"
        raise StreamError(CLOSE_IDLE, problem) from None
    if message["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(message.get("code", 1000))
    return message


async def _receive_audio(websocket: WebSocket, queue: asyncio.Queue, idle_timeout: float,
                         max_seconds: float, sample_rate: int) -> None:
    """Queue the client's audio until its end message. More than ``max_seconds`` of audio in all (the
    uploads' limit) ends the stream, so a client sending faster than the model works cannot make the
    queue grow without bound."""
    limit = round(max_seconds * sample_rate)
    received = 0
    while True:
        message = await _receive(websocket, idle_timeout)
        if message.get("bytes") is not None:
            samples = pcm16(message["bytes"])
            received += len(samples)
            if received > limit:
                raise StreamError(CLOSE_TOO_LONG, f"the stream's audio is longer than the "
                                                  f"{max_seconds / 60:g} minutes this server accepts")
            queue.put_nowait(samples)
        elif is_end(message.get("text") or ""):
            queue.put_nowait(END)
            return
        else:
            raise StreamError(CLOSE_BAD_MESSAGE, 'a text message where audio was expected (send PCM16 as '
                                                 'binary messages, then {"type": "end"})')


async def _generate(websocket: WebSocket, stream, queue: asyncio.Queue, executor: ThreadPoolExecutor,
                    sample_rate: int) -> None:
    """Push the queued audio in pieces of at least :data:`PUSH_SECONDS`, send each final chunk, then
    flush and send ``done``."""
    sent = 0
    ended = False
    while not ended:
        audio: list[np.ndarray] = []
        while not ended and (not audio or sum(map(len, audio)) < PUSH_SECONDS * sample_rate):
            audio.append(await queue.get())
            while not queue.empty():
                audio.append(queue.get_nowait())
            ended = audio[-1] is END
            audio = [part for part in audio if part is not END]
        if audio:
            sent = await _send(websocket, await _off_loop(executor, partial(_encoded, stream.push,
                                                                             np.concatenate(audio), sent)))
    sent = await _send(websocket, await _off_loop(executor, partial(_encoded, stream.end, None, sent)))
    await websocket.send_text(dumps(done_message(sent)))


def _encoded(step: Callable, audio: np.ndarray | None, first: int) -> tuple[list[str], int]:
    """Run ``push(audio)`` or ``end()`` and return the motion messages of its chunks and the frames after."""
    chunks = step() if audio is None else step(audio)
    texts = []
    for chunk in chunks:
        texts.append(dumps(motion_message(first, chunk)))
        first += chunk.num_frames
    return texts, first


async def _send(websocket: WebSocket, encoded: tuple[list[str], int]) -> int:
    texts, frames = encoded
    for text in texts:
        await websocket.send_text(text)
    return frames


async def _fail(websocket: WebSocket, error: StreamError) -> None:
    """Send the error and close with its code; a client already gone is left alone."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError, OSError):
        await websocket.send_text(dumps(error_message(error.message)))
        await websocket.close(error.code)
