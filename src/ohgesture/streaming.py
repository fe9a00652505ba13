"""Live gestures: push speech as it is spoken, get back motion frames as soon as they are final.

:class:`GestureStream` feeds the audio to the incremental features of
:mod:`ohgesture.features.incremental` and runs the pipeline's own clip schedule
(:class:`ohgesture.pipeline.ClipStream`) on them, so there is one implementation of generation:

- ``exact``: the offline schedule. With the same seed the streamed frames equal
  ``GesturePipeline.__call__`` on the whole audio, bit for bit. A clip is sampled when the features of
  all its frames are final, so the lag is about one clip (plus the features' half-second of right
  context).
- ``lookahead``: a clip every ``max(L, overlap)`` frames, sampled as soon as the audio reaches ``L``
  frames past what it emits; the model sees the audio up to there and the rest hidden, and the
  clip's first ``overlap`` frames are inpainted to the frames already handed out. Only for
  checkpoints trained with ``data.audio_lookahead`` (they learnt to gesture with the future hidden).
  The lag is about ``L`` plus the hop plus the time to sample a clip.

Audio at other rates is resampled with soxr's streaming resampler, so how the audio is cut into
pieces does not change the result.
"""

from __future__ import annotations

import numpy as np
import soxr

from ohgesture.errors import OhgestureError
from ohgesture.features.audio import SAMPLE_RATE
from ohgesture.generation_options import DEFAULT_SAMPLER, DEFAULT_SPACING, DEFAULT_STEPS
from ohgesture.motion import Motion
from ohgesture.pipeline import ClipStream, GesturePipeline, StreamedFeatures

DEFAULT_LOOKAHEAD_S = 0.5
MIN_SAMPLE_RATE, MAX_SAMPLE_RATE = 4000, 384000


def stream_modes(pipe: GesturePipeline) -> list[str]:
    """The streaming modes a checkpoint supports: "exact" always; "lookahead" when it was trained
    with ``data.audio_lookahead`` (the audio after a random point of each window hidden)."""
    return ["exact", "lookahead"] if pipe.audio_lookahead > 0 else ["exact"]


