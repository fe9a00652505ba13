"""GesturePipeline: a checkpoint plus speech (and transcript, emotion, seed pose) in, a Motion out.

Speech of any length: the features are computed window by window as the clips need them
(:mod:`ohgesture.features.incremental`, the same rows a live stream gets), and the model generates
clips of the length it was trained on, each overlapping the previous one:

- OHGesture: the ``seed_frames`` (8) generated frames just before a clip are its seed gesture ``s``,
  as a training window's seed is the frames before it;
- EMoG: the frames a clip shares with the previous one (4) are fixed to them by inpainting.

Every clip has the trained length: the last one ends with the audio, overlapping the one before by as
much as it takes (a shorter, zero-padded clip would show the models frames they never saw in training).
A seed pose (a BVH leading into the speech) seeds the first clip the same way: OHGesture's first frames
fade in from its last pose, and EMoG's first 4 frames are the seed's last 4 (no fade: they already are).

Over each overlap the two clips are cross-faded in rotation space (slerp, root translation linearly).
No tail is dropped: the output has ``round(duration * fps)`` frames. Each clip draws its noise from a
generator seeded by ``(seed, clip)``, so :meth:`GesturePipeline.stream` yields exactly the frames of a
full call, and the same seed gives the same motion bit for bit.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from ohgesture.checkpoint import CheckpointError, load_checkpoint
from ohgesture.clip_ties import tied_frames
from ohgesture.conditioning import Conditioning
from ohgesture.data.compatibility import stale_speech_features
from ohgesture.data.normalize import denormalize, normalize
from ohgesture.diffusion import Known, make_schedule, paste_known
from ohgesture.diffusion.threshold import DynamicThreshold
from ohgesture.errors import LabelError, OhgestureError
from ohgesture.features.audio import SAMPLE_RATE, load_audio, motion_frame_count
from ohgesture.features.incremental import FeatureStream, FinishedFeatures, checkpoint_feature_stream
from ohgesture.features.labels import LabelSet
from ohgesture.features.text import Word, read_transcript, text_features
from ohgesture.generation_options import (
    DEFAULT_PRECISION,
    DEFAULT_SAMPLER,
    DEFAULT_SCHEDULE,
    DEFAULT_SPACING,
    DEFAULT_STEPS,
    PRECISIONS,
    SCHEDULES,
    SPACINGS,
)
from ohgesture.models.precision import bfloat16_copy
from ohgesture.models.registry import build_model
from ohgesture.motion import Motion, Representation, decode, encode, expand_motion, read_bvh, resample
from ohgesture.motion.representation import root_state
from ohgesture.motion.rotations import quat_slerp
from ohgesture.motion.smoothing import check_cutoff, smooth_rotations
from ohgesture.motion.subsets import resolve_joints, subset_motion, subset_skeleton
from ohgesture.sampling import sample_clip, sample_tied

EMOG_OVERLAP = 4
AUTO_BF16_CLIPS = 4  # "auto" precision: bfloat16 from batches of this many clips (smaller ones gain nothing)
PARALLEL_CLIPS = 16  # clips denoised side by side: per clip, batches of 16 cost 2x to 5x less on 2 cores
LOOKAHEAD_FADE = 2  # frames a look-ahead clip fades in from the previous clip's guess (docs/streaming.md)


@dataclass(frozen=True)
class Request:
    """Everything one generation asks for, resolved to ids and arrays."""

    emotion: int
    speaker: int
    emotion_to: int | None
    mix: float | None
    guidance: float
    steps: int
    spacing: str  # "auto", "sqrt" or "linear": which trained steps the sampler visits
    sampler: str
    precision: str  # "auto", "float32", or "bfloat16" (GesturePipeline.request)
    seed: int
    seed_features: np.ndarray | None  # (T', J, C) normalised: the seed pose, whose last frames lead in
    reference: np.ndarray | None  # (T, J, C) normalised, the motion to edit
    edit_mask: np.ndarray | None  # (J,) bool, True for the joints to regenerate
    reference_motion: Motion | None  # at the model's fps


class GesturePipeline:
    """Generate gestures with a trained checkpoint (see the module docstring for long audio)."""

    def __init__(self, checkpoint_dir: str | os.PathLike, device: str | torch.device = "cpu"):
        checkpoint = load_checkpoint(checkpoint_dir)
        record = checkpoint.config
        if record.get("format") != "ohgesture-gesture-model" or checkpoint.skeleton is None:
            raise CheckpointError(checkpoint.directory, "is not a gesture model checkpoint")
        self.directory = checkpoint.directory
        self.record = record
        self.device = torch.device(device)
        self.model = _build(record).to(self.device).eval()
        try:
            self.model.load_state_dict(checkpoint.weights)
        except RuntimeError as error:  # the weights' names or shapes are not those the config builds
            detail = str(error).strip().splitlines()[-1].strip()[:200]
            problem = f"weights do not fit config.json ({detail})"
            raise CheckpointError(checkpoint.directory, problem) from None
        self.statistics = {k: v.numpy() for k, v in checkpoint.normalizer.items()}
        self.full_skeleton = checkpoint.skeleton
        self.skeleton = subset_skeleton(self.full_skeleton, record["joints"])
        self.representation = Representation.from_dict(record["representation"])
        self.labels = LabelSet(record["labels"]["title"], record["labels"]["names"])
        self.speakers = list(record.get("speakers") or [])
        self.fps = float(record["fps"])
        self.clip_frames = int(record["clip_frames"])
        self.seed_frames = int(record["seed_frames"])
        self.overlap = self.seed_frames if self.model.seed_gesture else EMOG_OVERLAP
        if self.clip_frames < self.overlap + self.seed_frames + 1:
            raise CheckpointError(
                self.directory,
                f"clips of {self.clip_frames} frames are too short for "
                f"{self.overlap} overlapping and {self.seed_frames} seed frames",
            )
        stale = stale_speech_features(record.get("cache_version"), record["audio_features"])
        if stale:
            raise CheckpointError(self.directory, f"{stale}: train it again on a new cache")
        self.threshold = x0_threshold(self.model.prediction, record.get("x0_bound"))
        self._speech_encoder = None
        # the share of training windows whose audio was hidden after a random point (0: none)
        self.audio_lookahead = float(record["train_config"]["data"].get("audio_lookahead", 0.0))
        self.schedule = make_schedule(
            record["train_config"]["diffusion"]["schedule"], record["train_config"]["diffusion"]["steps"]
        )

    @classmethod
    def from_pretrained(cls, checkpoint_dir: str | os.PathLike, device: str | torch.device = "cpu"):
        return cls(checkpoint_dir, device)

    # -- features ---------------------------------------------------------------------------------

    def feature_stream(self) -> FeatureStream:
        """Incremental speech features as the model was trained on (not yet normalised).

        The pipeline's offline features are this stream's rows with all the audio pushed at once, so
        a live stream and a call on the whole file see the same features, bit for bit.
        """
        return checkpoint_feature_stream(self.record, self.speech_encoder)

    def speech_encoder(self):
        """The checkpoint's speech encoder, loaded once."""
        if self._speech_encoder is None:
            from ohgesture.features.speech_encoder import checkpoint_speech_encoder

            self._speech_encoder = checkpoint_speech_encoder(self.record, device=str(self.device))
        return self._speech_encoder

    def normalized(self, rows: dict[str, np.ndarray]) -> np.ndarray:
        """(T, Da): each feature's rows normalised with the training statistics, side by side."""
        return np.concatenate([normalize(rows[name], self.statistics, name) for name in rows], axis=-1)

    def audio_features(self, audio: np.ndarray) -> np.ndarray:
        """(T, Da) normalised speech features of 16 kHz audio, as the model was trained on."""
        features = self.feature_stream()
        features.push(np.asarray(audio, np.float32))
        features.end()
        return self.normalized(features.rows(0, features.total_frames))

    def text_features(self, words: Sequence[Word], frames: int) -> np.ndarray | None:
        return text_features(words, self.fps, frames) if self.record["text"] else None

    def motion_features(self, motion: Motion) -> np.ndarray:
        """(T, J, C) normalised features of a user's BVH motion on the model's skeleton at its fps."""
        missing = [name for name in self.skeleton.names if name not in motion.skeleton.names]
        if missing:
            shown = ", ".join(missing[:8]) + (" ..." if len(missing) > 8 else "")
            raise OhgestureError(
                f"the motion's skeleton lacks {len(missing)} joints the model needs: {shown}"
            )
        motion = resample(subset_motion(motion, self.skeleton.names), self.fps)
        features = encode(motion, self.representation)
        return normalize(features, self.statistics, "motion")

    # -- generation -------------------------------------------------------------------------------

    def __call__(self, audio, transcript=None, *, smooth: float | None = None,
                 schedule: str = DEFAULT_SCHEDULE, clips_per_batch: int = PARALLEL_CLIPS,
                 features: FinishedFeatures | None = None, **options) -> Motion:
        """Gestures for ``audio`` (a path or 16 kHz samples), as long as the audio, on the full skeleton.

        Takes the options of :meth:`stream` and :meth:`request`. ``schedule``: "parallel" denoises the
        clips side by side, each tied to the current estimates of the ones before it (several times
        faster on a CPU, docs/PERFORMANCE.md); "sequential" one after another, each seeded by the
        finished one before: exactly :meth:`stream`'s chunks joined. ``clips_per_batch``: how many
        clips the parallel schedule denoises at once (memory grows with it; a GPU takes more), the
        first of each batch seeded by the finished clips before it.
        ``smooth``: a cut-off in Hz for a zero-phase low-pass of the whole motion (``smooth_rotations``;
        it needs the future frames, so :meth:`stream` has no such option); None leaves the motion as sampled.
        ``features``: this audio's speech features computed beforehand, as :meth:`feature_stream` gives
        them (``generate`` has them computed in another process while it starts: features.prefetch).
        """
        if smooth is not None:
            check_cutoff(smooth, self.fps)
        _check_schedule(schedule, clips_per_batch)
        if schedule == "sequential":
            motion = concatenate(list(self.stream(audio, transcript, features=features, **options)))
        else:
            chunks = self._side_by_side(audio, transcript, clips_per_batch, features, **options)
            motion = concatenate(list(chunks))
        return motion if smooth is None else smooth_rotations(motion, smooth)

    def _side_by_side(self, audio, transcript, width: int, computed: FinishedFeatures | None, *,
                      asr: bool = False, progress=None, **controls) -> Iterator[Motion]:
        """The parallel schedule of a whole file: its features first (unless ``computed``), then
        the clips of the exact schedule, ``width`` at a time side by side
        (:meth:`ClipStream.run_side_by_side`)."""
        samples, frames, text = self._inputs(audio, transcript, asr)
        clips = ClipStream(self, self.request(frames, **controls), _rows_of(text), progress, frames)
        features = computed
        if features is None:
            features = self.feature_stream()
            features.push(samples)
            features.end(frames)
        yield from clips.run_side_by_side(StreamedFeatures(self, _matching(features, samples, frames)), width)

    def _inputs(self, audio, transcript, asr: bool) -> tuple[np.ndarray, int, np.ndarray | None]:
        """(16 kHz samples, the output's frames, text features (T, Dt) or None) of a call's inputs."""
        samples = load_audio(audio) if isinstance(audio, str | os.PathLike) else np.asarray(audio, np.float32)
        frames = motion_frame_count(len(samples), self.fps)
        if frames < 1:
            raise OhgestureError("the audio is shorter than one motion frame")
        words = self._words(samples, transcript, asr)
        return samples, frames, self.text_features(words, frames)

    def stream(
        self, audio, transcript=None, *, asr: bool = False, progress=None,
        features: FinishedFeatures | None = None, **controls
    ) -> Iterator[Motion]:
        """Yield the motion in chunks as clips finish; together they are exactly a full call's frames.

        The features are computed clip by clip as the clips need them (a second of audio at a time),
        so the first chunk comes after about two clips' worth of work, however long the audio.
        ``transcript``: a transcript file (TextGrid, JSON, TSV, text); ``asr``: transcribe the speech
        instead; ``progress(done, total)`` after each clip; ``features``: as in :meth:`__call__`.
        ``controls``: those of :meth:`request`.
        """
        samples, frames, text = self._inputs(audio, transcript, asr)
        clips = ClipStream(self, self.request(frames, **controls), _rows_of(text), progress, frames)
        if features is not None:
            yield from clips.run(StreamedFeatures(self, _matching(features, samples, frames)))
            return
        streamed = StreamedFeatures(self, self.feature_stream())
        for first in range(0, len(samples), SAMPLE_RATE):
            streamed.push(samples[first : first + SAMPLE_RATE])
            yield from clips.run(streamed)
        streamed.end(frames)
        yield from clips.run(streamed)

    def stream_features(
        self,
        audio_features: np.ndarray,
        text_features: np.ndarray | None = None,
        *,
        progress=None,
        **controls,
    ) -> Iterator[Motion]:
        """:meth:`stream` from precomputed, normalised features (T, Da) and (T, Dt) (evaluation uses it).

        ``controls``: those of :meth:`request`; ``progress(done, total)`` after each clip.
        """
        frames = len(audio_features)
        clips = ClipStream(self, self.request(frames, **controls), _rows_of(text_features), progress, frames)
        yield from clips.run(PrecomputedFeatures(audio_features))

    def generate_batch(
        self, takes: Sequence[tuple[np.ndarray, np.ndarray | None]], controls: Sequence[dict],
        schedule: str = DEFAULT_SCHEDULE, clips_per_batch: int = PARALLEL_CLIPS,
    ) -> list[Motion]:
        """The motion of several takes from precomputed features, in the ``schedule`` of :meth:`__call__`.

        ``takes``: (audio (T, Da), text (T, Dt) or None) of each take, normalised; ``controls``: each
        take's options of :meth:`request` (emotion, seed, ...; steps, spacing, sampler, guidance and mix
        shared).
        Parallel: each take's clips ``clips_per_batch`` at a time side by side, as :meth:`__call__`
        gives it. Sequential: clip ``k`` of every take in one batch (batches amortise a forward pass's
        overhead: per clip, the paper-size EMoG costs 4.9x less in batches of 16 on two cores), so each
        take's motion is what :meth:`stream_features` gives it alone, up to float rounding.
        """
        _check_schedule(schedule, clips_per_batch)
        streams = [ClipStream(self, self.request(len(audio), **options), _rows_of(text), None, len(audio))
                   for (audio, text), options in zip(takes, controls, strict=True)]
        if schedule == "parallel":
            return [concatenate(list(clips.run_side_by_side(PrecomputedFeatures(audio), clips_per_batch)))
                    for clips, (audio, _) in zip(streams, takes, strict=True)]
        features = [PrecomputedFeatures(audio) for audio, _ in takes]
        chunks: list[list[Motion]] = [[] for _ in takes]
        while True:
            jobs = []
            for position, (clips, inputs) in enumerate(zip(streams, features, strict=True)):
                job = clips.next_job(inputs)
                if job is None:
                    chunks[position] += clips.close(inputs)
                else:
                    chunks[position] += job.ready
                    jobs.append((position, job))
            if not jobs:
                return [concatenate(parts) for parts in chunks]
            sampled = self.sample_clips([job for _, job in jobs])
            for (position, job), values in zip(jobs, sampled, strict=True):
                chunks[position] += streams[position].finish(job, values, features[position])

    def request(
        self,
        frames: int | None = None,
        *,
        emotion: str | None = None,
        speaker: str | int | None = None,
        emotion_to: str | None = None,
        mix: float | None = None,
        guidance: float = 1.0,
        steps: int = DEFAULT_STEPS,
        spacing: str = DEFAULT_SPACING,
        sampler: str = DEFAULT_SAMPLER,
        precision: str = DEFAULT_PRECISION,
        seed: int = 0,
        seed_bvh=None,
        edit_joints=None,
        reference=None,
    ) -> Request:
        """The generation controls, checked and resolved (``frames``: the output's length, if known).

        ``emotion``: a name of the checkpoint's label set (None: the null emotion; EMoG reads it from
        the audio); ``speaker``: a speaker of the training data, by name or id (see
        :meth:`speaker_id`; None: the null speaker, which training drops to); ``guidance``: gamma of
        classifier-free guidance (Eq. 1.9, 1 = the conditional model); ``emotion_to`` and ``mix``:
        interpolate between two emotions (mix 1 = ``emotion``); ``steps``, and their ``spacing``:
        "sqrt" (more of them at high noise), "linear" (DDIM's even spacing), or "auto": sqrt for
        networks that predict x0, linear for eps and v ones (docs/schedules.md); ``sampler`` (one of
        ``diffusion.SAMPLERS``: "ddim", "dpmpp" or "ddpm"); ``precision``: "float32", "bfloat16"
        (OHGesture under bfloat16 autocast, EMoG with its trunk's weights in bfloat16), or "auto":
        bfloat16 where it was measured faster, batches of 4 clips or more on a CPU with AMX
        (OHGesture 1.9x, EMoG 2x in batches of 16; docs/schedules.md), else float32; ``seed``: same
        seed, same motion (on the same thread count); ``seed_bvh``: a motion (BVH path or Motion)
        whose end the gestures start from; ``edit_joints`` (names or groups) with ``reference``:
        regenerate only those joints of the reference (needs ``frames``).
        """
        if precision not in PRECISIONS:
            raise OhgestureError(f"unknown precision {precision!r}; expected one of {', '.join(PRECISIONS)}")
        if spacing not in SPACINGS:
            raise OhgestureError(f"unknown step spacing {spacing!r}; expected one of {', '.join(SPACINGS)}")
        trained_steps = len(self.schedule.betas)
        if not 1 <= steps <= trained_steps:
            raise OhgestureError(f"steps must be between 1 and the {trained_steps} the model was trained "
                                 f"with, not {steps}")
        reads_emotion = hasattr(self.model, "classify")  # EMoG hears the emotion in the audio
        _warn_ineffective(emotion, guidance, reference, edit_joints, reads_emotion=reads_emotion)
        emotion_id = -1 if emotion is None else self.labels.id(emotion)
        target = None if emotion_to is None else self.labels.id(emotion_to)
        if (target is None) != (mix is None):
            raise OhgestureError("emotion_to and mix go together (mix 1 = emotion, 0 = emotion_to)")
        if emotion_id < 0 and target is not None:
            raise OhgestureError("interpolating needs a starting emotion as well as emotion_to")
        seed_features = None
        if seed_bvh is not None:
            seed_features = self.motion_features(_motion(seed_bvh))
        reference_features = mask = reference_motion = None
        if edit_joints is not None:
            if reference is None:
                raise OhgestureError("editing joints needs a reference motion to keep the rest from")
            if frames is None:
                raise OhgestureError("editing joints needs the whole audio (it is not available live)")
            reference_motion = _motion(reference)
            if reference_motion.duration < (frames - 1) / self.fps:
                name = "the reference" if isinstance(reference, Motion) else str(reference)
                raise OhgestureError(f"{name}: the reference lasts {reference_motion.duration:.2f} s, "
                                     f"less than the {frames / self.fps:.2f} s of speech")
            reference_motion = resample(reference_motion, self.fps)  # once, not for every chunk
            reference_features = _fit_frames(self.motion_features(reference_motion), frames)
            mask = np.zeros(self.skeleton.num_joints, dtype=bool)
            mask[resolve_joints(self.skeleton, edit_joints)] = True
        return Request(
            emotion_id,
            self.speaker_id(speaker),
            target,
            mix,
            guidance,
            steps,
            spacing,
            sampler,
            precision,
            seed,
            seed_features,
            reference_features,
            mask,
            reference_motion,
        )

    def speaker_id(self, speaker: str | int | None) -> int:
        """The id of a training speaker given by name (case ignored) or by id; -1 (the null) for None."""
        if speaker is None:
            return -1
        if not self.speakers:
            raise LabelError("this checkpoint was trained without speaker labels")
        text = str(speaker)
        folded = [name.lower() for name in self.speakers]
        if text.lower() in folded:
            return folded.index(text.lower())
        if text.isdigit() and int(text) < len(self.speakers):
            return int(text)
        raise LabelError(f"unknown speaker '{speaker}'; valid: {', '.join(self.speakers)} "
                         f"(or ids 0..{len(self.speakers) - 1})")

    def _words(self, samples: np.ndarray, transcript, asr: bool) -> list[Word]:
        if not self.record["text"]:
            if transcript is not None or asr:
                warnings.warn("the checkpoint was trained without text: a transcript has no effect",
                              stacklevel=3)
            return []
        if transcript is not None:
            return read_transcript(transcript, samples)
        if asr:
            from ohgesture.features.asr import transcribe

            return transcribe(samples)
        return []

    def sample_clips(self, jobs: Sequence[ClipJob]) -> list[np.ndarray]:
        """Each job's clip of normalised features (N, J, C), the jobs of one length in one batch.

        Every clip draws its noise from its own generator, seeded by ``(seed, clip)``: a clip comes out
        the same (to float rounding) whether it is sampled alone or beside the clips of other takes.
        """
        by_length: dict[int, list[int]] = {}
        for position, job in enumerate(jobs):
            by_length.setdefault(len(job.audio), []).append(position)
        clips: list[np.ndarray] = [np.empty(0)] * len(jobs)
        for positions in by_length.values():
            batch = self._sample_batch([jobs[p] for p in positions])  # (B, N, J, C)
            for position, clip in zip(positions, batch, strict=True):
                clips[position] = clip
        return clips

    def _sample_batch(self, jobs: Sequence[ClipJob]) -> np.ndarray:
        """(B, N, J, C) for jobs of one clip length and the same sampler settings, in one batch."""
        seeds = [self._seed(job.index, job.start, job.request, job.recent) for job in jobs]
        cond = self._conditioning(jobs, [tokens for tokens, _ in seeds])
        known = [self._known(len(job.audio), job.start, job.request, _inpainted(job, values))
                 for job, (_, values) in zip(jobs, seeds, strict=True)]
        network, options = self._sampling(jobs)
        clip = sample_clip(network, cond, len(jobs[0].audio), self.schedule,
                           known=_stack_known(known, self.device), **options)
        return clip.cpu().numpy()

    def sample_tied(self, jobs: Sequence[ClipJob]) -> np.ndarray:
        """(B, N, J, C): consecutive clips of one take (of one length) denoised side by side, each
        reading what it takes from the clips before it from their current x0 estimates at every step
        (:func:`~ohgesture.sampling.sample_tied`): OHGesture's seed (the frames before the clip),
        EMoG's inpainted overlap. The first clip reads the finished frames before it (``recent``), as
        the sequential schedule does; at the first step the tied seeds are the null seed and the tied
        overlaps free. Each clip draws its noise from the generator of ``(seed, clip)``.
        """
        if len(jobs) == 1:
            return self._sample_batch(jobs)
        length, device = len(jobs[0].audio), self.device
        starts = [job.start for job in jobs]
        first_seed, first_overlap = self._seed(jobs[0].index, jobs[0].start, jobs[0].request, jobs[0].recent)
        cond = self._conditioning(jobs, [first_seed] + [None] * (len(jobs) - 1))
        known = [self._known(length, jobs[0].start, jobs[0].request, first_overlap)]
        static = _stack_known(known + [self._known(length, job.start, job.request, None) for job in jobs[1:]],
                              device)  # None when nothing is fixed
        if self.model.seed_gesture:  # the S frames before each clip
            region = np.array(starts)[:, None] + np.arange(-self.seed_frames, 0)  # (B, S)
            base = torch.from_numpy(np.stack(
                [first_seed if first_seed is not None else self._null_seed()]
                + [self._finished(jobs[0].recent, frames) for frames in region[1:]])).to(device)
        else:  # the clip's own frames, tied where the clips before cover them
            region = np.array(starts)[:, None] + np.arange(length)  # (B, N)
            nothing = torch.zeros((len(jobs), *self._motion_shape(length)), device=device)
            values, mask = (nothing, nothing) if static is None else (static.values, static.mask)
        ties = tied_frames(starts, length, region).to(device)
        given = cond.seed_mask if cond.seed_mask is not None else torch.zeros(len(jobs), dtype=torch.bool,
                                                                              device=device)

        def tie(previous: torch.Tensor | None) -> tuple[Conditioning, Known | None]:
            if previous is None:
                return cond, static
            if static is not None:  # what the clips will end with: their fixed parts exact
                previous = paste_known(previous, static)
            if self.model.seed_gesture:
                seeded = replace(cond, seed=ties.fill(base, previous), seed_mask=given | ties.tied.any(1))
                return seeded, static
            tied = ties.tied[..., None, None]  # (B, N, 1, 1)
            return cond, Known(ties.fill(values, previous), torch.where(tied, 1.0, mask))

        network, options = self._sampling(jobs)
        clips = sample_tied(network, tie, length, self.schedule, **options)
        return clips.cpu().numpy()

    def _conditioning(self, jobs: Sequence[ClipJob], seed_tokens: Sequence[np.ndarray | None]
                      ) -> Conditioning:
        """The batch's Conditioning; ``seed_tokens`` (S, J, C) or None per job (the null seed)."""
        device = self.device
        stacked = lambda values: torch.from_numpy(np.stack(values)).to(device)  # noqa: E731
        seeded = any(tokens is not None for tokens in seed_tokens)
        return Conditioning(
            audio=stacked([np.asarray(job.audio, np.float32) for job in jobs]),
            text=None if jobs[0].text is None else stacked([job.text for job in jobs]),
            emotion=torch.tensor([job.request.emotion for job in jobs], device=device),
            speaker=torch.tensor([job.request.speaker for job in jobs], device=device),
            seed=stacked([self._null_seed() if t is None else t for t in seed_tokens]) if seeded else None,
            seed_mask=torch.tensor([t is not None for t in seed_tokens], device=device) if seeded else None,
        )

    def _sampling(self, jobs: Sequence[ClipJob]) -> tuple[torch.nn.Module, dict]:
        """The network the jobs run on, and the sampler options they share, with one generator per job
        seeded by ``(seed, clip)``."""
        first = jobs[0].request
        settings = {(r.steps, r.spacing, r.sampler, r.guidance, r.mix, r.precision)
                    for r in (j.request for j in jobs)}
        if len(settings) > 1 or len({j.request.emotion_to is None for j in jobs}) > 1:
            raise OhgestureError("clips sampled in one batch must share steps, spacing, sampler, guidance, "
                                 "mix and precision")
        device = self.device
        targets = [job.request.emotion_to for job in jobs]
        generators = [torch.Generator(device).manual_seed(
            int(np.random.SeedSequence([job.request.seed, job.index]).generate_state(1)[0])) for job in jobs]
        network, autocast = self._network(first.precision, len(jobs))
        return network, {"sampler": first.sampler, "steps": first.steps, "spacing": first.spacing,
                         "guidance": first.guidance,
                         "emotion_to": None if targets[0] is None else torch.tensor(targets, device=device),
                         "mix": first.mix, "generator": generators, "threshold": self.threshold,
                         "bf16": autocast}

    def _network(self, precision: str, clips: int) -> tuple[torch.nn.Module, bool]:
        """The network a batch of ``clips`` runs on, and whether under bfloat16 autocast: the float32
        model, or in bfloat16 (see :meth:`request`) the :attr:`bfloat16_model`, which for OHGesture is
        the model itself under autocast."""
        if not self._bf16(precision, clips):
            return self.model, False
        return self.bfloat16_model, not self.model.bfloat16_trunk

    @functools.cached_property
    def bfloat16_model(self) -> torch.nn.Module:
        """The network bfloat16 batches run on, made on first use: for a model that names a trunk
        (EMoG) a copy whose trunk holds bfloat16 weights, cast once (under autocast its float32 weights
        were recast at every call, 1.7x slower than float32); else the model itself, under autocast."""
        return bfloat16_copy(self.model) if self.model.bfloat16_trunk else self.model

    def _bf16(self, precision: str, clips: int) -> bool:
        """Whether a batch of ``clips`` runs in bfloat16 (see :meth:`request`)."""
        if precision != "auto":
            return precision == "bfloat16"
        gains = self.device.type == "cpu" and self.model.cpu_bf16_gain and _cpu_has_amx()
        return gains and clips >= AUTO_BF16_CLIPS

    def _motion_shape(self, frames: int) -> tuple[int, int, int]:
        """(N, J, C) of ``frames`` frames of the model's normalised motion features."""
        return frames, self.skeleton.num_joints, self.statistics["motion_mean"].shape[-1]

    def _finished(self, recent: Recent, frames: np.ndarray) -> np.ndarray:
        """(F, J, C): the finished features of ``frames`` (numbers in the take), zeros where none is."""
        values = np.zeros(self._motion_shape(len(frames)), np.float32)
        if recent.features is not None:
            index = frames - recent.start
            held = (index >= 0) & (index < len(recent.features))
            values[held] = recent.features[index[held]]
        return values

    def _null_seed(self) -> np.ndarray:
        """(S, J, C) zeros: the seed of a clip without one in a batch with seeds (its mask is False)."""
        return np.zeros(self._motion_shape(self.seed_frames), np.float32)

    def _seed(self, index: int, start: int, request: Request, recent: Recent):
        """(OHGesture's seed condition (S, J, C), or None; EMoG's frames to inpaint at the start, or None).

        OHGesture's seed is the S frames just before the clip, as a training window's: the seed pose's
        last frames for the first clip, then the generated frames before ``start``. EMoG fixes the frames
        it shares with the clips before by inpainting: the seed pose's last 4 frames for the first clip.
        """
        if self.model.seed_gesture:
            source = request.seed_features if start == 0 else recent.before(start, self.seed_frames)
            return (None if source is None else _fit_frames(source, self.seed_frames, pad_front=True)), None
        if index == 0:
            return None, (None if request.seed_features is None else request.seed_features[-EMOG_OVERLAP:])
        return None, recent.after(start)

    def _known(self, length: int, start: int, request: Request, overlap_values: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray] | None:
        """What inpainting fixes, (values, mask) each (N, J, C): the edited motion's other joints, and
        the overlap with the last clip; None when nothing is fixed."""
        if request.reference is None and overlap_values is None:
            return None
        shape = self._motion_shape(length)
        values = np.zeros(shape, dtype=np.float32)
        mask = np.zeros(shape, dtype=np.float32)
        if request.reference is not None:
            values[:] = request.reference[start : start + length]
            mask[:, ~request.edit_mask] = 1.0
        if overlap_values is not None:
            count = min(len(overlap_values), length)
            values[:count] = overlap_values[len(overlap_values) - count :]
            mask[:count] = 1.0
        return (values, mask) if mask.any() else None

    def _held(self, features: np.ndarray, frames: int) -> Motion:
        """One pose (J, C) held for ``frames`` frames: what the output fades in from after a seed pose."""
        return self._decode(np.repeat(features[None], frames, axis=0), None, 0)

    def _decode(self, features: np.ndarray, previous: Motion | None, offset: int) -> Motion:
        raw = denormalize(features, self.statistics, "motion")
        start = root_state(previous, self.representation, offset) if previous is not None else None
        return decode(raw, self.skeleton, self.fps, self.representation, start)

    def _output(self, motion: Motion, request: Request, first_frame: int) -> Motion:
        """A finished chunk on the full skeleton: other joints at rest, or following the reference."""
        reference = None
        if request.reference_motion is not None:
            reference = request.reference_motion.slice(first_frame, first_frame + motion.num_frames)
            reference = _fit_motion(reference, motion.num_frames)
        return expand_motion(motion, self.full_skeleton, reference)


