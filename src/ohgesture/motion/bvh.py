"""Read and write Biovision Hierarchy (BVH) files.

Written by hand: the BVH readers on PyPI either lose End Sites, assume one channel order, or read
frames row by row in Python, which is too slow for 120 fps recordings.

Conventions (those of Blender, three.js and MotionBuilder):
- rotation channels compose in the order they are listed: ``Zrotation Yrotation Xrotation`` is
  ``R = Rz @ Ry @ Rx`` (intrinsic), in degrees;
- position channels on any joint replace that joint's OFFSET for the frame (components a joint has no
  channel for keep the OFFSET value); the root's position channels are ``Motion.root_positions``;
- ``End Site`` blocks are kept as :attr:`Skeleton.end_sites`.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ohgesture.atomic import atomic_write_text
from ohgesture.errors import BVHError
from ohgesture.motion.motion import Motion
from ohgesture.motion.rotations import euler_to_quat, quat_to_euler
from ohgesture.motion.skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Skeleton

VALID_CHANNELS = frozenset(POSITION_CHANNELS + ROTATION_CHANNELS)
FRAME_TIME_RANGE = (1e-4, 1.0)
"""Seconds per frame a recording can have (1 to 10 000 fps); anything else is a damaged header."""
MAX_ABS_VALUE = 1e6
"""No offset or channel value of a real motion comes near this (10 km in centimetres, 2 778 turns)."""
_BOMS = ((b"\xef\xbb\xbf", "utf-8-sig"), (b"\xff\xfe\x00\x00", "utf-32"), (b"\x00\x00\xfe\xff", "utf-32"),
         (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16"))


@dataclass
class _Hierarchy:
    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[list[float]] = field(default_factory=list)
    channels: list[tuple[str, ...]] = field(default_factory=list)
    end_sites: dict[int, list[float]] = field(default_factory=dict)


def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file into a :class:`Motion` (local quaternions, root trajectory, animated offsets).

    Raises :class:`~ohgesture.errors.BVHError` naming the file and line for a malformed file: also for
    joints named twice, a frame time outside :data:`FRAME_TIME_RANGE`, values beyond
    :data:`MAX_ABS_VALUE` and text that is neither UTF-8 nor marked (BOM) as UTF-16/32.
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    hierarchy, motion_line = _parse_hierarchy(lines, path)
    _refuse_repeated_names(hierarchy.names, path)
    skeleton = Skeleton(hierarchy.names, np.array(hierarchy.parents), np.array(hierarchy.offsets),
                        hierarchy.channels, hierarchy.end_sites)
    fps, values = _parse_motion(lines, motion_line, path, sum(len(c) for c in hierarchy.channels))
    return _motion_from_channels(skeleton, values, fps)


def _read_text(path: Path) -> str:
    """The file's text: UTF-8, or the encoding its byte-order mark declares. Never a lossy decode, which
    would silently change joint names."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise BVHError(path, f"cannot read the file ({error.strerror or error})") from None
    encoding = next((name for mark, name in _BOMS if data.startswith(mark)), "utf-8")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        raise BVHError(path, f"is not {encoding.upper()} text (byte {data[error.start]:#04x}); "
                             "save it as UTF-8", line) from None


def _refuse_repeated_names(names: list[str], path: Path) -> None:
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise BVHError(path, f"joint name {name!r} is used twice; joints are told apart by name")
        seen.add(name)


