"""Speech features computed as the audio arrives, on fixed windows, so cost and memory stay flat.

Each feature is computed on a fixed grid of windows that starts at the first sample and does not
depend on how the audio is cut into pieces or on how long it turns out to be: the same samples give
the same rows, bit for bit, whether they arrive all at once or one at a time. The pipeline computes
its offline features with these same streams (all audio pushed, then ended), so a live stream and a
call on the whole file condition the model on identical features.

- :class:`AcousticStream`: the acoustic features (:func:`ohgesture.features.audio.acoustic_stretch`)
  of windows of ``window_s`` seconds, each analysed with ``left_s`` seconds of audio before it and
  ``right_s`` after (what :func:`~ohgesture.features.audio.acoustic_features` does with one-minute
  windows, here short, so a window is final a fraction of a second after its audio).
- :class:`SpeechStream`: a speech encoder's outputs over windows of ``window_s`` seconds every
  ``window_s - overlap_s``, linearly cross-faded over each overlap (as
  :meth:`~ohgesture.features.speech_encoder.SpeechEncoder.encode` does with 30 s windows), then
  interpolated to the motion frames.

Rows become final when no later audio can change them; :meth:`FeatureStream.provisional` gives the
rows past them as if the audio ended at a given sample (the look-ahead streaming mode uses it).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ohgesture.errors import OhgestureError
from ohgesture.features.audio import SAMPLE_RATE, AcousticSettings, acoustic_stretch, motion_frame_count
from ohgesture.features.speech_encoder import SpeechEncoder, crossfade_weights

ACOUSTIC_WINDOW_S = 2.0
ACOUSTIC_LEFT_S = 2.0  # the pitch's voicing gate compares a frame with the loudest of the stretch
ACOUSTIC_RIGHT_S = 0.5  # more than the STFT, YIN and onset frames reach (64 ms) and the deltas
SPEECH_WINDOW_S = 10.0
SPEECH_OVERLAP_S = 2.0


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

    def provisional(self, cut: int, total_frames: int) -> np.ndarray:
        """Rows ``[frames, total_frames)`` as if the audio ended at sample ``cut`` (nothing is kept)."""
        return self._rows_if_ended(cut, total_frames)

    @abstractmethod
    def _advance(self, received: int, total_frames: int | None) -> np.ndarray:
        """Compute the windows that are now final; return their new rows (R, D)."""

    @abstractmethod
    def _rows_if_ended(self, cut: int, total_frames: int) -> np.ndarray:
        """The rows after the final ones if the audio ended at ``cut`` (no state changes)."""

    @abstractmethod
    def release(self, before_frame: int) -> None:
        """Rows before ``before_frame`` will not be asked for again: drop them and their samples."""


class AcousticStream(WindowedStream):
    """:func:`acoustic_stretch` over windows of ``window_s`` with ``left_s`` / ``right_s`` of context."""

    def __init__(self, settings: AcousticSettings, fps: float, window_s: float = ACOUSTIC_WINDOW_S,
                 left_s: float = ACOUSTIC_LEFT_S, right_s: float = ACOUSTIC_RIGHT_S) -> None:
        self.settings = settings
        self.dim = settings.dim
        self.window = max(1, round(window_s * fps))
        self.left, self.right = round(left_s * fps), round(right_s * fps)
        super().__init__(fps)

    def _sample(self, frame: int) -> int:
        """The sample that frame ``frame`` is centred on."""
        return round(frame / self.fps * self.settings.sample_rate)

    def _window(self, first: int, received: int, total_frames: int) -> np.ndarray:
        """Rows ``[first, first + window)`` (cut at the end), from the stretch with its context."""
        last = min(first + self.window, total_frames)
        begin, end = max(first - self.left, 0), min(last + self.right, total_frames)
        samples = self.samples.slice(self._sample(begin), min(self._sample(end), received))
        return acoustic_stretch(samples, self.fps, end - begin, self.settings)[first - begin : last - begin]

    def _ready(self, first: int, received: int) -> bool:
        """Whether a window starting at ``first`` is final before the audio ends: its stretch ends
        inside the audio received, so neither the audio's length nor later samples change it."""
        end = first + self.window + self.right
        return end <= motion_frame_count(received, self.fps, self.settings.sample_rate) and (
            self._sample(end) <= received
        )

    def _advance(self, received: int, total_frames: int | None) -> np.ndarray:
        rows = [np.zeros((0, self.dim), np.float32)]
        first = self.store.frames
        while (total_frames is None and self._ready(first, received)) or (
            total_frames is not None and first < total_frames
        ):
            rows.append(self._window(first, received, total_frames or first + self.window + self.right))
            first += len(rows[-1])
        return np.concatenate(rows)

    def _rows_if_ended(self, cut: int, total_frames: int) -> np.ndarray:
        rows = [np.zeros((0, self.dim), np.float32)]
        first = self.store.frames
        while first < total_frames:
            rows.append(self._window(first, cut, total_frames))
            first += len(rows[-1])
        return np.concatenate(rows)

    def release(self, before_frame: int) -> None:
        self.store.release(min(before_frame, self.store.frames))
        self.samples.release(self._sample(max(self.store.frames - self.left, 0)))


class SpeechStream(WindowedStream):
    """A speech encoder over windows of ``window_s`` every ``window_s - overlap_s``, cross-faded.

    Window ``j`` covers encoder frames ``[j * step, j * step + window)`` (cut at the audio's end) and
    is weighted by :func:`crossfade_weights` of a full window, so two neighbours sum to 1 over their
    overlap; a frame's value is the weighted mean of the windows covering it. Motion row ``k`` is the
    linear interpolation of the encoder frames at ``k / fps`` (as ``interpolate_frames``).
    """

    def __init__(self, encoder: SpeechEncoder, fps: float, window_s: float = SPEECH_WINDOW_S,
                 overlap_s: float = SPEECH_OVERLAP_S) -> None:
        self.encoder = encoder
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

    def _rows_if_ended(self, cut: int, total_frames: int) -> np.ndarray:
        encoded_frames = self._encoder_frames(cut)
        outputs = dict(self.outputs)
        index = self.next_window
        while index * self.step < encoded_frames:
            outputs[index] = self._encode(index, cut, encoded_frames)
            index += 1
        return self._rows(outputs, self.store.frames, total_frames, encoded_frames)

    def release(self, before_frame: int) -> None:
        self.store.release(min(before_frame, self.store.frames))
        needed = int(np.floor(self.store.frames * self.ratio))  # the first encoder frame still needed
        for index in [i for i in self.outputs if i * self.step + self.window <= needed]:
            del self.outputs[index]
        self.samples.release(self.next_window * self.step * self.hop)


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
        rows = {}
        for name, stream in self.streams.items():
            held = stream.store.get(start, min(stream.frames, cut_frame)) if start < stream.frames else None
            extra = stream.provisional(cut, cut_frame) if stream.frames < cut_frame else None
            parts = [p for p in (held, extra) if p is not None]
            rows[name] = np.concatenate(parts)[max(start - stream.frames, 0) if held is None else 0 :]
        return rows

    def release(self, before_frame: int) -> None:
        for stream in self.streams.values():
            stream.release(before_frame)