@dataclass(frozen=True)
class ClipJob:
    """One clip to sample: its place in the take, its inputs, and the chunks final before it."""

    index: int
    start: int
    audio: np.ndarray  # (N, Da) normalised
    text: np.ndarray | None  # (N, Dt)
    request: Request
    recent: Recent
    shared: int | None  # look-ahead: the first so many frames are those handed out, inpainted
    ready: list[Motion]


class ClipStream:
    """The pipeline's clip schedule, run as the features arrive: each clip is sampled once its inputs
    are there, and its frames are handed out as soon as no later clip changes them.

    Exact (``lookahead=None``): the offline schedule (:func:`clip_starts`); a clip is sampled when the
    features of all its frames are final, and its frames before the next clip's start are yielded as
    soon as that start is known: at once for a file, whose length is known (``frames``), else when the
    next clip's features are final (the full call and :meth:`GesturePipeline.stream` are this).
    Look-ahead ``L`` frames: a clip every ``hop = max(L, overlap)`` frames, sampled as soon as the
    audio reaches ``L`` frames past the ``hop`` frames it emits; it sees the audio up to there and
    zeros after (the normalised mean: how ``data.audio_lookahead`` hides the audio in training). It
    starts ``overlap`` frames before the frames it emits, and those are inpainted to the frames
    handed out already (OHGesture seeded, as offline, by the frames before them), so its emitted
    frames are its own, continuing what was sent; only their first ``LOOKAHEAD_FADE`` (2) fade in
    from the previous clip's guess of them. Cross-fading all of them with the previous clip, whose
    frames there lay at its own cut, blurred the strokes (docs/streaming.md has the measurements).
    """

    def __init__(self, pipe: GesturePipeline, request: Request, text, progress=None,
                 frames: int | None = None, lookahead: int | None = None):
        self.pipe, self.request, self.text, self.progress = pipe, request, text, progress
        self.lookahead = lookahead
        self.hop = None if lookahead is None else max(lookahead, pipe.overlap, 1)
        self.index = 0
        self.previous: Motion | None = None
        self.recent = Recent(None, 0)
        self.previous_start = self.emitted = 0
        self.finished = False
        self.frames = frames  # the output's length, when known beforehand (a file)
        self.total_clips = None
        if frames is not None and lookahead is None:
            self.total_clips = len(clip_starts(frames, pipe.clip_frames, pipe.overlap))
        if progress is not None and self.total_clips is not None:
            progress(0, self.total_clips)

    def run(self, features) -> Iterator[Motion]:
        """Sample every clip whose inputs ``features`` now hold; yield the chunks that became final."""
        while (job := self.next_job(features)) is not None:
            yield from job.ready
            yield from self.finish(job, self.pipe.sample_clips([job])[0], features)
        yield from self.close(features)

    def run_side_by_side(self, features, width: int) -> Iterator[Motion]:
        """The exact schedule of ended audio, its clips sampled ``width`` at a time side by side
        (:meth:`GesturePipeline.sample_tied`), then taken in order as :meth:`run` takes them."""
        starts, length = self._starts(features)
        while self.index < len(starts):
            batch = [self._planned(index, starts[index], length, features)
                     for index in range(self.index, min(self.index + width, len(starts)))]
            for job, values in zip(batch, self.pipe.sample_tied(batch), strict=True):
                yield from self._ready_before(job.start)
                yield from self.finish(job, values, features)
        yield from self.close(features)

    def _planned(self, index: int, start: int, length: int, features) -> ClipJob:
        """Clip ``index`` of the exact schedule as a job; its ``recent`` is the frames finished now."""
        stop = min(start + self.pipe.clip_frames, length)
        return ClipJob(index, start, features.audio(start, stop), self.text(start, stop), self.request,
                       self.recent, None, [])

    def next_job(self, features) -> ClipJob | None:
        """The next clip to sample if its inputs are there, with the chunks final before it."""
        if self.finished or (clip := self._next_clip(features)) is None:
            return None
        start, audio = clip
        ready = self._ready_before(start)
        shared = None if self.lookahead is None else self.index * self.hop - start  # handed out already
        text = self.text(start, start + len(audio))
        return ClipJob(self.index, start, audio, text, self.request, self.recent, shared, ready)

    def _ready_before(self, start: int) -> list[Motion]:
        """Exact mode: the previous clip's frames not yet handed out before ``start``, the next clip's
        first frame (the frames after it are blended with that clip)."""
        if self.previous is None or self.lookahead is not None or self.emitted >= start:
            return []
        chunk = self._rest_of_previous(start - self.previous_start)
        self.emitted = start
        return [chunk]

    def close(self, features) -> Iterator[Motion]:
        """After the last clip of ended audio: the rest of it (exact mode)."""
        if features.total_frames is not None and not self.finished:
            self.finished = True
            if self.lookahead is None:
                yield self._rest_of_previous(self.previous.num_frames)

    def _next_clip(self, features) -> tuple[int, np.ndarray] | None:
        """(start, audio rows (N, Da)) of the next clip, if its inputs are there."""
        pipe, total = self.pipe, features.total_frames
        if self.lookahead is None:
            starts, length = self._starts(features)
            if self.index >= len(starts):
                return None
            start = starts[self.index]
            stop = min(start + pipe.clip_frames, length or features.frames)
            if total is None and stop > features.frames:
                return None
            return start, features.audio(start, stop)
        first = self.index * self.hop  # the first frame it emits
        start = max(first - pipe.overlap, 0)
        if total is not None:
            if first >= total:
                self.finished = True
                return None
            audio = features.audio(start, min(start + pipe.clip_frames, total))
        else:
            cut = first + self.hop + self.lookahead
            if not features.reaches(cut):
                return None
            audio = features.audio_if_ended(start, cut)
        hidden = np.zeros((pipe.clip_frames - len(audio), audio.shape[1]), np.float32)
        return start, np.concatenate([audio, hidden])

    def _starts(self, features) -> tuple[list[int], int | None]:
        """The exact schedule's clip starts known so far, and the output's length if known.

        With the length known (the audio has ended, or a file's length was given) it is the whole
        schedule; else the clips whose frames are all final, whose starts do not depend on the length.
        """
        clip, overlap = self.pipe.clip_frames, self.pipe.overlap
        length = features.total_frames if features.total_frames is not None else self.frames
        if length is not None:
            return clip_starts(length, clip, overlap), length
        known = features.frames
        return [s for s in clip_starts(known + 2 * clip, clip, overlap) if s + clip <= known], None

    def finish(self, job: ClipJob, values: np.ndarray, features) -> Iterator[Motion]:
        """Take the sampled clip ``values`` (N, J, C) of ``job``; yield the chunks final now."""
        pipe, request, start = self.pipe, self.request, job.start
        offset = start - self.previous_start
        self.recent = self.recent.extended(values, start, pipe.clip_frames + pipe.seed_frames)
        clip = pipe._decode(values, self.previous, offset)
        if self.index == 0 and request.seed_features is not None and pipe.model.seed_gesture:
            clip = crossfade(pipe._held(request.seed_features[-1], pipe.overlap), clip)
        if self.previous is not None and self.lookahead is None:
            clip = crossfade(self.previous.slice(offset, self.previous.num_frames), clip)
        if self.lookahead is not None:
            first = self.index * self.hop
            stop = first + self.hop
            if features.total_frames is not None:
                stop = min(stop, features.total_frames)
            part = clip.slice(first - start, stop - start)
            if self.previous is not None:  # soften the step inpainting leaves: fade in from the
                ahead = first - self.previous_start  # previous clip's guess of these frames
                part = crossfade(self.previous.slice(ahead, ahead + LOOKAHEAD_FADE), part)
            yield self._chunk(part, first)
            self.emitted = stop
        self.previous, self.previous_start = clip, start
        self.index += 1
        features.release(start)
        if self.lookahead is None:
            starts, length = self._starts(features)
            if length is not None and self.index < len(starts):  # the next start is known: hand out now
                yield self._rest_of_previous(starts[self.index] - start)
                self.emitted = starts[self.index]
        if self.progress is not None and self.total_clips is not None:
            self.progress(self.index, self.total_clips)

    def _rest_of_previous(self, stop: int) -> Motion:
        """The previous clip's frames from the first not yet emitted to ``stop`` (clip-relative)."""
        return self._chunk(self.previous.slice(self.emitted - self.previous_start, stop), self.emitted)

    def _chunk(self, motion: Motion, first_frame: int) -> Motion:
        return self.pipe._output(motion, self.request, first_frame)


