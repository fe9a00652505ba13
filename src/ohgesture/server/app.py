"""The FastAPI app: health, model info, one-shot generation, the live stream and the page.

Routes under ``/v1/`` need the bearer token when the server has one (see :mod:`.auth`). Generation runs
on a worker thread, so a long request never blocks the streams or the health check.
"""

from __future__ import annotations

import contextlib
import re
from importlib.resources import files
from pathlib import Path

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Request, Response, WebSocket
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from ohgesture.errors import OhgestureError
from ohgesture.pipeline import GesturePipeline
from ohgesture.server.auth import authorised
from ohgesture.server.formats import FORMATS, MEDIA_TYPES, encode
from ohgesture.server.model_info import model_info
from ohgesture.server.protocol import GenerateFields, validation_message
from ohgesture.server.session import Sessions, serve_stream
from ohgesture.server.settings import ServeSettings
from ohgesture.server.uploads import (
    Upload,
    bad_request,
    checked_audio,
    client_error,
    memory_file,
    parse_form,
    read_body,
)

FILE_FIELDS = ("audio", "transcript")
# The page fetches nothing from elsewhere: scripts, styles and connections stay on this server.
PAGE_POLICY = ("default-src 'self'; script-src 'self'; style-src 'self'; connect-src 'self'; "
               "media-src 'self' blob:; img-src 'self' data:")


def create_app(pipe: GesturePipeline, settings: ServeSettings, sessions: Sessions | None = None) -> FastAPI:
    """The app serving ``pipe``; ``sessions`` (the open streams) is shared with the runner's shutdown."""
    sessions = sessions or Sessions(settings.max_sessions)
    info = model_info(pipe)
    app = FastAPI(title="ohgesture", docs_url=None, redoc_url=None, openapi_url=None)

    def require_token(request: Request) -> None:
        if not authorised(request, settings.token):
            raise HTTPException(401, "missing or wrong bearer token (send 'Authorization: Bearer TOKEN')",
                                headers={"WWW-Authenticate": "Bearer"})

    api = APIRouter(prefix="/v1", dependencies=[Depends(require_token)])

    @api.get("/health")
    def health() -> dict:
        return {"status": "ok"}

    @api.get("/model")
    def model() -> dict:
        return info

    @api.post("/generate")
    async def generate(request: Request) -> Response:
        body = await read_body(request, settings.max_upload_bytes)
        fields, uploads = await parse_form(request, body)
        return await run_in_threadpool(_generate, pipe, fields, uploads, settings)

    @app.websocket("/v1/stream")
    async def stream(websocket: WebSocket) -> None:
        await serve_stream(websocket, pipe, info, settings, sessions)

    @app.get("/", response_class=HTMLResponse)
    def page() -> HTMLResponse:
        html = files("ohgesture.server").joinpath("page", "index.html").read_text(encoding="utf-8")
        return HTMLResponse(html, headers={"Content-Security-Policy": PAGE_POLICY})

    app.include_router(api)
    app.mount("/static", StaticFiles(packages=[("ohgesture.server", "page")]), name="static")
    return app


def _generate(pipe: GesturePipeline, fields: dict[str, str], uploads: dict[str, Upload],
              settings: ServeSettings) -> Response:
    """``ohgesture generate`` for one request: the same call, the file's bytes in the response."""
    file_format = fields.pop("format", "bvh")
    if file_format not in FORMATS:
        raise bad_request(f"format {file_format!r} is not one of {', '.join(FORMATS)}")
    unknown = sorted(set(uploads) - set(FILE_FIELDS))
    if unknown:
        raise bad_request(f"unknown file field(s) {', '.join(unknown)}; send {' and '.join(FILE_FIELDS)}")
    if "audio" not in uploads:
        raise bad_request("the request has no 'audio' file field")
    try:
        controls = GenerateFields.model_validate(fields)
    except ValidationError as error:
        raise bad_request(validation_message(error, "fields")) from None
    audio, transcript = uploads["audio"], uploads.get("transcript")
    with memory_file(audio) as audio_path, _maybe_memory_file(transcript) as transcript_path:
        paths = {"audio": audio_path} | ({"transcript": transcript_path} if transcript else {})
        try:
            checked_audio(audio_path, audio, settings.max_audio_seconds)
            motion = pipe(audio_path, transcript_path, **controls.model_dump())
        except OhgestureError as error:
            raise client_error(error, uploads, paths) from None
    name = re.sub(r"[^\w.-]", "_", Path(audio.filename).stem) or "gestures"
    return Response(encode(motion, file_format), media_type=MEDIA_TYPES[file_format],
                    headers={"Content-Disposition": f'attachment; filename="{name}.{file_format}"'})


def _maybe_memory_file(upload: Upload | None):
    return contextlib.nullcontext() if upload is None else memory_file(upload)
