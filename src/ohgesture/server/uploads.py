"""Request bodies, held in memory and within the limits: nothing a request sends touches the disk.

Starlette spools uploads over 1 MB to a temporary file; here the whole body is read first (refused
with 413 as soon as it passes the limit), parsed with a spool as large as the limit, and handed to the
readers (``load_audio``, ``read_transcript``, which take paths) as an anonymous in-memory file
(``memfd``), so every check of those readers (not audio, empty, truncated) applies unchanged.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass
from pathlib import Path

from fastapi import HTTPException
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException, MultiPartParser
from starlette.requests import Request

from ohgesture.errors import InputFileError, OhgestureError
from ohgesture.features.audio import audio_summary

MAX_FIELDS = 32


@dataclass(frozen=True)
class Upload:
    """A file sent in a multipart field: the client's name for it and its bytes."""

    field: str
    filename: str
    data: bytes

    def describe(self) -> str:
        return f"{self.field} {self.filename!r}" if self.filename else self.field


def too_large(message: str) -> HTTPException:
    return HTTPException(status_code=413, detail=message)


def bad_request(message: str) -> HTTPException:
    return HTTPException(status_code=400, detail=message)


async def read_body(request: Request, limit: int) -> bytes:
    """The whole body, or 413 once it (or its declared length) passes ``limit`` bytes."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise too_large(f"the request has {int(declared)} bytes, more than the limit of {limit}")
    parts, size = [], 0
    async for part in request.stream():
        size += len(part)
        if size > limit:
            raise too_large(f"the request is larger than the limit of {limit} bytes")
        parts.append(part)
    return b"".join(parts)


async def parse_form(request: Request, body: bytes) -> tuple[dict[str, str], dict[str, Upload]]:
    """(text fields, file fields) of a ``multipart/form-data`` body, all in memory."""
    if not request.headers.get("content-type", "").startswith("multipart/form-data"):
        raise bad_request("send the request as multipart/form-data (an 'audio' file and fields)")

    async def chunks() -> AsyncIterator[bytes]:
        yield body

    parser = MultiPartParser(request.headers, chunks(), max_files=MAX_FIELDS, max_fields=MAX_FIELDS)
    parser.spool_max_size = len(body) + 1  # never rolls over to a temporary file on disk
    try:
        form = await parser.parse()
    except MultiPartException as error:
        raise bad_request(f"malformed multipart body: {error.message}") from None
    fields, files = {}, {}
    for name, value in form.multi_items():
        if isinstance(value, UploadFile):
            files[name] = Upload(name, value.filename or "", await value.read())
        else:
            fields[name] = value
    return fields, files


@contextlib.contextmanager
def memory_file(upload: Upload) -> Iterator[Path]:
    """A path to an anonymous in-memory file holding the upload's bytes, gone when the block ends."""
    descriptor = os.memfd_create(upload.filename or upload.field)
    try:
        os.write(descriptor, upload.data)
        yield Path(f"/proc/self/fd/{descriptor}")
    finally:
        os.close(descriptor)


def checked_audio(path: Path, upload: Upload, max_seconds: float) -> None:
    """400 for what is not audio, or is empty or truncated; 413 for audio longer than the limit."""
    duration = audio_summary(path)["duration"]
    if duration > max_seconds:
        raise too_large(f"{upload.describe()}: {duration:.1f} s of audio, more than the limit of "
                        f"{max_seconds:g} s")


def client_error(error: OhgestureError, uploads: dict[str, Upload], paths: dict[str, Path]) -> HTTPException:
    """400 whose message names the upload (as the client named it) rather than the in-memory path."""
    if isinstance(error, InputFileError):
        for name, path in paths.items():
            if error.path == path:
                return bad_request(f"{uploads[name].describe()}: {error.problem}")
    return bad_request(str(error))