class PrecomputedFeatures:
    """Normalised audio features (T, Da) computed beforehand: all final (evaluation uses them)."""

    def __init__(self, audio: np.ndarray):
        self.values = audio
        self.frames = self.total_frames = len(audio)

    def audio(self, start: int, stop: int) -> np.ndarray:
        return self.values[start:stop]

    def release(self, before_frame: int) -> None:
        """Nothing to free: the caller holds the features."""


class StreamedFeatures:
    """A :class:`FeatureStream` read through the checkpoint's normalisation (what ClipStream reads)."""

    def __init__(self, pipe: GesturePipeline, stream: FeatureStream):
        self.pipe, self.stream = pipe, stream

    @property
    def frames(self) -> int:
        return self.stream.frames

    @property
    def total_frames(self) -> int | None:
        return self.stream.total_frames

    def push(self, samples: np.ndarray) -> None:
        self.stream.push(samples)

    def end(self, total_frames: int | None = None) -> None:
        self.stream.end(total_frames)

    def reaches(self, frame: int) -> bool:
        """Whether the audio received reaches the sample of frame ``frame``."""
        return round(frame / self.pipe.fps * SAMPLE_RATE) <= self.stream.received

    def audio(self, start: int, stop: int) -> np.ndarray:
        return self.pipe.normalized(self.stream.rows(start, stop))

    def audio_if_ended(self, start: int, cut: int) -> np.ndarray:
        return self.pipe.normalized(self.stream.rows_if_ended(start, cut))

    def release(self, before_frame: int) -> None:
        self.stream.release(before_frame)


