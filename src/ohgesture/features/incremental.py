"""Speech features computed as the audio arrives, on fixed windows, so cost and memory stay flat.

Each feature is computed on a fixed grid of windows that starts at the first sample and does not
depend on how the audio is cut into pieces or on how long it turns out to be: the same samples give
the same rows, bit for bit, whether they arrive all at once or one at a time. The pipeline computes
its offline features with these same streams (all audio pushed, then ended), so a live stream and a
call on the whole file condition the model on identical features.

- :class:`AcousticStream`: the acoustic features of windows of 2 s, each analysed with 2 s of audio
  before it and 0.5 s after, the windows :func:`~ohgesture.features.audio.acoustic_features` uses
  (so training caches hold the rows a stream computes); a window is final half a second after it.
- :class:`SpeechStream`: a speech encoder's outputs over windows of ``window_s`` seconds (10) every
  ``window_s - overlap_s`` (8), linearly cross-faded over each overlap (the grid of
  :meth:`~ohgesture.features.speech_encoder.SpeechEncoder.encode`), then interpolated to the motion
  frames. Training caches are made with the same windows (:func:`speech_features`): the encoder's
  outputs carry its absolute positions, so other windows would give other features (cosine 0.67 on
  average between 10 s and 30 s windows, on BEAT speech).

Rows become final when no later audio can change them; :meth:`FeatureStream.provisional` gives the
rows past them as if the audio ended at a given sample (the look-ahead streaming mode uses it).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

from ohgesture.errors import OhgestureError
from ohgesture.features.audio import (
    SAMPLE_RATE,
    WINDOW_SECONDS,
    AcousticSettings,
    Stretch,
    motion_frame_count,
    stretch_rows,
    window_stretch,
)
from ohgesture.features.speech_encoder import SpeechEncoder, crossfade_weights


class SampleBuffer:
    """The received samples from some absolute index on; older ones are dropped when no longer needed."""

    def __init__(self) -> None:
        self._data = np.zeros(SAMPLE_RATE, np.float32)
        self._used = 0
        self.offset = 0  # absolute index of self._data[0]

    @property
    def received(self) -> int:
        return self.offset + self._used

    def append(self, samples: np.ndarray) -> None:
        if self._used + len(samples) > len(self._data):  # grow geometrically: pushes may be tiny
            grown = np.zeros(max(2 * len(self._data), self._used + len(samples)), np.float32)
            grown[: self._used] = self._data[: self._used]
            self._data = grown
        self._data[self._used : self._used + len(samples)] = samples
        self._used += len(samples)

    def slice(self, start: int, stop: int) -> np.ndarray:
        """Samples ``[start, stop)`` in absolute indices (a copy)."""
        if start < self.offset:
            raise OhgestureError(f"samples before {self.offset} were already released (asked {start})")
        return self._data[start - self.offset : min(stop, self.received) - self.offset].copy()

    def release(self, before: int) -> None:
        """Forget the samples before absolute index ``before``."""
        drop = min(max(before - self.offset, 0), self._used)
        if drop:
            self._data[: self._used - drop] = self._data[drop : self._used]
            self._used -= drop
            self.offset += drop


class RowStore:
    """Final feature rows ``[offset, offset + len)`` at the motion frame rate."""

    def __init__(self, dim: int) -> None:
        self._rows = np.zeros((0, dim), np.float32)
        self.offset = 0

    @property
    def frames(self) -> int:
        return self.offset + len(self._rows)

    def add(self, rows: np.ndarray) -> None:
        self._rows = np.concatenate([self._rows, rows.astype(np.float32)])

    def get(self, start: int, stop: int) -> np.ndarray:
        if start < self.offset or stop > self.frames:
            held = f"{self.offset}..{self.frames}"
            raise OhgestureError(f"feature rows {start}..{stop} are not held (held {held})")
        return self._rows[start - self.offset : stop - self.offset]

    def release(self, before: int) -> None:
        drop = min(max(before - self.offset, 0), len(self._rows))
        self._rows = self._rows[drop:]
        self.offset += drop


class WindowedStream(ABC):
    """One feature, computed window by window as samples arrive; rows are final once computed."""

    dim: int

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.samples = SampleBuffer()
        self.store: RowStore = RowStore(self.dim)
        self.total_frames: int | None = None  # set by end()

    @property
    def frames(self) -> int:
        """Rows final so far."""
        return self.store.frames

    def push(self, samples: np.ndarray) -> None:
        self.samples.append(samples)
        self.store.add(self._advance(self.samples.received, None))

    def end(self, total_frames: int) -> None:
        """No more audio: compute the rest, ``total_frames`` rows in all."""
        self.total_frames = total_frames
        self.store.add(self._advance(self.samples.received, total_frames))

    def provisional(self, start: int, cut: int, total_frames: int) -> np.ndarray:
        """Rows ``[start, total_frames)`` as if the audio ended at sample ``cut`` (nothing is kept):
        the rows a stream of only those samples would end with, whatever came after them."""
        return self._rows_if_ended(start, cut, total_frames)

    @abstractmethod
    def _advance(self, received: int, total_frames: int | None) -> np.ndarray:
        """Compute the windows that are now final; return their new rows (R, D)."""

    @abstractmethod
    def _rows_if_ended(self, start: int, cut: int, total_frames: int) -> np.ndarray:
        """Rows ``[start, total_frames)`` if the audio ended at ``cut`` (no state changes)."""

    @abstractmethod
    def release(self, before_frame: int) -> None:
        """Rows before ``before_frame`` will not be asked for again: drop them and their samples."""


class AcousticStream(WindowedStream):
    """The acoustic features on the windows of :func:`~ohgesture.features.audio.window_stretch`, the
    same rows :func:`~ohgesture.features.audio.acoustic_features` gives the whole audio."""

    def __init__(self, settings: AcousticSettings, fps: float) -> None:
        self.settings = settings
        self.dim = settings.dim
        self.window = round(WINDOW_SECONDS * fps)
        super().__init__(fps)

    def _stretch(self, first: int, num_frames: int, num_samples: int) -> Stretch:
        return window_stretch(first, num_frames, num_samples, self.fps, self.settings.sample_rate)

    def _rows(self, first: int, num_frames: int, num_samples: int) -> np.ndarray:
        stretch = self._stretch(first, num_frames, num_samples)
        samples = self.samples.slice(stretch.sample_start, stretch.sample_stop)
        return stretch_rows(samples, stretch, self.fps, self.settings)

    def _advance(self, received: int, total_frames: int | None) -> np.ndarray:
        if total_frames is not None:
            return self._rows_if_ended(self.store.frames, received, total_frames)
        rows = [np.zeros((0, self.dim), np.float32)]
        first = self.store.frames
        heard = motion_frame_count(received, self.fps, self.settings.sample_rate)
        # final once its stretch ends inside the audio heard: neither later samples nor the audio's
        # length can change it then
        while (stretch := self._stretch(first, heard + 1, received + 1)).end < heard + 1 and (
            stretch.sample_stop < received + 1
        ):
            rows.append(self._rows(first, heard, received))
            first = stretch.last
        return np.concatenate(rows)

    def _rows_if_ended(self, start: int, cut: int, total_frames: int) -> np.ndarray:
        rows = [np.zeros((0, self.dim), np.float32)]
        first = start - start % self.window  # the grid's window holding ``start``
        while first < total_frames:
            rows.append(self._rows(first, total_frames, cut))
            first += len(rows[-1])
        return np.concatenate(rows)[start % self.window :]

    def release(self, before_frame: int) -> None:
        self.store.release(min(before_frame, self.store.frames))
        # keep the samples of the window holding the first row still held: provisional() redoes it
        first = self.store.offset - self.store.offset % self.window
        self.samples.release(self._stretch(first, first + 1, self.samples.received).sample_start)


class SpeechStream(WindowedStream):
    """A speech encoder over windows of ``window_s`` every ``window_s - overlap_s``, cross-faded.

    Window ``j`` covers encoder frames ``[j * step, j * step + window)`` (cut at the audio's end) and
    is weighted by :func:`crossfade_weights` of a full window, so two neighbours sum to 1 over their
    overlap; a frame's value is the weighted mean of the windows covering it. Motion row ``k`` is the
    linear interpolation of the encoder frames at ``k / fps`` (as ``interpolate_frames``).
    """

    def __init__(self, encoder: SpeechEncoder, fps: float) -> None:
        self.encoder = encoder
        window_s, overlap_s = encoder.window_s, encoder.overlap_s
        self.dim = encoder.dim
        self.hop = encoder.hop_samples
        self.window = round(window_s * encoder.rate_hz)
        self.overlap = round(overlap_s * encoder.rate_hz)
        self.step = self.window - self.overlap
        if not 0 < self.overlap <= self.step:
            raise OhgestureError(f"speech windows of {window_s} s cannot overlap by {overlap_s} s")
        self.ratio = encoder.rate_hz / fps  # encoder frames per motion frame
        self.outputs: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # window -> (frames, weights)
        self.next_window = 0
        super().__init__(fps)

    def _encoder_frames(self, samples: int) -> int:
        return max(1, round(samples / self.hop))

    def _encode(self, index: int, received: int, encoded_frames: int) -> tuple[np.ndarray, np.ndarray]:
        start = index * self.step
        length = min(self.window, encoded_frames - start)
        clip = self.samples.slice(start * self.hop, min((start + length) * self.hop, received))
        frames = self.encoder.encode(clip)  # (n, D), one window of the encoder
        frames = frames[:length] if len(frames) >= length else np.concatenate(
            [frames, np.repeat(frames[-1:], length - len(frames), axis=0)])
        weights = crossfade_weights(self.window, self.overlap, first=index == 0, last=False)[:length]
        return frames.astype(np.float64), weights

    def _encoded(self, outputs: dict[int, tuple[np.ndarray, np.ndarray]], start: int, stop: int
                 ) -> np.ndarray:
        """Encoder frames ``[start, stop)``: the weighted mean of the windows covering each."""
        total = np.zeros((stop - start, self.dim))
        weight = np.zeros((stop - start, 1))
        for index, (frames, weights) in outputs.items():
            first = index * self.step
            lo, hi = max(start, first), min(stop, first + len(frames))
            if lo < hi:
                part = weights[lo - first : hi - first, None]  # (n, 1)
                total[lo - start : hi - start] += part * frames[lo - first : hi - first]
                weight[lo - start : hi - start] += part
        return total / weight

    def _rows(self, outputs, first_row: int, stop_row: int, encoded_frames: int) -> np.ndarray:
        """Motion rows ``[first_row, stop_row)`` interpolated from the encoder frames."""
        position = np.clip(np.arange(first_row, stop_row) * self.ratio, 0, encoded_frames - 1)  # (R,)
        lower = np.floor(position).astype(int)
        upper = np.minimum(lower + 1, encoded_frames - 1)
        if not len(position):
            return np.zeros((0, self.dim), np.float32)
        base = int(lower[0])
        values = self._encoded(outputs, base, int(upper[-1]) + 1)
        weight = (position - lower)[:, None]
        return ((1 - weight) * values[lower - base] + weight * values[upper - base]).astype(np.float32)

    def _final_row_stop(self, final_encoded: int, received: int) -> int:
        """Rows whose two encoder frames are both final: ``floor(k * ratio) + 1 < final_encoded``."""
        limit = motion_frame_count(received, self.fps)
        row = self.store.frames
        while row < limit and int(np.floor(row * self.ratio)) + 1 < final_encoded:
            row += 1
        return row

    def _advance(self, received: int, total_frames: int | None) -> np.ndarray:
        if total_frames is not None:
            encoded_frames = self._encoder_frames(received)
            while self.next_window * self.step < encoded_frames:
                self.outputs[self.next_window] = self._encode(self.next_window, received, encoded_frames)
                self.next_window += 1
            return self._rows(self.outputs, self.store.frames, total_frames, encoded_frames)
        available = round(received / self.hop)
        while (self.next_window * self.step + self.window <= available
               and (self.next_window * self.step + self.window) * self.hop <= received):
            # the encoder's frame count only matters for the last window, which this is not
            self.outputs[self.next_window] = self._encode(self.next_window, received, available)
            self.next_window += 1
        final_encoded = self.next_window * self.step
        stop = self._final_row_stop(final_encoded, received)
        return self._rows(self.outputs, self.store.frames, stop, max(final_encoded, 1))

    def _first_window(self, row: int) -> int:
        """The first window holding an encoder frame that motion row ``row`` is interpolated from."""
        needed = int(np.floor(row * self.ratio))
        return max(0, (needed - self.window) // self.step + 1)

    def _rows_if_ended(self, start: int, cut: int, total_frames: int) -> np.ndarray:
        encoded_frames = self._encoder_frames(cut)
        # a window the cut does not reach is the same either way; the others are encoded again
        outputs = {index: output for index, output in self.outputs.items()
                   if index * self.step + self.window <= round(cut / self.hop)
                   and (index * self.step + self.window) * self.hop <= cut}
        index = self._first_window(start)
        while index * self.step < encoded_frames:
            if index not in outputs:
                outputs[index] = self._encode(index, cut, encoded_frames)
            index += 1
        return self._rows(outputs, start, total_frames, encoded_frames)

    def release(self, before_frame: int) -> None:
        self.store.release(min(before_frame, self.store.frames))
        first = self._first_window(self.store.offset)  # the windows provisional() may redo
        for index in [i for i in self.outputs if i < first]:
            del self.outputs[index]
        self.samples.release(min(first, self.next_window) * self.step * self.hop)


class FeatureStream:
    """Several feature streams side by side; rows are final when every stream has them."""

    def __init__(self, streams: dict[str, WindowedStream], fps: float) -> None:
        self.streams = streams
        self.fps = fps
        self.total_frames: int | None = None

    @property
    def received(self) -> int:
        """Samples pushed so far."""
        return next(iter(self.streams.values())).samples.received

    @property
    def frames(self) -> int:
        """Rows final in every stream."""
        return min(stream.frames for stream in self.streams.values())

    def push(self, samples: np.ndarray) -> None:
        for stream in self.streams.values():
            stream.push(samples)

    def end(self, total_frames: int | None = None) -> None:
        """No more audio; ``total_frames`` defaults to ``round(duration * fps)``."""
        if self.total_frames is not None:
            raise OhgestureError("the feature stream has already ended")
        if total_frames is None:
            total_frames = motion_frame_count(self.received, self.fps)
        self.total_frames = total_frames
        for stream in self.streams.values():
            stream.end(self.total_frames)

    def rows(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Final rows ``[start, stop)`` of each feature."""
        return {name: stream.store.get(start, stop) for name, stream in self.streams.items()}

    def rows_if_ended(self, start: int, cut_frame: int) -> dict[str, np.ndarray]:
        """Rows ``[start, cut_frame)`` of each feature as if the audio ended at that frame's sample."""
        cut = round(cut_frame / self.fps * SAMPLE_RATE)
        return {name: stream.provisional(start, cut, cut_frame) for name, stream in self.streams.items()}

    def release(self, before_frame: int) -> None:
        for stream in self.streams.values():
            stream.release(before_frame)


class FinishedFeatures:
    """The rows of a :class:`FeatureStream` that was given a whole file and ended, held as arrays:
    what :mod:`ohgesture.features.prefetch` brings back from the process that computed them. Read like
    that stream (``frames``, ``total_frames``, ``received``, ``rows``, ``release``)."""

    def __init__(self, rows: dict[str, np.ndarray], received: int) -> None:
        self._rows = rows
        self.received = received
        self.frames = self.total_frames = len(next(iter(rows.values())))

    @classmethod
    def of(cls, stream: FeatureStream) -> FinishedFeatures:
        if stream.total_frames is None:
            raise OhgestureError("the feature stream has not ended")
        return cls(stream.rows(0, stream.total_frames), stream.received)

    def rows(self, start: int, stop: int) -> dict[str, np.ndarray]:
        return {name: rows[start:stop] for name, rows in self._rows.items()}

    def release(self, before_frame: int) -> None:
        """Nothing to free early: the arrays are a few MB for a minute."""


def checkpoint_feature_stream(
    record: dict[str, Any], speech_encoder: Callable[[], SpeechEncoder]
) -> FeatureStream:
    """The streams of the features a checkpoint's model was trained on (its ``config.json`` record:
    ``audio_features``, ``acoustic_settings``, ``fps``); ``speech_encoder()`` gives its encoder."""
    fps = float(record["fps"])
    streams: dict[str, WindowedStream] = {}
    for name in record["audio_features"]:
        if name == "acoustic":
            streams[name] = AcousticStream(AcousticSettings(**(record.get("acoustic_settings") or {})), fps)
        else:
            streams[name] = SpeechStream(speech_encoder(), fps)
    return FeatureStream(streams, fps)


def speech_features(encoder: SpeechEncoder, audio: np.ndarray, fps: float, num_frames: int) -> np.ndarray:
    """``(num_frames, dim)``: the rows a :class:`SpeechStream` gives the whole ``audio`` (training
    caches use it, so a model is trained on the windows it is streamed)."""
    stream = SpeechStream(encoder, fps)
    stream.push(np.ascontiguousarray(audio, np.float32))
    stream.end(num_frames)
    return stream.store.get(0, num_frames)