def _parse_hierarchy(lines: list[str], path: Path) -> tuple[_Hierarchy, int]:
    """Parse HIERARCHY up to the MOTION keyword; return the joints and the MOTION line index."""
    hierarchy = _Hierarchy()
    stack: list[int] = []  # open blocks: joint index, or -2 for an End Site
    pending: int | None = None  # a joint or End Site whose '{' is expected next
    seen_hierarchy = False
    for number, raw in enumerate(lines, start=1):
        words = raw.split()
        if not words:
            continue
        keyword = words[0].upper()
        if keyword == "HIERARCHY":
            seen_hierarchy = True
        elif not seen_hierarchy:
            raise BVHError(path, "does not start with HIERARCHY", number)
        elif keyword in ("ROOT", "JOINT"):
            if len(words) < 2:
                raise BVHError(path, f"{words[0]} without a name", number)
            if (keyword == "ROOT") != (not stack) or (stack and stack[-1] == -2):
                raise BVHError(path, f"{words[0]} is not allowed here", number)
            hierarchy.names.append(" ".join(words[1:]))
            hierarchy.parents.append(stack[-1] if stack else -1)
            hierarchy.offsets.append([0.0, 0.0, 0.0])
            hierarchy.channels.append(())
            pending = len(hierarchy.names) - 1
        elif keyword == "END":
            if not stack or stack[-1] == -2:
                raise BVHError(path, "End Site is not allowed here", number)
            pending = -2
        elif keyword == "{":
            if pending is None:
                raise BVHError(path, "unexpected '{'", number)
            stack.append(pending)
            pending = None
        elif keyword == "}":
            if not stack:
                raise BVHError(path, "unexpected '}'", number)
            stack.pop()
        elif keyword == "OFFSET":
            offset = _floats(words[1:], 3, path, number, "OFFSET")
            if not stack:
                raise BVHError(path, "OFFSET outside a joint", number)
            if stack[-1] == -2:
                hierarchy.end_sites[stack[-2]] = offset
            else:
                hierarchy.offsets[stack[-1]] = offset
        elif keyword == "CHANNELS":
            if not stack or stack[-1] == -2:
                raise BVHError(path, "CHANNELS outside a joint", number)
            hierarchy.channels[stack[-1]] = _channels(words[1:], path, number)
        elif keyword == "MOTION":
            if stack or not hierarchy.names:
                problem = "MOTION before the hierarchy is closed" if stack else "no joints before MOTION"
                raise BVHError(path, problem, number)
            return hierarchy, number - 1
        else:
            raise BVHError(path, f"unexpected {words[0]!r} in the hierarchy", number)
    if not seen_hierarchy:
        raise BVHError(path, "not a BVH file (no HIERARCHY)")
    raise BVHError(path, "no MOTION section (the file may be truncated)", len(lines))


def _floats(words: list[str], count: int, path: Path, number: int, what: str) -> list[float]:
    if len(words) != count:
        raise BVHError(path, f"{what} needs {count} numbers, found {len(words)}", number)
    try:
        values = [float(w) for w in words]
    except ValueError:
        raise BVHError(path, f"{what} has a value that is not a number: {' '.join(words)}", number) from None
    if not all(abs(v) <= MAX_ABS_VALUE for v in values):
        raise BVHError(path, f"{what} has a value that is not finite or beyond {MAX_ABS_VALUE:g}", number)
    return values


def _channels(words: list[str], path: Path, number: int) -> tuple[str, ...]:
    try:
        count = int(words[0])
    except (IndexError, ValueError):
        raise BVHError(path, "CHANNELS must start with the channel count", number) from None
    names = tuple(words[1:])
    if len(names) != count:
        raise BVHError(path, f"CHANNELS says {count} channels but lists {len(names)}", number)
    for name in names:
        if name not in VALID_CHANNELS:
            raise BVHError(path, f"unknown channel name {name!r}", number)
    if len(set(names)) != len(names):
        raise BVHError(path, "a channel is listed twice", number)
    return names


def _header_value(line: str, key: str, path: Path, number: int) -> str:
    if not line.strip().lower().startswith(key.lower()):
        raise BVHError(path, f"expected '{key}'", number)
    return line.split(":", 1)[1].strip()