def _matching(features: FeatureStream | FinishedFeatures, samples: np.ndarray,
              frames: int) -> FeatureStream | FinishedFeatures:
    """``features`` if they were computed from as many samples as ``samples`` has, for ``frames``
    rows; else an error (features of another file)."""
    if features.received != len(samples) or features.total_frames != frames:
        raise OhgestureError(f"the features given are of {features.received} samples and "
                             f"{features.total_frames} frames; the audio has {len(samples)} and {frames}")
    return features


@functools.cache
def _cpu_has_amx() -> bool:
    """Whether this CPU has AMX tiles, which bfloat16 matrix products run on (torch's own probe)."""
    probe = getattr(torch.cpu, "_is_amx_tile_supported", None)
    return bool(probe is not None and probe())


def _check_schedule(schedule: str, clips_per_batch: int) -> None:
    if schedule not in SCHEDULES:
        raise OhgestureError(f"unknown schedule {schedule!r}; expected one of {', '.join(SCHEDULES)}")
    if clips_per_batch < 1:
        raise OhgestureError(f"clips_per_batch must be at least 1, not {clips_per_batch}")


def _rows_of(text: np.ndarray | None):
    """The text rows of frames ``[start, stop)`` of a precomputed (T, Dt) array, or None."""
    return lambda start, stop: None if text is None else text[start:stop]


