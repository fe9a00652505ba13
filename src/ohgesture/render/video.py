"""MP4 video of a motion: matplotlib (Agg) draws the skeleton, the ffmpeg of imageio-ffmpeg encodes it.

Frames go to ffmpeg as raw RGBA on its standard input (no image files); the picture is H.264 in
yuv420p, which every player accepts, and the speech, when given, is muxed in as AAC and lasts exactly
as long as the motion. The figure is drawn once; each frame restores the static background (floor,
caption) and redraws only the bones and the time stamp (blitting), which keeps rendering far faster
than real time.
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ohgesture.atomic import atomic_path
from ohgesture.errors import InputFileError
from ohgesture.features.audio import SAMPLE_RATE
from ohgesture.motion.motion import Motion
from ohgesture.motion.resample import resample
from ohgesture.progress import progress_bar
from ohgesture.render.body import BodyDrawing, body_drawing
from ohgesture.render.scene import bone_pairs, floor_grid, joint_side, motion_bounds
from ohgesture.render.soundtrack import soundtrack, wav_bytes

CAMERA_YAW_DEG = 30.0
"""Azimuth of the camera from the front (+Z), towards the character's left: a slight three-quarter view."""
CAMERA_PITCH_DEG = 12.0
"""Elevation of the camera above the horizon."""
FRAME_MARGIN = 0.12
"""Empty border around the body, as a fraction of its larger projected extent."""

BACKGROUND = "#f5f4ef"
FLOOR = "#d9d6ca"
INK = "#2b2b2b"
SIDE_COLOURS = {0: "#3a3a3a", 1: "#2c6fbb", -1: "#d1495b"}  # centre, left, right
BODY_COLOURS = {0: "#9d9c96", 1: "#457dc7", -1: "#d15966"}  # the mannequin's, as in the glTF mesh
STYLES = ("body", "sticks")