def _parse_motion(lines: list[str], start: int, path: Path, num_channels: int) -> tuple[float, np.ndarray]:
    """Parse the MOTION section; return fps and the (T, C) channel values."""
    header = [(i, lines[i]) for i in range(start + 1, len(lines)) if lines[i].strip()][:2]
    if len(header) < 2:
        raise BVHError(path, "MOTION section is missing 'Frames:' or 'Frame Time:'", len(lines))
    (frames_at, frames_line), (time_at, time_line) = header
    try:
        num_frames = int(_header_value(frames_line, "Frames:", path, frames_at + 1))
        frame_time = float(_header_value(time_line, "Frame Time:", path, time_at + 1))
    except ValueError:
        raise BVHError(path, "'Frames:' or 'Frame Time:' is not a number", frames_at + 1) from None
    if num_frames <= 0:
        raise BVHError(path, "has zero frames", frames_at + 1)
    if not frame_time > 0:
        raise BVHError(path, f"frame time must be positive, not {frame_time}", time_at + 1)
    if not FRAME_TIME_RANGE[0] <= frame_time <= FRAME_TIME_RANGE[1]:
        raise BVHError(path, f"frame time {frame_time:g} s is not a recording's (between "
                             f"{FRAME_TIME_RANGE[0]:g} and {FRAME_TIME_RANGE[1]:g} s per frame)", time_at + 1)
    rows = [(i, line) for i in range(time_at + 1, len(lines)) if (line := lines[i]).strip()]
    if len(rows) < num_frames:
        last = rows[-1][0] + 1 if rows else time_at + 1
        raise BVHError(path, f"truncated: header says {num_frames} frames, found {len(rows)}", last)
    if len(rows) > num_frames:
        raise BVHError(path, f"header says {num_frames} frames but more rows follow", rows[num_frames][0] + 1)
    values = _parse_rows([line for _, line in rows], num_channels)
    if values is None:
        _diagnose_rows(rows, num_channels, path)
    if not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0])
        raise BVHError(path, "frame has a value that is not finite", rows[bad][0] + 1)
    if np.abs(values).max(initial=0.0) > MAX_ABS_VALUE:
        bad = int(np.flatnonzero(np.abs(values).max(axis=1) > MAX_ABS_VALUE)[0])
        raise BVHError(path, f"frame has a value beyond {MAX_ABS_VALUE:g}, not a motion", rows[bad][0] + 1)
    return _fps_from_frame_time(frame_time), values