@dataclass(frozen=True)
class Recent:
    """The generated features (T', J, C) of the frames from ``start`` on, the newest clip's where clips
    overlap: where the next clip's seed (the frames before it) and inpainted overlap come from."""

    features: np.ndarray | None
    start: int

    def extended(self, clip: np.ndarray, start: int, keep: int) -> Recent:
        """With ``clip`` (N, J, C) generated from frame ``start`` on; only the last ``keep`` frames."""
        if self.features is None:
            joined, first = clip, start
        else:
            joined, first = np.concatenate([self.features[: start - self.start], clip]), self.start
        drop = max(len(joined) - keep, 0)
        return Recent(joined[drop:], first + drop)

    def before(self, start: int, count: int) -> np.ndarray:
        """The (up to) ``count`` frames before frame ``start``."""
        end = start - self.start
        return self.features[max(end - count, 0) : end]

    def after(self, start: int) -> np.ndarray:
        """The frames from ``start`` on that are generated already: a clip's overlap with the ones before."""
        return self.features[start - self.start :]


def _inpainted(job: ClipJob, overlap_values: np.ndarray | None) -> np.ndarray | None:
    """The frames to inpaint at the clip's start: in look-ahead streaming the ``shared`` frames
    handed out already (both families), else the family's own overlap (EMoG's), or None."""
    return job.recent.after(job.start)[: job.shared] if job.shared else overlap_values