def camera_basis(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Rows: the camera's right, up and backward axes in world coordinates (Y up), (3, 3).

    The camera sits on a sphere around the subject at azimuth ``yaw`` from +Z and elevation ``pitch``,
    looking at its centre; ``basis @ (p - centre)`` gives camera coordinates.
    """
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    backward = np.array([np.sin(yaw) * np.cos(pitch), np.sin(pitch), np.cos(yaw) * np.cos(pitch)])
    right = np.cross([0.0, 1.0, 0.0], backward)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(backward, right), backward])


def project(points: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Orthographic projection onto the camera's image plane: (..., 3) -> (..., 2)."""
    return points @ basis[:2].T


def framing(screen: np.ndarray, aspect: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Axis limits that hold every projected point (N, 2) with a margin, at ``aspect`` = width / height."""
    low, high = screen.min(axis=0), screen.max(axis=0)
    centre = (low + high) / 2
    half_height = max((high[0] - low[0]) / aspect, high[1] - low[1], 1e-6) * (0.5 + FRAME_MARGIN)
    half_width = half_height * aspect
    x, y = centre
    return (x - half_width, x + half_width), (y - half_height, y + half_height)


def _frames(motion: Motion, caption: str | None, size: tuple[int, int], style: str = "body"
            ) -> Iterator[memoryview]:
    """RGBA pictures of every frame of ``motion``, each (H, W, 4) bytes, reusing one figure."""
    width, height = size
    basis = camera_basis(CAMERA_YAW_DEG, CAMERA_PITCH_DEG)
    positions = motion.global_positions()  # (T, J, 3)
    screen = project(positions, basis)  # (T, J, 2)
    bones = bone_pairs(motion.skeleton.parents)  # (B, 2)
    colours = [SIDE_COLOURS[joint_side(motion.skeleton.names[child])] for child, _ in bones]
    scale = min(width, height) / 640
    drawing = body_drawing(motion) if style == "body" else None
    framed = screen.reshape(-1, 2)
    if drawing is not None:  # the body reaches a radius beyond its bones' ends
        reach = max(drawing.head_radius, float(drawing.radii.max(initial=0.0)))
        outline = project(drawing.points, basis).reshape(-1, 1, 2) + reach * np.array([[1, 1], [-1, -1]])
        framed = outline.reshape(-1, 2)

    figure = Figure(figsize=(width / 100, height / 100), dpi=100, facecolor=BACKGROUND)
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_axes((0, 0, 1, 1))
    axes.set_axis_off()
    xlim, ylim = framing(framed, width / height)
    axes.set_xlim(*xlim)
    axes.set_ylim(*ylim)
    axes.add_collection(LineCollection(project(floor_grid(motion_bounds(positions)), basis), colors=FLOOR,
                                       linewidths=1.0 * scale))
    if caption:
        axes.text(0.04, 0.96, caption, transform=axes.transAxes, ha="left", va="top", color=INK,
                  fontsize=18 * scale)
    skeleton = axes.add_collection(LineCollection([], colors=colours, linewidths=3.5 * scale,
                                                  capstyle="round", animated=True))
    points_per_unit = height / (ylim[1] - ylim[0]) * 72 / figure.dpi
    head = Circle((0, 0), drawing.head_radius if drawing else 0, color=BODY_COLOURS[0], animated=True)
    if drawing is not None and drawing.head >= 0:
        axes.add_patch(head)
    stamp = axes.text(0.96, 0.04, "", transform=axes.transAxes, ha="right", va="bottom", color=INK,
                      fontsize=13 * scale, family="monospace", animated=True)
    canvas.draw()
    background = canvas.copy_from_bbox(figure.bbox)
    for frame in range(motion.num_frames):
        canvas.restore_region(background)
        if drawing is None:
            skeleton.set_segments(screen[frame, bones])  # (B, 2, 2)
        else:
            _pose_body(skeleton, head, drawing, frame, basis, points_per_unit)
        stamp.set_text(f"{frame / motion.fps:6.2f} s")
        axes.draw_artist(skeleton)
        if drawing is not None and drawing.head >= 0:
            axes.draw_artist(head)
        axes.draw_artist(stamp)
        yield canvas.buffer_rgba()


def _pose_body(strokes: LineCollection, head: Circle, drawing: BodyDrawing, frame: int, basis: np.ndarray,
               points_per_unit: float) -> None:
    """Set the mannequin's strokes for one frame: as wide as the bones are thick, far bones first."""
    ends = drawing.points[frame, drawing.bones]  # (B, 2, 3)
    order = np.argsort(ends.mean(axis=1) @ basis[2])  # ascending towards the camera
    strokes.set_segments(project(ends[order], basis))
    strokes.set_linewidths(2 * drawing.radii[order] * points_per_unit)
    strokes.set_colors([BODY_COLOURS[side] for side in drawing.sides[order]])
    if drawing.head >= 0:
        head.set_center(project(drawing.points[frame, drawing.head], basis))


def _ffmpeg_command(size: tuple[int, int], fps: float, wav: Path | None, out: Path) -> list[str]:
    rate = Fraction(fps).limit_denominator(1001)
    command = [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{size[0]}x{size[1]}",
               "-framerate", f"{rate.numerator}/{rate.denominator}", "-i", "pipe:0"]
    if wav is not None:
        command += ["-i", str(wav), "-map", "0:v", "-map", "1:a", "-c:a", "aac", "-b:a", "128k"]
    return [*command, "-c:v", "libx264", "-preset", "superfast", "-crf", "20", "-pix_fmt", "yuv420p",
            "-movflags", "+faststart", "-f", "mp4", str(out)]


def _encode(frames: Iterator[memoryview], command: list[str], out: Path) -> None:
    """Pipe ``frames`` into ffmpeg; a failure of ffmpeg raises with its own last message."""
    with tempfile.TemporaryFile() as log:
        process = subprocess.Popen(command, stdin=subprocess.PIPE, stderr=log)
        assert process.stdin is not None
        try:
            for frame in frames:
                process.stdin.write(frame)
            process.stdin.close()
        except BrokenPipeError:
            pass  # ffmpeg stopped early; its exit status and log say why
        except BaseException:
            process.kill()
            process.wait()
            raise
        if process.wait() != 0:
            log.seek(0)
            lines = log.read().decode(errors="replace").strip().splitlines() or ["no message"]
            raise InputFileError(out, f"ffmpeg could not write the video ({lines[-1]})")


def render_video(motion: Motion, out: str | Path, audio: str | Path | np.ndarray | None = None,
                 caption: str | None = None, fps: float | None = None,
                 size: tuple[int, int] = (640, 640), progress: bool = False, style: str = "body") -> Path:
    """Write an MP4 of ``motion`` to ``out`` (atomically) and return its path.

    motion:  any skeleton; drawn from its global joint positions, Y up, seen from the front at a slight
             three-quarter angle, framed once for the whole take so the camera never moves
    audio:   speech file, or mono float32 samples at 16 kHz; cut or padded with silence to the motion
    caption: text in the top-left corner (e.g. the emotion); a time stamp sits bottom right
    fps:     frame rate of the video; the motion is resampled (slerp) when it differs. Default: the motion's
    size:    (width, height) in pixels, both even (yuv420p halves the colour resolution)
    progress: show a progress bar of the frames drawn
    style:   "body" draws the mannequin (a thick stroke per bone, a disc for the head), "sticks" the bones
    """
    out = Path(out)
    if style not in STYLES:
        raise ValueError(f"style must be one of {', '.join(STYLES)}, not {style!r}")
    if size[0] % 2 or size[1] % 2 or min(size) < 16:
        raise ValueError(f"video size must be even and at least 16 pixels, not {size}")
    if fps is not None and fps != motion.fps:
        motion = resample(motion, fps)
    samples = None if audio is None else soundtrack(audio, motion.duration)
    try:
        with tempfile.TemporaryDirectory() as scratch, atomic_path(out) as temporary:
            wav = None
            if samples is not None:
                wav = Path(scratch) / "speech.wav"
                wav.write_bytes(wav_bytes(samples, SAMPLE_RATE))
            command = _ffmpeg_command(size, motion.fps, wav, temporary)
            frames = progress_bar(_frames(motion, caption, size, style), total=motion.num_frames,
                                  unit="frame", desc="render", disable=not progress, leave=False)
            _encode(frames, command, out)
    except OSError as error:
        raise InputFileError(out, f"cannot write the video ({error.strerror or error})") from None
    return out