class GestureStream:
    """A live generation: :meth:`push` audio as it comes, :meth:`end` when it stops.

    Each call returns the chunks of motion (on the checkpoint's full skeleton, as the pipeline
    returns) that became final; every chunk continues where the last stopped, and after :meth:`end`
    :attr:`frames` is ``round(duration * fps)``. The controls are those of
    :meth:`GesturePipeline.request`; ``lookahead`` (seconds, default 0.5) is for ``mode="lookahead"``.
    """

    def __init__(self, pipe: GesturePipeline, sample_rate: int = SAMPLE_RATE, mode: str = "exact",
                 lookahead: float | None = None, *, emotion: str | None = None,
                 emotion_to: str | None = None, mix: float | None = None, guidance: float = 1.0,
                 steps: int = DEFAULT_STEPS, spacing: str = DEFAULT_SPACING, sampler: str = DEFAULT_SAMPLER,
                 seed: int = 0, speaker=None):
        self.pipe = pipe
        self.sample_rate = _checked_rate(sample_rate)
        self.mode = mode
        modes = stream_modes(pipe)
        if mode not in modes:
            raise OhgestureError(f"stream mode {mode!r} is not available for this checkpoint; "
                                 f"it supports {', '.join(modes)}")
        self.lookahead_frames = self._lookahead_frames(mode, lookahead)
        request = pipe.request(None, emotion=emotion, speaker=speaker, emotion_to=emotion_to, mix=mix,
                               guidance=guidance, steps=steps, spacing=spacing, sampler=sampler,
                               seed=seed)
        self._silence = pipe.text_features([], 1)  # (1, Dt) or None: no transcript arrives live
        self._clips = ClipStream(pipe, request, self._text, lookahead=self.lookahead_frames)
        self._features = StreamedFeatures(pipe, pipe.feature_stream())
        self._resampler = None
        if self.sample_rate != SAMPLE_RATE:
            self._resampler = soxr.ResampleStream(
                self.sample_rate, SAMPLE_RATE, 1, dtype="float32", quality="HQ"
            )
        self.samples = 0  # received, at the caller's rate
        self.frames = 0  # emitted
        self.ended = False

    @property
    def fps(self) -> float:
        return self.pipe.fps

    def _lookahead_frames(self, mode: str, lookahead: float | None) -> int | None:
        if mode == "exact":
            if lookahead is not None:
                raise OhgestureError(
                    "lookahead is for mode='lookahead'; the exact mode waits for whole clips"
                )
            return None
        seconds = DEFAULT_LOOKAHEAD_S if lookahead is None else float(lookahead)
        frames = round(seconds * self.pipe.fps)
        clip, overlap = self.pipe.clip_frames, self.pipe.overlap
        # a clip holds the overlap it inpaints, the hop = max(L, overlap) it emits and the L after
        longest = (clip - overlap) // 2
        if longest < overlap:  # a short clip: the hop stays the overlap
            longest = clip - 2 * overlap
        if not 0 <= frames <= longest:
            raise OhgestureError(f"lookahead must be between 0 and {longest / self.pipe.fps:.2f} s "
                                 f"for clips of {clip} frames, got {seconds} s")
        return frames

    def _text(self, start: int, stop: int) -> np.ndarray | None:
        return None if self._silence is None else np.repeat(self._silence, stop - start, axis=0)

    def push(self, pcm) -> list[Motion]:
        """Add mono PCM (1-D float32 in [-1, 1] or int16, at :attr:`sample_rate`); the chunks now final."""
        if self.ended:
            raise OhgestureError("the stream has ended; start a new one")
        samples = _as_float(pcm)
        self.samples += len(samples)
        if self._resampler is not None:
            samples = self._resampler.resample_chunk(samples)
        return self._advance(samples)

    def end(self) -> list[Motion]:
        """No more audio: flush the remaining frames."""
        if self.ended:
            raise OhgestureError("the stream has already ended")
        self.ended = True
        frames = round(self.samples / self.sample_rate * self.pipe.fps)
        if frames < 1:
            raise OhgestureError("the stream ended before one motion frame of audio arrived")
        tail = np.zeros(0, np.float32)
        if self._resampler is not None:
            tail = self._resampler.resample_chunk(tail, last=True)
        chunks = self._advance(tail)
        self._features.end(frames)
        return chunks + self._collect()

    def _advance(self, samples: np.ndarray) -> list[Motion]:
        if len(samples):
            self._features.push(np.ascontiguousarray(samples, np.float32))
        return self._collect()

    def _collect(self) -> list[Motion]:
        chunks = list(self._clips.run(self._features))
        self.frames += sum(chunk.num_frames for chunk in chunks)
        return chunks


def _checked_rate(sample_rate) -> int:
    if isinstance(sample_rate, bool) or not isinstance(sample_rate, int | np.integer):
        raise OhgestureError(f"sample_rate must be a whole number of Hz, got {sample_rate!r}")
    if not MIN_SAMPLE_RATE <= sample_rate <= MAX_SAMPLE_RATE:
        allowed = f"{MIN_SAMPLE_RATE}..{MAX_SAMPLE_RATE} Hz"
        raise OhgestureError(f"sample_rate {sample_rate} Hz is outside {allowed}")
    return int(sample_rate)


def _as_float(pcm) -> np.ndarray:
    """(N,) float32 samples of a 1-D float array in [-1, 1] or int16 PCM (scaled by 1/32768)."""
    if not isinstance(pcm, np.ndarray):
        raise OhgestureError(f"pcm must be a numpy array, got {type(pcm).__name__}")
    if pcm.ndim != 1:
        raise OhgestureError(f"pcm must be mono, a 1-D array; got shape {pcm.shape}")
    if pcm.dtype == np.int16:
        return pcm.astype(np.float32) / 32768.0
    if pcm.dtype.kind != "f":
        raise OhgestureError(f"pcm must be float32 in [-1, 1] or int16, got {pcm.dtype}")
    samples = pcm.astype(np.float32)
    if not np.isfinite(samples).all():
        raise OhgestureError("pcm holds NaN or infinite samples")
    return samples