def _stack_known(known: Sequence[tuple[np.ndarray, np.ndarray] | None], device) -> Known | None:
    """One Known (B, N, J, C) for a batch of clips, nothing fixed in the clips without; None if none has."""
    present = [item for item in known if item is not None]
    if not present:
        return None
    empty = np.zeros_like(present[0][0])
    values = np.stack([empty if item is None else item[0] for item in known])
    mask = np.stack([empty if item is None else item[1] for item in known])
    return Known(torch.from_numpy(values).to(device), torch.from_numpy(mask).to(device))


def x0_threshold(prediction: str, bound: float | None) -> DynamicThreshold | None:
    """Dynamic thresholding for the x0 estimates of eps and v models (their noisiest steps multiply the
    network's errors by up to ~157), to the training motion's own 99.5th percentile of |x0| (recorded at
    training; 3, a standard normal's 99.7 %, for checkpoints from before). x0 models are left as they are."""
    if prediction == "x0":
        return None
    return DynamicThreshold(0.995, 3.0 if bound is None else bound)


def clip_starts(frames: int, clip: int, overlap: int) -> list[int]:
    """First frames of the clips covering ``frames``: each clip starts ``clip - overlap`` after the last,
    but the last one ends with the audio (overlapping the one before by more), so every clip is full."""
    step = clip - overlap
    if step < 1:
        raise OhgestureError(f"clips of {clip} frames cannot overlap by {overlap}")
    starts = [0]
    while starts[-1] + clip < frames:
        starts.append(starts[-1] + step)
    if len(starts) > 1:
        starts[-1] = frames - clip
    return starts


