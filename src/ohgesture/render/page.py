"""The offline web viewer: one self-contained HTML file with the motion, the speech and the player in it.

The page template, style and script are package data in ``render/viewer/``; this module fills in the
motion (JSON) and the speech (a base64 ``data:`` URI), so the page needs nothing but a browser: no
server, no network (its Content-Security-Policy forbids fetching anything).
"""

from __future__ import annotations

import base64
import html
import json
import re
from importlib.resources import files
from pathlib import Path

import numpy as np

from ohgesture.atomic import atomic_write_text
from ohgesture.errors import InputFileError
from ohgesture.features.audio import SAMPLE_RATE
from ohgesture.motion.motion import Motion
from ohgesture.render.body import body_drawing
from ohgesture.render.scene import floor_grid, joint_side, motion_bounds
from ohgesture.render.soundtrack import soundtrack, wav_bytes

POSITION_UNIT = 0.001
"""Positions are stored as whole multiples of this many file units (0.01 mm for a file in cm): JSON
integers are about half as long as the floats they replace, and far finer than any capture."""

_PLACEHOLDER = re.compile(r"\{\{(\w+)\}\}")


def _viewer_file(name: str) -> str:
    return files("ohgesture.render").joinpath("viewer", name).read_text(encoding="utf-8")


def motion_payload(motion: Motion, style: str = "body") -> dict[str, object]:
    """What the page's script reads: skeleton, frame rate, bounds, floor and joint positions (T*J*3,);
    for the body style also the mannequin (bones, radii, the End Sites' and head's points (T*E*3,))."""
    positions = motion.global_positions()  # (T, J, 3)
    bounds = motion_bounds(positions)
    payload: dict[str, object] = {"style": style}
    if style == "body":
        drawing = body_drawing(motion)
        extra = drawing.points[:, motion.skeleton.num_joints:]  # (T, E, 3)
        payload["body"] = {
            "bones": drawing.bones.tolist(), "radii": np.round(drawing.radii, 3).tolist(),
            "sides": drawing.sides.tolist(), "head": drawing.head,
            "headRadius": round(drawing.head_radius, 3),
            "points": np.rint(extra / POSITION_UNIT).astype(np.int64).ravel().tolist(),
        }
    return payload | {
        "fps": motion.fps,
        "frames": motion.num_frames,
        "names": motion.skeleton.names,
        "parents": motion.skeleton.parents.tolist(),
        "sides": [joint_side(name) for name in motion.skeleton.names],
        "bounds": np.round(bounds, 3).tolist(),
        "floor": np.round(floor_grid(bounds).reshape(-1, 6), 3).tolist(),
        "unit": POSITION_UNIT,
        "positions": np.rint(positions / POSITION_UNIT).astype(np.int64).ravel().tolist(),
    }


def _script_json(payload: dict[str, object]) -> str:
    """Compact JSON that cannot end its ``<script>`` element early (no ``<`` in the text)."""
    return json.dumps(payload, separators=(",", ":")).replace("<", "\\u003c")


def _audio_element(samples: np.ndarray) -> str:
    encoded = base64.b64encode(wav_bytes(samples, SAMPLE_RATE)).decode("ascii")
    return f'<audio id="speech" preload="auto" src="data:audio/wav;base64,{encoded}"></audio>'


def viewer_html(motion: Motion, audio: str | Path | np.ndarray | None = None,
                title: str | None = None, style: str = "body") -> str:
    """The whole page as text; see :func:`build_viewer`."""
    samples = None if audio is None else soundtrack(audio, motion.duration)
    parts = {
        "title": html.escape(title or "ohgesture viewer"),
        "style": _viewer_file("viewer.css"),
        "script": _viewer_file("viewer.js"),
        "motion": _script_json(motion_payload(motion, style)),
        "audio": "" if samples is None else _audio_element(samples),
    }
    # One pass, so text put in (a title with braces, say) is never read as a placeholder itself.
    return _PLACEHOLDER.sub(lambda match: parts[match.group(1)], _viewer_file("viewer.html"))


def build_viewer(motion: Motion, out_html: str | Path, audio: str | Path | np.ndarray | None = None,
                 title: str | None = None, style: str = "body") -> Path:
    """Write a self-contained offline viewer page for ``motion`` to ``out_html`` (atomically).

    The page draws the mannequin (``style="body"``: a thick stroke per bone, a disc for the head, far
    parts first) or the bones (``"sticks"``) on a canvas through its own perspective camera (drag to
    orbit, wheel to zoom), with play/pause (button or space), a scrubber and a time readout.
    ``audio`` (a file, or mono float32 samples at 16 kHz) is cut or padded to the motion, embedded as
    WAV, and drives the animation clock while it plays.
    """
    out_html = Path(out_html)
    page = viewer_html(motion, audio, title, style)
    try:
        atomic_write_text(out_html, page)
    except OSError as error:
        raise InputFileError(out_html, f"cannot write the page ({error.strerror or error})") from None
    return out_html
