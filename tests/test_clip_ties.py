"""Where the clips of a take denoised side by side read the frames they take from the clips before them."""

from __future__ import annotations

import numpy as np
import torch

from ohgesture.clip_ties import tied_frames


def test_seed_frames_come_from_the_newest_earlier_clip_covering_them():
    # clips of 40 frames at 0, 32 and 33 (the last one moved back to end with the audio), seeds of 8
    starts = [0, 32, 33]
    region = np.array(starts)[:, None] + np.arange(-8, 0)  # (3, 8)
    ties = tied_frames(starts, 40, region)
    assert not ties.tied[0].any()  # the first clip's seed lies before the batch
    assert ties.tied[1:].all()
    assert ties.rows[1].tolist() == [0] * 8 and ties.offsets[1].tolist() == list(range(24, 32))
    # frames 25..31 only clip 0 covers; frame 32 clip 1 as well, the newer
    assert ties.rows[2].tolist() == [0] * 7 + [1]
    assert ties.offsets[2].tolist() == [*range(25, 32), 0]


def test_overlap_frames_are_tied_where_earlier_clips_cover_them_only():
    starts = [10, 40, 70]  # clips of 34 frames overlapping by 4
    region = np.array(starts)[:, None] + np.arange(34)  # (3, 34): each clip's own frames
    ties = tied_frames(starts, 34, region)
    assert ties.tied.sum(1).tolist() == [0, 4, 4]
    assert ties.tied[1, :4].all() and ties.tied[2, :4].all()
    assert ties.rows[2, :4].tolist() == [1] * 4 and ties.offsets[2, :4].tolist() == [30, 31, 32, 33]


def test_fill_copies_the_tied_frames_from_the_estimate_and_keeps_the_rest():
    starts = [0, 6]
    region = np.array(starts)[:, None] + np.arange(8)  # clips of 8 frames, overlap 2
    ties = tied_frames(starts, 8, region)
    estimate = torch.arange(2 * 8 * 3 * 2, dtype=torch.float32).reshape(2, 8, 3, 2)  # (B, N, J, C)
    static = torch.full((2, 8, 3, 2), -1.0)
    filled = ties.fill(static, estimate)
    assert torch.equal(filled[1, :2], estimate[0, 6:8])
    assert torch.equal(filled[1, 2:], static[1, 2:]) and torch.equal(filled[0], static[0])
