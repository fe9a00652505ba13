"""MP4 rendering: streams, durations, frames and sound checked by decoding the file with ffmpeg itself."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

from ohgesture import read_bvh
from ohgesture.cli import main
from ohgesture.features.audio import SAMPLE_RATE, load_audio
from ohgesture.render import render_video
from ohgesture.render.scene import bone_pairs, floor_grid, grid_step, joint_side, motion_bounds
from ohgesture.render.video import camera_basis

REPO = Path(__file__).resolve().parents[1]
WAVE = REPO / "examples" / "wave.bvh"
SIZE = (160, 128)


def zeggs_bvh(data_dir: Path) -> Path:
    return data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh"


def zeggs_wav(data_dir: Path) -> Path:
    return data_dir / "zeggs" / "067_Speech_2_x_1_0.wav"


def ffmpeg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", *args], capture_output=True)


def stream_info(path: Path) -> str:
    """The stream lines ``ffmpeg -i`` prints to stderr (it has no output file, so it exits non-zero)."""
    lines = ffmpeg("-i", str(path)).stderr.decode().splitlines()
    return "\n".join(line for line in lines if "Stream #" in line)


def decode_frames(path: Path, size: tuple[int, int]) -> np.ndarray:
    """Every video frame as RGB, (N, H, W, 3) uint8."""
    raw = ffmpeg("-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-").stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, size[1], size[0], 3)


def decode_audio(path: Path) -> np.ndarray:
    """The audio stream as mono float32 at 16 kHz, (N,)."""
    raw = ffmpeg("-i", str(path), "-vn", "-f", "f32le", "-ac", "1", "-ar", str(SAMPLE_RATE), "-").stdout
    return np.frombuffer(raw, np.float32)


def test_video_has_h264_frames_and_the_speech_cut_to_the_motion(data_dir, tmp_path):
    motion = read_bvh(zeggs_bvh(data_dir)).slice(0, 90)  # 3 s; the speech runs 68.8 s
    out = render_video(motion, tmp_path / "take.mp4", audio=zeggs_wav(data_dir), caption="neutral", size=SIZE)

    info = stream_info(out)
    assert re.search(r"Video: h264.*yuv420p.*160x128.* 30 fps", info), info
    assert "Audio: aac" in info, info
    frames = decode_frames(out, SIZE)
    assert len(frames) == motion.num_frames
    sound = decode_audio(out)
    assert abs(len(sound) / SAMPLE_RATE - motion.duration) < 0.03
    # The muxed sound is the take's first 3 s, not shifted: AAC keeps the waveform closely.
    original = load_audio(zeggs_wav(data_dir))[: len(sound)]
    assert np.corrcoef(sound[: len(original)], original)[0, 1] > 0.95


def test_frames_change_over_time_and_the_body_stays_in_frame(data_dir, tmp_path):
    motion = read_bvh(zeggs_bvh(data_dir)).slice(0, 150)
    frames = decode_frames(render_video(motion, tmp_path / "take.mp4", size=SIZE), SIZE).astype(np.int16)

    assert np.abs(frames[0] - frames[120]).mean() > 0.5
    luma = frames @ np.array([0.299, 0.587, 0.114])  # (N, H, W)
    border = [luma[:, :3], luma[:, -3:], luma[:, :, :3], luma[:, :, -3:]]  # three pixels on every side
    # Bones are darker than 130, the floor and the background lighter than 200.
    assert min(strip.min() for strip in border) > 170
    assert luma.min() < 130  # while the bones are drawn somewhere inside


def test_short_speech_is_padded_with_silence(data_dir, tmp_path):
    motion = read_bvh(zeggs_bvh(data_dir)).slice(0, 60)  # 2 s
    tone = 0.5 * np.sin(2 * np.pi * 440 * np.arange(SAMPLE_RATE // 2) / SAMPLE_RATE).astype(np.float32)
    sound = decode_audio(render_video(motion, tmp_path / "tone.mp4", audio=tone, size=SIZE))

    assert abs(len(sound) / SAMPLE_RATE - 2.0) < 0.03
    assert np.sqrt(np.mean(sound[1000:7000] ** 2)) > 0.3  # the tone (RMS 0.35) during the first half second
    assert np.abs(sound[SAMPLE_RATE:]).max() < 1e-3  # silence after it


def test_frame_rate_change_resamples_the_motion(data_dir, tmp_path):
    motion = read_bvh(zeggs_bvh(data_dir)).slice(0, 60)
    out = render_video(motion, tmp_path / "slow.mp4", fps=15, size=SIZE)

    assert " 15 fps" in stream_info(out)
    assert len(decode_frames(out, SIZE)) == 30
    assert "Audio" not in stream_info(out)


def test_odd_sizes_are_refused(tmp_path):
    with pytest.raises(ValueError, match="even"):
        render_video(read_bvh(WAVE), tmp_path / "odd.mp4", size=(161, 128))


def test_render_command_writes_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "wave.mp4"
    assert main(["render", str(WAVE), "--caption", "wave", "--out", str(out)]) == 0
    assert len(decode_frames(out, (640, 640))) == 7
    before = out.read_bytes()

    assert main(["render", str(WAVE), "--out", str(out)]) == 2
    assert "exists already" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert main(["render", str(WAVE), "--out", str(out), "--force"]) == 0


@pytest.mark.parametrize("problem", ["missing motion", "bad motion", "bad audio", "unwritable output"])
def test_render_command_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, problem):
    motion, audio, out = WAVE, None, tmp_path / "out" / "take.mp4"
    if problem == "missing motion":
        motion = tmp_path / "absent.bvh"
    elif problem == "bad motion":
        motion = tmp_path / "cut.bvh"
        motion.write_text(WAVE.read_text()[:300])
    elif problem == "bad audio":
        audio = tmp_path / "speech.wav"
        audio.write_bytes(b"RIFF not really a wave file")
    else:
        (tmp_path / "out").write_text("a file where the folder should be")
    argv = ["render", str(motion), "--out", str(out)] + ([] if audio is None else ["--audio", str(audio)])

    assert main(argv) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("ohgesture render: error: ") and "\n" not in message
    named = {"missing motion": motion, "bad motion": motion, "bad audio": audio,
             "unwritable output": out.parent}
    assert str(named[problem]) in message
    assert not out.exists()
    assert not list(tmp_path.rglob(".take.mp4*"))  # no temporary file left behind either


def test_joint_sides_follow_the_common_naming_conventions():
    assert [joint_side(n) for n in ["LeftArm", "Hand_L", "left_wrist", "L_Hip", "l.thigh"]] == [1] * 5
    assert [joint_side(n) for n in ["RightHandThumb1", "Toes_R", "right_ankle", "R_Hip"]] == [-1] * 4
    assert [joint_side(n) for n in ["Hips", "Spine", "joint_Root", "Head", "Neck1"]] == [0] * 5


def test_bone_pairs_link_each_child_to_its_parent():
    np.testing.assert_array_equal(bone_pairs(np.array([-1, 0, 1, 1])), [[1, 0], [2, 1], [3, 1]])


@pytest.mark.parametrize("extent", [0.37, 1.0, 4.0, 9.9, 55.0, 180.0, 1234.0])
def test_grid_step_is_round_and_gives_four_to_ten_cells(extent):
    step = grid_step(extent)
    mantissa = step / 10 ** np.floor(np.log10(step))
    assert round(mantissa, 9) in (1.0, 2.0, 5.0)
    assert 4 <= extent / step <= 10


def test_floor_grid_lies_under_the_motion_and_around_it(data_dir):
    positions = read_bvh(zeggs_bvh(data_dir)).global_positions()
    bounds = motion_bounds(positions)
    grid = floor_grid(bounds)  # (L, 2, 3)
    np.testing.assert_allclose(grid[..., 1], positions[..., 1].min())
    assert (grid[..., 0].min() < bounds[0, 0]) and (grid[..., 0].max() > bounds[1, 0])
    assert (grid[..., 2].min() < bounds[0, 2]) and (grid[..., 2].max() > bounds[1, 2])


def test_camera_basis_is_a_rotation_that_looks_at_the_front_from_the_left():
    np.testing.assert_allclose(camera_basis(0, 0), np.eye(3), atol=1e-12)
    basis = camera_basis(30, 12)
    np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(basis) == pytest.approx(1.0)
    back = basis[2]  # from the subject towards the camera: in front (+Z), to its left (+X), above (+Y)
    assert back[2] > 0 and back[0] > 0 and back[1] > 0
    assert basis[0, 1] == pytest.approx(0.0, abs=1e-12)  # no roll: the image's horizontal stays level


def test_the_body_style_covers_more_of_the_picture_than_sticks(data_dir, tmp_path):
    motion = read_bvh(zeggs_bvh(data_dir)).slice(0, 4)
    ink = {}
    for style in ("body", "sticks"):
        frames = decode_frames(render_video(motion, tmp_path / f"{style}.mp4", size=SIZE, style=style), SIZE)
        ink[style] = float(np.mean(np.abs(frames[0].astype(int) - frames[0, 0, 0]).max(axis=-1) > 60))
    assert ink["body"] > 3 * ink["sticks"] > 0
