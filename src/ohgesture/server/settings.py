"""What ``ohgesture serve`` is told on its command line, beyond the checkpoint and the address."""

from __future__ import annotations

from dataclasses import dataclass

MEGABYTE = 1024 * 1024


@dataclass(frozen=True)
class ServeSettings:
    """token: required as ``Authorization: Bearer TOKEN`` (or ``?token=`` on a stream) when set;
    max_sessions: live streams at once (one more is refused at once, never queued);
    max_upload_bytes / max_audio_seconds: the largest request body and the longest audio accepted;
    idle_timeout: seconds a stream may stay silent before it is closed."""

    token: str | None = None
    max_sessions: int = 4
    max_upload_bytes: int = 50 * MEGABYTE
    max_audio_seconds: float = 30 * 60.0
    idle_timeout: float = 30.0
