"""Batched rotation helpers in torch (MuJoCo's quaternion convention: w, x, y, z)."""

from __future__ import annotations

import torch


def quat_to_mat(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))


def heading_rotation(root_mat: torch.Tensor, forward_axis: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) world-to-heading rotations: yaw only, so that the body's forward maps to +x."""
    fwd = root_mat @ forward_axis
    yaw = torch.atan2(fwd[..., 1], fwd[..., 0])
    c, s = torch.cos(yaw), torch.sin(yaw)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack([c, s, zero, -s, c, zero, zero, zero, one], dim=-1).reshape(yaw.shape + (3, 3))


def to_frame(rot: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
    """Apply (N, 3, 3) `rot` to vectors (N, ..., 3)."""
    shape = vec.shape
    flat = vec.reshape(shape[0], -1, 3)
    return (flat @ rot.transpose(-1, -2)).reshape(shape)


def rotation_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Geodesic angle between rotation matrices (..., 3, 3)."""
    trace = (a * b).sum(dim=(-1, -2))
    return torch.arccos(((trace - 1) / 2).clamp(-1.0, 1.0))
