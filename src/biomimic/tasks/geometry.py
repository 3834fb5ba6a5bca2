"""Batched rotation helpers in torch (MuJoCo's quaternion convention: w, x, y, z)."""

from __future__ import annotations

import torch


def quat_to_mat(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    # The ten products the matrix is made of, once each (this runs twice every step).
    w, x, y, z = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return torch.stack(
        [
            1 - 2 * (yy + zz),
            2 * (xy - wz),
            2 * (xz + wy),
            2 * (xy + wz),
            1 - 2 * (xx + zz),
            2 * (yz - wx),
            2 * (xz - wy),
            2 * (yz + wx),
            1 - 2 * (xx + yy),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))


def heading_rotation(root_mat: torch.Tensor, forward_axis: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) world-to-heading rotations: yaw only, so that the body's forward maps to +x."""
    fwd = (root_mat @ forward_axis)[..., :2]
    c, s = (fwd / fwd.norm(dim=-1, keepdim=True).clamp_min(1e-9)).unbind(-1)  # cos, sin of the yaw
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack([c, s, zero, -s, c, zero, zero, zero, one], dim=-1).reshape(c.shape + (3, 3))


def to_frame(rot: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
    """Apply (N, 3, 3) `rot` to vectors (N, ..., 3)."""
    shape = vec.shape
    flat = vec.reshape(shape[0], -1, 3)
    return (flat @ rot.transpose(-1, -2)).reshape(shape)


def rotation_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Geodesic angle between rotation matrices (..., 3, 3)."""
    trace = (a * b).sum(dim=(-1, -2))
    return torch.arccos(((trace - 1) / 2).clamp(-1.0, 1.0))