def crossfade(tail: Motion, clip: Motion) -> Motion:
    """``clip`` whose first ``tail.num_frames`` frames are blended from ``tail`` (weight 1 -> 0)."""
    count = min(tail.num_frames, clip.num_frames)
    if count == 0:
        return clip
    weight = (np.arange(count) + 1) / (count + 1)  # (O,) towards the new clip
    rotations = clip.rotations.copy()
    rotations[:count] = quat_slerp(tail.rotations[:count], clip.rotations[:count], weight[:, None])
    roots = clip.root_positions.copy()
    roots[:count] = (1 - weight[:, None]) * tail.root_positions[:count] + weight[:, None] * roots[:count]
    return Motion(clip.skeleton, rotations, roots, clip.fps)


def concatenate(chunks: Sequence[Motion]) -> Motion:
    first = chunks[0]
    return Motion(
        first.skeleton,
        np.concatenate([c.rotations for c in chunks]),
        np.concatenate([c.root_positions for c in chunks]),
        first.fps,
    )


def _build(record: dict):
    """The untrained model the checkpoint's weights belong to."""
    from ohgesture.config import from_dict
    from ohgesture.training_config import ModelSection

    family = record["train_config"]["model"][record["model"]]
    section = from_dict(ModelSection, {"name": record["model"], record["model"]: family})
    return build_model(record["model"], section.family, **record["dims"])


