"""Ties between the clips of a take denoised side by side: which clip's estimate gives each frame that a
clip takes from the clips before it.

Generated one after another, a clip reads frames of the clips before it once they are final:
OHGesture's seed gesture is the frames just before the clip, EMoG's first frames are inpainted to the
frames it shares with the clip before. Denoised side by side (``GesturePipeline``'s parallel
schedule), a clip reads the same frames from the other clips' current x0 estimates at every step
instead; these tables say where each such frame lies. Where clips overlap, a frame is read from the
newest clip before the reader that covers it, as the one-after-another schedule reads it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


@dataclass(frozen=True)
class TiedFrames:
    """For F frames of each of B clips: whether an earlier clip of the batch covers the frame, and
    where (that clip's row and the frame's place in it)."""

    rows: Tensor  # (B, F) long: the batch row whose clip gives the frame (0 where untied)
    offsets: Tensor  # (B, F) long: the frame's index within that clip (0 where untied)
    tied: Tensor  # (B, F) bool

    def fill(self, static: Tensor, estimate: Tensor) -> Tensor:
        """(B, F, J, C): ``static`` with its tied frames copied from ``estimate`` (B, N, J, C)."""
        copied = estimate[self.rows, self.offsets]  # (B, F, J, C)
        return torch.where(self.tied[..., None, None], copied, static)

    def to(self, device: torch.device | str) -> TiedFrames:
        return TiedFrames(self.rows.to(device), self.offsets.to(device), self.tied.to(device))


def tied_frames(starts: Sequence[int], clip_frames: int, frames: np.ndarray) -> TiedFrames:
    """Where the frames ``frames`` (B, F) (numbers in the take) that clip ``i`` reads lie: the newest
    clip ``j < i`` of the batch (clip ``j`` covering ``starts[j]`` to ``starts[j] + clip_frames``) that
    covers each frame; untied where none does."""
    starts = np.asarray(starts)  # (B,)
    count = len(starts)
    frames = np.asarray(frames)  # (B, F)
    earlier = np.arange(count)[None, :] < np.arange(count)[:, None]  # (B, B): j < i
    inside = (frames[..., None] >= starts) & (frames[..., None] < starts + clip_frames)  # (B, F, B)
    covering = inside & earlier[:, None, :]  # (B, F, B)
    tied = covering.any(-1)
    rows = np.where(tied, count - 1 - np.argmax(covering[..., ::-1], -1), 0)  # the newest covering clip
    offsets = np.where(tied, frames - starts[rows], 0)
    return TiedFrames(torch.from_numpy(rows), torch.from_numpy(offsets), torch.from_numpy(tied))
