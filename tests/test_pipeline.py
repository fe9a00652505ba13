"""The generation pipeline: long audio, streaming, determinism, seed poses, editing, guidance, errors."""

from __future__ import annotations

import contextlib
import itertools
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import torch

from ohgesture.checkpoint import CheckpointError
from ohgesture.cli import main
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import SAMPLE_RATE, synthesize_take, write_corpus
from ohgesture.errors import LabelError, OhgestureError
from ohgesture.motion import read_bvh, write_bvh
from ohgesture.pipeline import EMOG_OVERLAP, GesturePipeline, clip_starts, concatenate
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    write_corpus(root, takes=8, seconds=6, seed=3)
    out = tmp_path_factory.mktemp("cache")
    preprocess("folder", root, out, PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    return out


def trained(cache, tmp_path_factory, name: str, *overrides: str) -> GesturePipeline:
    config = load_config(TrainConfig, CONFIGS / f"{name}_tiny.yaml",
                         ["train.steps=20", "train.batch_size=8", *overrides])
    out = tmp_path_factory.mktemp(name)
    Trainer(config, cache, out).fit()
    return GesturePipeline.from_pretrained(out / "checkpoint")


PIPES = {"ohgesture": ("ohgesture",), "emog": ("emog",), "emog_eps": ("emog", "model.emog.prediction=eps")}


@pytest.fixture(scope="module", params=list(PIPES))
def pipe(request, cache, tmp_path_factory):
    return trained(cache, tmp_path_factory, *PIPES[request.param])


@pytest.fixture(scope="module")
def speech():
    return synthesize_take(50, seconds=7.3, seed=11).audio


@contextlib.contextmanager
def model_calls(pipe: GesturePipeline):
    """Every forward of the pipeline's real networks (the float32 model and its bfloat16 copy, where it
    has one): (x_t, t, cond, output), observed by torch hooks."""
    calls = []
    handles = [network.register_forward_hook(lambda module, args, output: calls.append((*args, output)))
               for network in {pipe.model, pipe.bfloat16_model}]
    try:
        yield calls
    finally:
        for handle in handles:
            handle.remove()


def test_clip_starts_cover_every_frame_and_the_last_clip_ends_with_the_audio():
    assert clip_starts(100, 40, 8) == [0, 32, 60]
    assert clip_starts(104, 40, 8) == [0, 32, 64]
    assert clip_starts(73, 40, 8) == [0, 32, 33]
    assert clip_starts(40, 40, 8) == [0]
    assert clip_starts(10, 40, 8) == [0]
    for frames in range(41, 300):
        starts = np.array(clip_starts(frames, 40, 8))
        assert starts[0] == 0 and starts[-1] + 40 == frames
        assert (np.diff(starts) >= 1).all() and (np.diff(starts) <= 32).all()  # overlaps of >= 8 frames


def test_every_clip_has_the_trained_length_and_hears_its_own_frames(pipe, speech):
    audio = pipe.audio_features(speech)
    with model_calls(pipe) as calls:
        list(pipe.stream_features(audio, emotion="anger", steps=2))
    starts = clip_starts(len(audio), pipe.clip_frames, pipe.overlap)
    assert len(calls) == 2 * len(starts) and starts[-1] + pipe.clip_frames == len(audio)
    assert [x_t.shape[1] for x_t, *_ in calls] == [pipe.clip_frames] * len(calls)
    for (_, _, cond, _), start in zip(calls[1::2], starts, strict=True):
        np.testing.assert_array_equal(cond.audio[0].numpy(), audio[start:start + pipe.clip_frames])


def test_the_seed_gesture_is_the_frames_before_the_clip_as_in_training(pipe, speech, tmp_path):
    """A training window's seed is the S frames before it (data/windows.py); at inference the seed of
    every clip must be the S frames generated just before it, and the first clip's the seed pose's end."""
    if not pipe.model.seed_gesture:
        pytest.skip("EMoG takes no seed condition (see the inpainting tests)")
    take = synthesize_take(0, seconds=3, seed=4, fps=pipe.fps)
    write_bvh(take.motion, tmp_path / "seed.bvh")
    audio = pipe.audio_features(speech)
    with model_calls(pipe) as calls:
        list(pipe.stream_features(audio, emotion="anger", steps=2, seed_bvh=tmp_path / "seed.bvh"))
    starts = clip_starts(len(audio), pipe.clip_frames, pipe.overlap)
    assert len(starts) > 2 and starts[-1] - starts[-2] < pipe.seed_frames + pipe.overlap
    generated = np.full((len(audio), *pipe.statistics["motion_mean"].shape), np.nan, np.float32)
    seeds = []
    for (_, _, cond, x0_hat), start in zip(calls[1::2], starts, strict=True):  # DDIM's last x0 is the clip
        seeds.append((start, cond.seed[0].numpy()))
        generated[start:start + pipe.clip_frames] = x0_hat[0].numpy()  # the newest clip where they overlap
    np.testing.assert_array_equal(seeds[0][1], pipe.motion_features(read_bvh(tmp_path / "seed.bvh"))[-8:])
    for start, seed in seeds[1:]:
        # (the copy of `generated` as of that clip: later clips only write at or after their start)
        np.testing.assert_array_equal(seed, generated[start - pipe.seed_frames:start])


def test_speakers_by_name_or_id_reach_the_model(pipe, speech):
    assert pipe.speakers == ["ava", "ben"]
    by_name = pipe(speech, emotion="anger", speaker="Ben", steps=2)
    by_id = pipe(speech, emotion="anger", speaker=1, steps=2)
    np.testing.assert_array_equal(by_name.rotations, by_id.rotations)
    with model_calls(pipe) as calls:
        pipe(speech, emotion="anger", speaker="1", steps=2)
    assert {int(speaker) for _, _, cond, _ in calls for speaker in cond.speaker} == {1}
    if pipe.record["model"] == "emog":  # OHGesture has no speaker condition
        assert not np.allclose(by_name.rotations, pipe(speech, emotion="anger", steps=2).rotations)
    with pytest.raises(LabelError, match="ava, ben"):
        pipe(speech, speaker="zoe")
    with pytest.raises(LabelError, match="ava, ben"):
        pipe(speech, speaker=2)


def test_output_has_one_frame_per_frame_of_audio_on_the_full_skeleton(pipe, speech):
    motion = pipe(speech, emotion="anger", steps=4)
    assert motion.num_frames == round(7.3 * pipe.fps)
    assert motion.skeleton.names == pipe.full_skeleton.names
    assert np.isfinite(motion.rotations).all()


def test_same_seed_same_motion_and_stream_equals_the_sequential_call(pipe, speech):
    full = pipe(speech, emotion="happiness", steps=4, seed=7)
    again = pipe(speech, emotion="happiness", steps=4, seed=7)
    other = pipe(speech, emotion="happiness", steps=4, seed=8)
    sequential = pipe(speech, emotion="happiness", steps=4, seed=7, schedule="sequential")
    chunks = list(pipe.stream(speech, emotion="happiness", steps=4, seed=7))
    assert len(chunks) > 1
    assert np.array_equal(full.rotations, again.rotations)
    assert np.array_equal(np.concatenate([c.rotations for c in chunks]), sequential.rotations)
    assert not np.array_equal(full.rotations, other.rotations)
    assert not np.array_equal(full.rotations, sequential.rotations)


def test_the_parallel_schedule_one_clip_at_a_time_is_the_sequential_one(pipe, speech, tmp_path):
    """Batches of one clip: each the first of its batch, seeded by the finished clips before it, as
    one after another; so batches of any width hand their last clip on as the sequential schedule does."""
    take = synthesize_take(0, seconds=3, seed=4, fps=pipe.fps)
    write_bvh(take.motion, tmp_path / "seed.bvh")
    options = {"emotion": "anger", "steps": 3, "seed": 2, "guidance": 2.0, "seed_bvh": tmp_path / "seed.bvh"}
    one = pipe(speech, clips_per_batch=1, **options)
    sequential = pipe(speech, schedule="sequential", **options)
    np.testing.assert_array_equal(one.rotations, sequential.rotations)
    np.testing.assert_array_equal(one.root_positions, sequential.root_positions)


def test_parallel_clips_read_the_estimates_of_the_clips_before_them(pipe, speech):
    """The parallel schedule: all clips of the file in one batch; at every step each clip reads from the
    clips before it what the sequential schedule reads from their final frames, but from their x0
    estimates of the step before: OHGesture's seed (the S frames before the clip; the null seed at the
    first step), EMoG's inpainted overlap (noised to the step, so nearly equal at the last step)."""
    frames = round(7.3 * pipe.fps)
    starts = clip_starts(frames, pipe.clip_frames, pipe.overlap)
    with model_calls(pipe) as calls:
        motion = pipe(speech, emotion="anger", steps=4, seed=3)
    assert motion.num_frames == frames and len(calls) == 4
    assert all(len(x_t) == len(starts) >= 3 for x_t, *_ in calls)  # guidance 1: one row per clip
    for (*_, estimate), (x_t, _, cond, _) in itertools.pairwise(calls):  # the x0 models' outputs
        newest = torch.full((frames, *estimate.shape[2:]), torch.nan)  # the clips before k, newest on top
        for k, start in enumerate(starts):
            if k and pipe.model.seed_gesture:
                assert cond.seed_mask[k]
                seed = newest[start - pipe.seed_frames : start]
                torch.testing.assert_close(cond.seed[k], seed, rtol=0, atol=0)
            elif k and x_t is calls[-1][0] and pipe.model.prediction == "x0":  # EMoG's last step: the
                # overlap's x_t is the estimate before, noised to the last (lowest) noise level
                shared = starts[k - 1] + pipe.clip_frames - start
                assert (x_t[k, :shared] - newest[start : start + shared]).abs().max() < 0.1
            newest[start : start + pipe.clip_frames] = estimate[k]
    if pipe.model.seed_gesture:
        assert calls[0][2].seed is None  # no seed pose: the null seed for all at the first step


def test_takes_generated_side_by_side_equal_each_take_alone(pipe, speech):
    """generate_batch denoises clip k of every take in one batch (takes of unequal lengths, one shorter
    than a clip); each take's own generators keep its noise, so each equals its solo generation."""
    lengths = [len(speech), len(speech) // 2, round(1.5 * SAMPLE_RATE)]
    takes = [(pipe.audio_features(speech[:length]), None) for length in lengths]
    controls = [{"emotion": emotion, "seed": seed, "steps": 4, "guidance": 2.0}
                for emotion, seed in (("happiness", 1), ("anger", 2), ("sadness", 3))]
    with model_calls(pipe) as calls:
        together = pipe.generate_batch(takes, controls, schedule="sequential")
    # guidance gives two rows per take; the take shorter than a clip is a batch of its own length
    assert max(len(x_t) for x_t, *_ in calls) == 2 * 2
    for (audio, _), options, motion in zip(takes, controls, together, strict=True):
        alone = concatenate(list(pipe.stream_features(audio, **options)))
        assert motion.num_frames == alone.num_frames == len(audio)
        np.testing.assert_allclose(motion.rotations, alone.rotations, atol=1e-4)
        np.testing.assert_allclose(motion.root_positions, alone.root_positions, atol=1e-3)
    assert not np.allclose(together[1].rotations, together[0].rotations[: together[1].num_frames])


def test_bfloat16_stays_near_float32_and_auto_takes_it_where_it_was_measured_faster(pipe, speech):
    """``precision``: bfloat16 (OHGesture under autocast, EMoG on a copy with a bfloat16 trunk) changes
    the motion a little; "auto" is bfloat16 for batches of 4 clips or more of a model that gains from
    it on a CPU with AMX (this speech makes 4 clips), else float32 (batches of 2). The pipeline's model
    keeps its float32 weights."""
    assert len(clip_starts(round(7.3 * pipe.fps), pipe.clip_frames, pipe.overlap)) == 4
    single = pipe(speech, emotion="anger", steps=3, precision="float32")
    half = pipe(speech, emotion="anger", steps=3, precision="bfloat16")
    auto = pipe(speech, emotion="anger", steps=3)
    assert not np.array_equal(single.rotations, half.rotations)
    assert np.abs(np.sum(single.rotations * half.rotations, -1)).mean() > 0.99
    amx = bool(getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)())
    expected = half if pipe.model.cpu_bf16_gain and amx else single
    np.testing.assert_array_equal(auto.rotations, expected.rotations)
    pairs = {"emotion": "anger", "steps": 3, "clips_per_batch": 2}
    np.testing.assert_array_equal(pipe(speech, **pairs).rotations,
                                  pipe(speech, precision="float32", **pairs).rotations)
    assert {parameter.dtype for parameter in pipe.model.parameters()} == {torch.float32}
    trunk_types = {parameter.dtype for parameter in pipe.bfloat16_model.parameters()}
    assert trunk_types == ({torch.bfloat16, torch.float32} if pipe.model.bfloat16_trunk else {torch.float32})
    with pytest.raises(OhgestureError, match="precision"):
        pipe(speech, precision="float16")


def test_the_spacing_picks_the_timesteps_the_model_sees(pipe, speech):
    """Three steps of a 1000-step schedule: sqrt visits t = 999, 706, 0 (999 sqrt(0.5) = 706.4), linear
    999, 500, 0; the default, "auto", is sqrt for an x0 network and linear for an eps one; another name
    is one clear error."""
    assert pipe.schedule.num_steps == 1000

    def timesteps(**spacing) -> list[int]:
        with model_calls(pipe) as calls:
            pipe(speech, emotion="anger", steps=3, **spacing)
        return list(dict.fromkeys(int(t[0]) for _, t, _, _ in calls))

    assert timesteps(spacing="sqrt") == [999, 706, 0]
    assert timesteps(spacing="linear") == [999, 500, 0]
    assert timesteps() == timesteps(spacing="sqrt" if pipe.model.prediction == "x0" else "linear")
    with pytest.raises(OhgestureError, match="unknown step spacing 'even'; expected one of auto, sqrt, "):
        pipe(speech, spacing="even")


def test_guidance_steers_away_from_c_null_which_keeps_the_speech(pipe, speech):
    """Eq. 1.9: gamma G(c) + (1 - gamma) G(c_null), c_null = [null seed, null emotion, a, v]: the model's
    two branches in one batch, the second with seed and emotion dropped and the same speech."""
    with model_calls(pipe) as calls:
        strong = pipe(speech, emotion="anger", speaker=0, guidance=3.0, steps=2)
    for x_t, _, cond, _ in calls:
        clips = len(x_t) // 2  # the clips side by side, then the same clips under c_null
        assert torch.equal(x_t[:clips], x_t[clips:]) and torch.equal(cond.audio[:clips], cond.audio[clips:])
        assert cond.emotion.tolist() == [2] * 2 * clips and cond.speaker.tolist() == [0] * 2 * clips
        assert cond.drop_emotion.tolist() == cond.drop_seed.tolist() == [False] * clips + [True] * clips
    assert not np.allclose(strong.rotations, pipe(speech, emotion="anger", speaker=0, steps=2).rotations)


def test_interpolation_at_mix_one_is_the_first_emotion(pipe, speech):
    first = pipe(speech, emotion="anger", steps=4)
    mixed = pipe(speech, emotion="anger", emotion_to="sadness", mix=1.0, steps=4)
    np.testing.assert_allclose(mixed.rotations, first.rotations, atol=1e-5)


def test_edited_joints_change_and_the_others_follow_the_reference(pipe, speech, tmp_path):
    reference = pipe(speech, emotion="neutral", steps=4, seed=1)
    write_bvh(reference, tmp_path / "reference.bvh")
    edited = pipe(speech, emotion="anger", steps=4, seed=2, edit_joints=["left_hand"],
                  reference=tmp_path / "reference.bvh")
    left = [i for i, n in enumerate(edited.skeleton.names) if n.startswith("LeftHand")]
    kept = [i for i in range(edited.skeleton.num_joints) if i not in left]
    reread = read_bvh(tmp_path / "reference.bvh")
    np.testing.assert_allclose(np.abs(np.sum(edited.rotations[:, kept] * reread.rotations[:, kept], -1)), 1.0,
                               atol=1e-4)
    assert np.abs(np.sum(edited.rotations[:, left] * reread.rotations[:, left], -1)).min() < 0.999


def test_a_seed_pose_leads_into_the_first_frames(pipe, speech, tmp_path):
    """OHGesture fades in from the seed's last pose; EMoG's first 4 frames ARE the seed's last 4 (they
    are inpainted: a fade from the held last pose would step back in time)."""
    take = synthesize_take(0, seconds=6, seed=4, fps=pipe.fps)
    apex = round(take.stroke_onsets[3] * pipe.fps)  # arms raised: far from the rest-like output
    write_bvh(take.motion.slice(0, apex + 1), tmp_path / "seed.bvh")
    motion = pipe(speech, emotion="sadness", steps=4, seed=6, seed_bvh=tmp_path / "seed.bvh")
    unseeded = pipe(speech, emotion="sadness", steps=4, seed=6)
    seed = read_bvh(tmp_path / "seed.bvh")

    def closeness(m, frame=0, to=-1):
        return np.abs(np.sum(m.rotations[frame] * seed.rotations[to], -1)).min()

    assert closeness(motion) > 0.99 > closeness(unseeded)
    if not pipe.model.seed_gesture:
        for frame in range(EMOG_OVERLAP):
            assert closeness(motion, frame, frame - EMOG_OVERLAP) == pytest.approx(1.0, abs=1e-4)


@pytest.mark.slow
def test_long_audio_keeps_memory_flat(pipe):
    minute = synthesize_take(51, seconds=60.0, seed=12).audio
    peaks = []
    for repeats in (1, 3):
        audio = np.tile(minute, repeats)
        tracemalloc.start()
        frames = sum(chunk.num_frames for chunk in pipe.stream(audio, emotion="neutral", steps=2))
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert frames == round(len(audio) / SAMPLE_RATE * pipe.fps)
    # The features are computed window by window as the clips need them, and each chunk is handed out:
    # two more minutes hold nothing more (less than a quarter of one minute's samples).
    assert 0 < peaks[1] - peaks[0] < minute.nbytes / 4 or peaks[1] <= peaks[0]


def test_silent_audio_gives_valid_calm_motion(pipe):
    motion = pipe(np.zeros(3 * SAMPLE_RATE, dtype=np.float32), steps=4)
    assert motion.num_frames == round(3 * pipe.fps) and np.isfinite(motion.global_positions()).all()


def test_bad_requests_are_clear_errors(pipe, speech, tmp_path, data_dir):
    with pytest.raises(LabelError, match="happiness"):
        pipe(speech, emotion="joy")
    with pytest.raises(OhgestureError, match=r"lacks .* joints the model needs"):
        pipe(speech, seed_bvh=data_dir / "bandai_namco_motion1" / "dataset-1_bye_angry_001.bvh")
    with pytest.raises(CheckpointError):
        GesturePipeline.from_pretrained(tmp_path)


def test_generate_command_writes_bvh_npz_and_refuses_to_overwrite(pipe, speech, tmp_path, capsys):
    import soundfile

    soundfile.write(tmp_path / "talk.wav", speech, SAMPLE_RATE)
    out = tmp_path / "talk.bvh"
    args = ["generate", "--checkpoint", str(pipe.directory), "--audio", str(tmp_path / "talk.wav"),
            "--emotion", "happiness", "--steps", "3", "--out", str(out), "--npz", str(tmp_path / "talk.npz")]
    assert main(args) == 0
    assert read_bvh(out).num_frames == round(7.3 * pipe.fps)
    assert np.load(tmp_path / "talk.npz")["positions"].shape[1:] == (pipe.full_skeleton.num_joints, 3)
    assert main(args) == 2 and "exists already" in capsys.readouterr().err
    other = "linear" if pipe.model.prediction == "x0" else "sqrt"  # not what "auto" picks for it
    respaced = tmp_path / "respaced.bvh"  # the same seed, other timesteps
    assert main([*args[:-4], "--spacing", other, "--out", str(respaced)]) == 0
    assert not np.allclose(read_bvh(respaced).rotations, read_bvh(out).rotations, atol=1e-3)
    bad = ["generate", "--checkpoint", str(pipe.directory), "--audio", str(tmp_path / "absent.wav"),
           "--out", str(tmp_path / "x.bvh")]
    assert main(bad) == 2 and "absent.wav" in capsys.readouterr().err
    assert not (tmp_path / "x.bvh").exists()
    joy = [*args[:5], "--emotion", "joy", "--out", str(tmp_path / "y.bvh")]
    assert main(joy) == 2 and "happiness" in capsys.readouterr().err
    (tmp_path / "file.txt").write_text("not a folder")
    unwritable = [*args[:7], "--out", str(tmp_path / "file.txt" / "z.bvh")]
    assert main(unwritable) == 2 and "file.txt" in capsys.readouterr().err
    video = [*args[:7], "--out", str(tmp_path / "v.bvh"), "--video", str(tmp_path / "v.mp4")]
    assert main(video) == 0 and (tmp_path / "v.mp4").stat().st_size > 1000
    assert main(["info", str(pipe.directory)]) == 0
    summary = capsys.readouterr().out
    assert "emotions: neutral, happiness" in summary and "speakers: 0 ava, 1 ben" in summary
    assert "trained: 20 steps" in summary  # from config.json, as the trainer state says
    assert torch.load(pipe.directory / "trainer_state.pt", weights_only=False)["step"] == 20
    speaker = [*args[:7], "--speaker", "ben", "--out", str(tmp_path / "s.bvh")]
    assert main(speaker) == 0 and read_bvh(tmp_path / "s.bvh").num_frames == round(7.3 * pipe.fps)
    wrong = [*args[:7], "--speaker", "zoe", "--out", str(tmp_path / "w.bvh")]
    assert main(wrong) == 2 and "ava, ben" in capsys.readouterr().err and not (tmp_path / "w.bvh").exists()


def test_evaluate_scores_the_model_beside_the_baselines(pipe, cache, tmp_path, capsys):
    import json

    out = tmp_path / "report.json"
    args = ["evaluate", "--checkpoint", str(pipe.directory), "--data", str(cache), "--split", "test",
            "--steps", "3", "--out", str(out)]
    assert main(args) == 0
    report = json.loads(out.read_text())
    assert set(report["scores"]) == {"model", "ground_truth", "mean_pose", "random_clip", "noise"}
    spacing = "sqrt" if pipe.model.prediction == "x0" else "linear"  # "auto", as it stood for this model
    assert (report["sampler"], report["spacing"]) == ("ddim", spacing)
    truth, model = report["scores"]["ground_truth"], report["scores"]["model"]
    assert abs(truth["fgd_raw"]) < 1e-6 < model["fgd_raw"]
    assert 0.0 <= model["beat_align"] <= 1.0 and report["scores"]["mean_pose"]["l1_diversity"] < 1e-6
    assert truth["acceleration_ratio"] == pytest.approx(1.0) and report["scores"]["noise"]["jerk_ratio"] > 1
    assert "| ground_truth |" in out.with_suffix(".md").read_text()
    assert main(args) == 2 and "exists already" in capsys.readouterr().err
