"""Moving a prompt with optical flow (the live mask stage's start on a frame after the prompt's): a textured
object that moved and grew lands in the moved box; a textureless prompt region is refused."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from reisom_core.errors import InputError
from reisom_core.perception import ObjectPrompt
from reisom_core.perception.prompt_flow import move_prompt

H, W = 240, 320


def _scene(rng, x0: float, y0: float, size: float) -> np.ndarray:
    """A grey background with a textured square patch of ``size`` px at (x0, y0)."""
    img = np.full((H, W, 3), 90, np.uint8)
    patch = rng.integers(0, 255, (16, 16, 3), dtype=np.uint8)
    patch = cv2.resize(patch, (int(size), int(size)), interpolation=cv2.INTER_LINEAR)
    img[int(y0):int(y0) + patch.shape[0], int(x0):int(x0) + patch.shape[1]] = patch
    return img


@pytest.mark.parametrize("shift,scale", [((9, -5), 1.0), ((-14, 6), 1.1), ((3, 3), 0.92)])
def test_box_follows_the_object(shift, scale):
    size = 64
    a = _scene(np.random.default_rng(1), 100, 80, size)
    cx, cy = 100 + size / 2 + shift[0], 80 + size / 2 + shift[1]
    b = _scene(np.random.default_rng(1), cx - size * scale / 2, cy - size * scale / 2, size * scale)
    prompt = ObjectPrompt(box_xyxy=np.array([100, 80, 100 + size, 80 + size], float),
                          points_uv=np.array([[130.0, 110.0]]))
    moved = move_prompt(prompt, a, b)
    expected = np.array([cx - size * scale / 2, cy - size * scale / 2, cx + size * scale / 2, cy + size * scale / 2])
    np.testing.assert_allclose(moved.box_xyxy, expected, atol=3.0)
    np.testing.assert_allclose(moved.points_uv, [[130.0 + shift[0], 110.0 + shift[1]]], atol=3.0)


def test_mask_prompt_is_shifted():
    a = _scene(np.random.default_rng(2), 60, 50, 48)
    b = _scene(np.random.default_rng(2), 72, 44, 48)
    mask = np.zeros((H, W), bool)
    mask[50:98, 60:108] = True
    moved = move_prompt(ObjectPrompt(mask=mask), a, b)
    vv, uu = np.nonzero(moved.mask)
    assert abs(uu.min() - 72) <= 2 and abs(vv.min() - 44) <= 2 and moved.mask.sum() == mask.sum()


def test_textureless_region_is_refused():
    a = np.full((H, W, 3), 120, np.uint8)
    with pytest.raises(InputError, match="trackable points"):
        move_prompt(ObjectPrompt(box_xyxy=np.array([10, 10, 60, 60], float)), a, a.copy())
