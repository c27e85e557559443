"""Pose helpers: flexion axes curl fingers toward the palm, and mirror between the right and the left hand."""

from __future__ import annotations

import torch

from reisom_core.hand import load_hand_model, mirror_hand_params
from reisom_core.hand.poses import curl_pose, flexion_axes


def test_curl_moves_tips_toward_palm_centre():
    m = load_hand_model("right", kind="open", dtype=torch.float64)
    curl = torch.tensor([[0.0] * 5, [0.5] * 5, [1.0] * 5], dtype=torch.float64)
    out = m(curl_pose(m, curl))
    palm_centre = 0.5 * (out.joints[0, 0] + out.joints[0, 4]) + torch.tensor([0, -0.02, 0], dtype=torch.float64)
    d = (out.joints[:, 16:] - palm_centre).norm(dim=-1)  # (3, 5) fingertip distance to the palm centre
    assert torch.all(d[1] < d[0]) and torch.all(d[2, 1:] < d[1, 1:])
    assert torch.all(out.joints[2, 17:, 1] < out.joints[0, 17:, 1] - 0.015)  # fingertips end up palmar (-y)


def test_axes_mirror_between_sides():
    r = load_hand_model("right", kind="open", dtype=torch.float64)
    l = load_hand_model("left", kind="open", dtype=torch.float64)
    ar, al = flexion_axes(r), flexion_axes(l)
    torch.testing.assert_close(al, ar * torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64), rtol=0, atol=1e-9)
    curl = torch.rand(4, 5, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    pr, _ = mirror_hand_params(curl_pose(r, curl), torch.zeros(4, 3, dtype=torch.float64))
    torch.testing.assert_close(curl_pose(l, curl), pr, rtol=0, atol=1e-9)
