"""The live stream's protocol (``WS /v1/stream``): the client's messages, the server's, the close codes.

Client: one JSON start message (:class:`StartMessage`), binary messages of little-endian PCM16 mono
audio of any even size, then ``{"type": "end"}``. Server: ``ready`` (the model info and the settings
in force), ``motion`` chunks as soon as their frames are final, ``done`` with the frame count; or one
``error`` and a close with a 4xxx code.
"""

from __future__ import annotations

import json
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ohgesture.generation_options import (
    DEFAULT_PRECISION,
    DEFAULT_SAMPLER,
    DEFAULT_SCHEDULE,
    DEFAULT_SPACING,
    DEFAULT_STEPS,
    PRECISIONS,
    SAMPLERS,
    SCHEDULES,
    SPACINGS,
)
from ohgesture.motion.motion import Motion
from ohgesture.server.formats import frames_payload

CLOSE_NORMAL = 1000
CLOSE_BAD_MESSAGE = 4400
CLOSE_UNAUTHORISED = 4401
CLOSE_IDLE = 4408
CLOSE_TOO_LONG = 4413
CLOSE_BUSY = 4429
CLOSE_INTERNAL = 4500
CLOSE_SHUTDOWN = 4503


class StreamError(Exception):
    """Ends a stream with an error message and a close code; the server goes on serving the others."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


class Controls(BaseModel):
    """The generation settings ``POST /v1/generate`` and a stream share: those of ``ohgesture generate``,
    with its choices and defaults (the samplers, schedules and precisions come from where the command
    takes them)."""

    model_config = ConfigDict(extra="forbid")

    emotion: str | None = None
    emotion_to: str | None = None
    mix: float | None = None
    guidance: float = 1.0
    steps: int = Field(DEFAULT_STEPS, ge=1, le=1000)
    spacing: Literal[SPACINGS] = DEFAULT_SPACING
    sampler: Literal[SAMPLERS] = DEFAULT_SAMPLER
    seed: int = Field(0, ge=0, lt=2**63)
    speaker: str | None = None


class GenerateFields(Controls):
    """The fields of ``POST /v1/generate``: the controls, ``smooth`` (a low-pass cut-off in Hz, which
    needs the whole motion, so a stream has none), ``schedule`` (a stream is always sequential:
    "sequential" gives a stream's frames) and ``precision`` (a stream's single clips run float32)."""

    smooth: float | None = Field(None, gt=0)
    schedule: Literal[SCHEDULES] = DEFAULT_SCHEDULE
    precision: Literal[PRECISIONS] = DEFAULT_PRECISION


class StartMessage(Controls):
    """The first message of a stream. ``lookahead`` (seconds) is for mode ``lookahead``."""

    type: Literal["start"] = "start"
    sample_rate: int = Field(ge=8000, le=192000)
    mode: str = "exact"
    lookahead: float | None = Field(None, gt=0, le=10)


def validation_message(error: ValidationError, what: str) -> str:
    """One line naming each bad field: ``start message: steps: Input should be ...; mode: ...``."""
    problems = []
    for item in error.errors():
        where = ".".join(str(part) for part in item["loc"]) or "message"
        problems.append(f"{where}: {item['msg']}")
    return f"{what}: " + "; ".join(problems)


def parse_start(text: str | None) -> StartMessage:
    """The start message, or a :class:`StreamError` saying what is wrong with it."""
    if text is None:
        raise StreamError(CLOSE_BAD_MESSAGE, "audio arrived before the start message (send the JSON "
                                             "start message first, with at least sample_rate)")
    try:
        return StartMessage.model_validate_json(text)
    except ValidationError as error:
        raise StreamError(CLOSE_BAD_MESSAGE, validation_message(error, "start message")) from None


def is_end(text: str) -> bool:
    """True for the end message ``{"type": "end"}``."""
    try:
        return json.loads(text) == {"type": "end"}
    except ValueError:
        return False


def pcm16(data: bytes) -> np.ndarray:
    """Little-endian PCM16 samples of a binary message, (N,) int16; an odd byte count is an error."""
    if len(data) % 2:
        raise StreamError(CLOSE_BAD_MESSAGE, f"a binary message of {len(data)} bytes: PCM16 audio comes "
                                             "in whole 2-byte samples")
    return np.frombuffer(data, dtype="<i2")


def ready_message(info: dict, start: StartMessage) -> dict:
    return {"type": "ready", **info, "settings": start.model_dump(exclude={"type"})}


def motion_message(first: int, chunk: Motion) -> dict:
    return {"type": "motion", "start": first, "count": chunk.num_frames, "fps": chunk.fps,
            **frames_payload(chunk)}


def done_message(frames: int) -> dict:
    return {"type": "done", "frames": frames}


def error_message(message: str) -> dict:
    return {"type": "error", "message": message}
