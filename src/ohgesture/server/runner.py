"""Run the app on uvicorn until SIGINT or SIGTERM, then stop cleanly.

Uvicorn drops open WebSockets at shutdown with code 1012 and no word; here every open stream is told
first (an error message, then close code 4503), and the signal ends the process with status 0 instead
of being raised again.
"""

from __future__ import annotations

import contextlib
import signal
import socket
from collections.abc import Iterator

import uvicorn

from ohgesture.server.session import Sessions

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Server(uvicorn.Server):
    """uvicorn's server, which ends the live streams itself before uvicorn closes the connections."""

    def __init__(self, config: uvicorn.Config, sessions: Sessions):
        super().__init__(config)
        self.sessions = sessions
        self.stop_signal: int | None = None

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        previous = {sig: signal.signal(sig, self.handle_exit) for sig in STOP_SIGNALS}
        try:
            yield
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def handle_exit(self, sig: int, frame) -> None:
        self.stop_signal = sig
        super().handle_exit(sig, frame)

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        await self.sessions.stop_all()
        await super().shutdown(sockets)


def run(app, sessions: Sessions, listening: socket.socket, graceful_seconds: float = 10.0) -> int | None:
    """Serve on the bound socket until a stop signal; return that signal's number."""
    config = uvicorn.Config(app, loop="asyncio", http="h11", ws="websockets-sansio", lifespan="off",
                            log_level="info", timeout_graceful_shutdown=int(graceful_seconds))
    server = Server(config, sessions)
    server.run(sockets=[listening])
    return server.stop_signal


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (port 0: one the system picks); OSError when it cannot."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    listening = socket.socket(family, socket.SOCK_STREAM)
    listening.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        listening.bind((host, port))
        listening.listen(128)
    except OSError:
        listening.close()
        raise
    listening.set_inheritable(True)
    return listening