def _parse_rows(lines: list[str], num_channels: int) -> np.ndarray | None:
    """Fast path: all frame rows at once, (T, C); ``None`` when a row is malformed."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            flat = np.fromstring(" ".join(lines), dtype=np.float64, sep=" ")
    except ValueError:
        return None
    if flat.size != len(lines) * num_channels:
        return None
    return flat.reshape(len(lines), num_channels)


def _diagnose_rows(rows: list[tuple[int, str]], num_channels: int, path: Path) -> None:
    """Slow path after the fast one failed: raise for the first malformed row."""
    for index, line in rows:
        words = line.split()
        if len(words) != num_channels:
            raise BVHError(path, f"frame has {len(words)} values, expected {num_channels}", index + 1)
        try:
            [float(w) for w in words]
        except ValueError:
            raise BVHError(path, "frame has a value that is not a number", index + 1) from None
    raise BVHError(path, "frame values cannot be parsed", rows[0][0] + 1)


def _fps_from_frame_time(frame_time: float) -> float:
    """1 / frame time, snapped to a whole number when the file printed a rounded frame time."""
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) < 1e-3 * nearest else fps


def _motion_from_channels(skeleton: Skeleton, values: np.ndarray, fps: float) -> Motion:
    num_frames = values.shape[0]
    rotations = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (num_frames, skeleton.num_joints, 1))
    translations = np.broadcast_to(skeleton.offsets, (num_frames, skeleton.num_joints, 3)).copy()
    angle_columns: dict[str, list[tuple[int, list[int]]]] = {}  # order -> (joint, columns)
    column = 0
    for joint, names in enumerate(skeleton.channels):
        for i, name in enumerate(names, start=column):
            if name in POSITION_CHANNELS:
                translations[:, joint, POSITION_CHANNELS.index(name)] = values[:, i]
        axes = [i for i, name in enumerate(names, start=column) if name in ROTATION_CHANNELS]
        if axes:
            angle_columns.setdefault(skeleton.rotation_order(joint), []).append((joint, axes))
        column += len(names)
    # One conversion per rotation order: scipy's cost is per call as much as per rotation.
    for order, entries in angle_columns.items():
        joints = [joint for joint, _ in entries]
        columns = [c for _, axes in entries for c in axes]
        angles = values[:, columns].reshape(num_frames, len(joints), len(order))
        rotations[:, joints] = euler_to_quat(angles, order)
    animated = any(skeleton.has_position(j) for j in range(1, skeleton.num_joints))
    return Motion(skeleton, rotations, translations[:, 0], fps, translations if animated else None)


def write_bvh(motion: Motion, path: str | os.PathLike, decimals: int = 6) -> None:
    """Write a :class:`Motion` as BVH, atomically (a temporary file renamed over ``path``).

    Each joint keeps its channel layout; a root without position channels gets them when its
    trajectory moves, so nothing is lost. ``decimals`` digits after the point keep re-read global
    positions within 1e-4 of the file's units.
    """
    path = Path(path)
    text = bvh_text(motion, decimals)
    try:
        atomic_write_text(path, text)
    except OSError as error:
        raise BVHError(path, f"cannot write the file ({error.strerror or error})") from None


def bvh_text(motion: Motion, decimals: int = 6) -> str:
    """The text :func:`write_bvh` writes, for callers that send it elsewhere than a file (the server)."""
    skeleton = _skeleton_for_writing(motion)
    header = _hierarchy_lines(skeleton, decimals)
    values = _channel_values(motion, skeleton)
    row_format = " ".join([f"%.{decimals}f"] * values.shape[1])  # a format per row: 3x faster than per value
    body = "\n".join(row_format % tuple(row) for row in values.tolist())
    return "\n".join([*header, "MOTION", f"Frames: {motion.num_frames}",
                      f"Frame Time: {1.0 / motion.fps:.10f}", body, ""])


def _skeleton_for_writing(motion: Motion) -> Skeleton:
    skeleton = motion.skeleton
    if skeleton.has_position(0) or np.allclose(motion.root_positions, skeleton.offsets[0]):
        return skeleton
    channels = list(skeleton.channels)
    channels[0] = POSITION_CHANNELS + channels[0]
    return skeleton.with_channels(channels)


def _hierarchy_lines(skeleton: Skeleton, decimals: int) -> list[str]:
    def fmt(vector: np.ndarray) -> str:
        return " ".join(f"{v:.{decimals}f}" for v in vector)

    lines = ["HIERARCHY"]

    def emit(joint: int, depth: int) -> None:
        pad = "\t" * depth
        keyword = "ROOT" if joint == 0 else "JOINT"
        lines.extend([f"{pad}{keyword} {skeleton.names[joint]}", f"{pad}{{",
                      f"{pad}\tOFFSET {fmt(skeleton.offsets[joint])}"])
        channels = skeleton.channels[joint]
        if channels:
            lines.append(f"{pad}\tCHANNELS {len(channels)} {' '.join(channels)}")
        for child in skeleton.children(joint):
            emit(child, depth + 1)
        if joint in skeleton.end_sites:
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{",
                          f"{pad}\t\tOFFSET {fmt(skeleton.end_sites[joint])}", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    emit(0, 0)
    return lines


def _channel_values(motion: Motion, skeleton: Skeleton) -> np.ndarray:
    """(T, C) channel values in file order; joints in depth-first order, which is file order."""
    translations = motion.local_translations()
    columns: list[np.ndarray] = []
    for joint in skeleton.depth_first_order():
        names = skeleton.channels[joint]
        order = _three_axis_order(skeleton.rotation_order(joint))
        euler = quat_to_euler(motion.rotations[:, joint], order)
        for name in names:
            if name in POSITION_CHANNELS:
                columns.append(translations[:, joint, POSITION_CHANNELS.index(name)])
            else:
                columns.append(euler[:, order.index(name[0])])
    return np.stack(columns, axis=1) if columns else np.zeros((motion.num_frames, 0))


def _three_axis_order(order: str) -> str:
    """A joint's rotation order completed to three axes; rotations about its own axes get 0 on the rest."""
    return order + "".join(axis for axis in "XYZ" if axis not in order)
