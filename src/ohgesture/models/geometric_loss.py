"""Velocity and acceleration losses on the predicted clean motion, after MDM's geometric losses (Tevet et
al., ICLR 2023, Eq. 4-5: ``L_vel = 1/(N-1) sum_i ||(x_{i+1} - x_i) - (x̂_{i+1} - x̂_i)||^2``).

A departure from both papers: neither OHGesture nor EMoG has them. A small model trained for minutes
on little data predicts each frame's x0 a little apart from its neighbours, which shows as jitter (mean
acceleration 2.4x the true motion's on held-out ZEGGS speech, issue 17); matching the first and second
differences of the clip ties neighbouring frames together. They act on the model's own features (the
normalised 6D rotations and whatever channels the representation has), so they need no forward
kinematics; the weights are ``velocity_weight`` and ``acceleration_weight`` in the model's config.
"""

from __future__ import annotations

import torch
from torch import Tensor


def geometric_loss(prediction: Tensor, target: Tensor, frame_mask: Tensor | None,
                   velocity_weight: float, acceleration_weight: float) -> Tensor:
    """``velocity_weight * L_vel + acceleration_weight * L_acc`` on clips (B, M, J, C).

    Each term is the mean squared error of the n-th time difference (n = 1, 2), over the entries whose
    frames are all valid in ``frame_mask`` (B, M) (every frame when None). Zero when both weights are 0.
    """
    total = prediction.new_zeros(())
    if frame_mask is None:
        frame_mask = torch.ones(prediction.shape[:2], dtype=torch.bool, device=prediction.device)
    valid = frame_mask.bool()  # (B, M)
    for order, weight in ((1, velocity_weight), (2, acceleration_weight)):
        if weight == 0 or prediction.shape[1] <= order:
            continue
        error = torch.diff(prediction, n=order, dim=1) - torch.diff(target, n=order, dim=1)  # (B, M-n, J, C)
        counted = valid[:, order:].clone()  # a difference counts when all n + 1 of its frames do
        for shift in range(order):
            counted &= valid[:, shift:shift + valid.shape[1] - order]
        weights = counted.to(error.dtype)[:, :, None, None].expand_as(error)
        total = total + weight * (error.square() * weights).sum() / weights.sum().clamp(min=1)
    return total
