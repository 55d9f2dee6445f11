"""berrydet.boxes (IoU, shape IoU, intersection over area) and un-letterboxing, against hand counts."""

import numpy as np
import pytest
import torch

from berrydet.boxes import box_ioa, box_iou, shape_iou
from berrydet.data import letterbox, unletterbox


def test_box_iou_matches_a_hand_count_in_numpy_and_torch():
    a = [[0, 0, 2, 2], [0, 0, 4, 2]]
    b = [[1, 1, 3, 3], [2, 0, 6, 2], [10, 10, 11, 11], [0, 0, 2, 2]]
    # overlap / union: 1 / (4 + 4 - 1); 0; 0; 1 -- and 2 / (8 + 4 - 2) (a 2x1 strip); 4 / (8 + 8 - 4); 0; 4 / 8
    want = np.array([[1 / 7, 0.0, 0.0, 1.0], [0.2, 1 / 3, 0.0, 0.5]])
    got = box_iou(np.asarray(a, float), np.asarray(b, float))
    assert isinstance(got, np.ndarray) and got.dtype == np.float64 and got.shape == (2, 4)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    t = box_iou(torch.tensor(a, dtype=torch.float32), torch.tensor(b, dtype=torch.float32))
    assert isinstance(t, torch.Tensor) and t.dtype == torch.float32
    np.testing.assert_allclose(t.numpy(), want, atol=1e-6)
    assert box_iou(np.zeros((0, 4)), np.asarray(b, float)).shape == (0, 4)
    assert box_iou(torch.zeros(2, 4), torch.zeros(0, 4)).shape == (2, 0)


def test_shape_iou_is_the_iou_of_centred_boxes():
    # (2, 2) against (1, 4): overlap 1 x 2, union 4 + 4 - 2; against itself 1; against (4, 4): 4 / 16
    np.testing.assert_allclose(shape_iou(np.array([[2.0, 2.0]]), np.array([[1.0, 4.0], [2.0, 2.0], [4.0, 4.0]])),
                               [[1 / 3, 1.0, 0.25]], atol=1e-12)
    rng = np.random.default_rng(0)
    wh, an = rng.uniform(0.1, 50, (40, 2)), rng.uniform(0.1, 50, (5, 2))
    inter = np.minimum(wh[:, None, 0], an[None, :, 0]) * np.minimum(wh[:, None, 1], an[None, :, 1])
    direct = inter / (wh[:, None, 0] * wh[:, None, 1] + an[None, :, 0] * an[None, :, 1] - inter)
    assert np.array_equal(shape_iou(wh, an), direct)  # exact: halving and doubling lose nothing
    t = shape_iou(torch.tensor(wh, dtype=torch.float32), torch.tensor(an, dtype=torch.float32))
    assert t.dtype == torch.float32 and t.shape == (40, 5)
    np.testing.assert_allclose(t.numpy(), direct, rtol=1e-5)


def test_box_ioa_is_the_share_of_the_box_inside_the_region():
    d = np.array([[0, 0, 2, 2], [1, 1, 1, 3]], float)  # the second has no area
    regions = np.array([[0, 0, 4, 4], [1, 1, 3, 3], [5, 5, 6, 6]], float)
    np.testing.assert_allclose(box_ioa(d, regions), [[1.0, 0.25, 0.0], [0.0, 0.0, 0.0]], atol=1e-12)
    assert box_ioa(np.zeros((0, 4)), regions).shape == (0, 3) and box_ioa(d, np.zeros((0, 4))).shape == (2, 0)
    t = box_ioa(torch.tensor(d, dtype=torch.float32), regions)
    assert isinstance(t, torch.Tensor) and t.dtype == torch.float32
    np.testing.assert_allclose(t.numpy(), [[1.0, 0.25, 0.0], [0.0, 0.0, 0.0]], atol=1e-7)


@pytest.mark.parametrize("hw", [(50, 100), (120, 90), (64, 64)])
def test_unletterbox_inverts_letterbox(hw):
    img = np.zeros((*hw, 3), np.uint8)
    _, s, (px, py) = letterbox(img, 64)
    orig = torch.tensor([[10.0, 5.0, 30.0, 20.0], [0.0, 0.0, hw[1], hw[0]]])
    boxed = orig.clone()
    boxed[:, [0, 2]] = boxed[:, [0, 2]] * s + px
    boxed[:, [1, 3]] = boxed[:, [1, 3]] * s + py
    before = boxed.clone()
    back = unletterbox(boxed, s, (px, py))
    assert torch.allclose(back, orig, atol=1e-4)
    assert torch.equal(boxed, before)  # a new tensor; the input is left alone
    assert unletterbox(torch.zeros(0, 4), s, (px, py)).shape == (0, 4)
