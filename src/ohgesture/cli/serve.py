"""``ohgesture serve``: the model over HTTP and a live WebSocket stream, with a browser page."""

from __future__ import annotations

import argparse
import ipaddress
import os
import signal
from pathlib import Path

from ohgesture.cli.options import COUNT, POSITIVE, number
from ohgesture.errors import OhgestureError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve", help="serve a checkpoint over HTTP and a live WebSocket stream, with a browser page",
        description="Load a checkpoint once and serve it: GET /v1/health, GET /v1/model, POST /v1/generate "
                    "(multipart), WS /v1/stream (live speech in, gestures out) and a browser page at /. "
                    "SIGINT or SIGTERM stops it cleanly.")
    parser.add_argument("--checkpoint", type=Path, required=True, help="checkpoint directory")
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (anything but loopback "
                                                            "needs --token)")
    parser.add_argument("--port", type=number(int, 0, 65535), default=8000,
                        help="TCP port (0: any free one, printed)")
    parser.add_argument("--token", default=os.environ.get("OHGESTURE_TOKEN"),
                        help="bearer token every /v1/ request and stream must carry (default: "
                             "$OHGESTURE_TOKEN)")
    parser.add_argument("--max-sessions", type=COUNT, default=4, help="live streams at once")
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    parser.add_argument("--max-upload-mb", type=POSITIVE, default=50.0, help="largest request body")
    parser.add_argument("--max-audio-minutes", type=POSITIVE, default=30.0, help="longest audio accepted")
    parser.add_argument("--idle-timeout", type=POSITIVE, default=30.0,
                        help="seconds a stream may stay silent before it is closed")
    parser.set_defaults(run=run)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def run(args: argparse.Namespace) -> int:
    from ohgesture.server.settings import MEGABYTE, ServeSettings

    if not is_loopback(args.host) and not args.token:
        raise OhgestureError(f"listening on {args.host} (not loopback) needs --token, so that only "
                             "clients with the token can use the model")
    settings = ServeSettings(token=args.token or None, max_sessions=args.max_sessions,
                             max_upload_bytes=int(args.max_upload_mb * MEGABYTE),
                             max_audio_seconds=args.max_audio_minutes * 60, idle_timeout=args.idle_timeout)
    from ohgesture.pipeline import GesturePipeline
    from ohgesture.server.app import create_app
    from ohgesture.server.runner import bind
    from ohgesture.server.runner import run as run_server
    from ohgesture.server.session import Sessions

    pipe = GesturePipeline.from_pretrained(args.checkpoint, device=args.device)
    sessions = Sessions(settings.max_sessions)
    app = create_app(pipe, settings, sessions)
    try:
        listening = bind(args.host, args.port)
    except OSError as error:
        problem = error.strerror or error
        raise OhgestureError(f"cannot listen on {args.host}:{args.port} ({problem})") from None
    host, port = listening.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    print(f"ohgesture serve: {args.checkpoint} on http://{shown}:{port}/ (Ctrl+C stops)", flush=True)
    stop = run_server(app, sessions, listening)
    name = signal.Signals(stop).name if stop else "end"
    print(f"ohgesture serve: stopped ({name})", flush=True)
    return 0