def _warn_ineffective(emotion, guidance: float, reference, edit_joints, *, reads_emotion: bool) -> None:
    """One warning per option given that changes nothing, so a user does not believe it did."""
    if reference is not None and edit_joints is None:
        warnings.warn("a reference motion is only used with edit_joints: it has no effect", stacklevel=4)
    if emotion is None and guidance != 1.0 and not reads_emotion:
        warnings.warn("guidance without an emotion only strengthens the seed, not an emotion", stacklevel=4)


def _motion(source) -> Motion:
    return source if isinstance(source, Motion) else read_bvh(Path(source))


def _fit_frames(values: np.ndarray, frames: int, pad_front: bool = False) -> np.ndarray:
    """``values`` cut or padded (repeating the edge frame) to ``frames`` frames."""
    if len(values) >= frames:
        return values[-frames:] if pad_front else values[:frames]
    pad = np.repeat(values[:1] if pad_front else values[-1:], frames - len(values), axis=0)
    return np.concatenate([pad, values] if pad_front else [values, pad])


def _fit_motion(motion: Motion, frames: int) -> Motion:
    if motion.num_frames >= frames:
        return motion.slice(0, frames)
    extra = frames - motion.num_frames
    return Motion(
        motion.skeleton,
        np.concatenate([motion.rotations, np.repeat(motion.rotations[-1:], extra, 0)]),
        np.concatenate([motion.root_positions, np.repeat(motion.root_positions[-1:], extra, 0)]),
        motion.fps,
    )
