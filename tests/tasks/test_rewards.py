import math

import torch

from biomimic.tasks.geometry import heading_rotation, quat_to_mat, rotation_angle
from biomimic.tasks.rewards import RewardScales, RewardWeights, mean_sq, mean_sq_norm, tracking_reward


def test_errors_by_hand():
    a = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    b = torch.tensor([[1.0, 0.0], [3.0, 4.0]])
    torch.testing.assert_close(mean_sq(a, b), torch.tensor([2.0, 12.5]))
    p = torch.zeros(1, 2, 3)
    q = torch.tensor([[[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]]])
    torch.testing.assert_close(mean_sq_norm(p, q), torch.tensor([13.0]))


def test_perfect_tracking_earns_the_sum_of_weights():
    zero = {k: torch.zeros(3) for k in ("qpos", "qvel", "root_pos", "root_vel", "site_pos", "site_ori", "site_vel")}
    total, terms = tracking_reward(zero, RewardWeights(), RewardScales())
    torch.testing.assert_close(total, torch.full((3,), 1.11))
    errs = dict(zero, site_pos=torch.tensor([0.0, 0.01, 0.1]))
    total2, terms2 = tracking_reward(errs, RewardWeights(), RewardScales())
    expected = 1.11 - 0.6 + 0.6 * torch.exp(-40.0 * torch.tensor([0.0, 0.01, 0.1]))
    torch.testing.assert_close(total2, expected)
    assert total2[0] > total2[1] > total2[2]


def test_rotations():
    yaw = math.pi / 3
    q = torch.tensor([[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]])
    R = quat_to_mat(q)
    torch.testing.assert_close(R[0] @ torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.5, math.sqrt(3) / 2, 0.0]))
    H = heading_rotation(R, torch.tensor([1.0, 0.0, 0.0]))
    torch.testing.assert_close(
        H[0] @ R[0] @ torch.tensor([1.0, 0.0, 0.0]), torch.tensor([1.0, 0.0, 0.0]), atol=1e-6, rtol=0
    )
    torch.testing.assert_close(rotation_angle(R, torch.eye(3)[None]), torch.tensor([yaw]), atol=1e-4, rtol=0)
