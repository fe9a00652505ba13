"""The bearer token: every ``/v1/`` request and stream must carry it when the server was given one.

The page (``/`` and ``/static/``) is public: it holds no data, and a browser cannot put a header on
the request for a page; the page reads ``?token=`` from its own address and sends it on.
"""

from __future__ import annotations

import secrets

from starlette.requests import HTTPConnection

BEARER = "bearer "


def presented_token(connection: HTTPConnection, allow_query: bool) -> str | None:
    """The token a request carries: ``Authorization: Bearer T``, or (streams only) ``?token=T``."""
    header = connection.headers.get("authorization", "")
    if header.lower().startswith(BEARER):
        return header[len(BEARER) :].strip()
    return connection.query_params.get("token") if allow_query else None


def authorised(connection: HTTPConnection, token: str | None, allow_query: bool = False) -> bool:
    """True when no token is required, or the request carries it (compared in constant time)."""
    if token is None:
        return True
    given = presented_token(connection, allow_query)
    return given is not None and secrets.compare_digest(given.encode(), token.encode())
