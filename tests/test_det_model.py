"""berrydet: models, decode, anchors, loss (real torch)."""


import numpy as np
import pytest
import torch

from berrydet.anchors import kmeans_anchors
from berrydet.boxes import shape_iou
from berrydet.loss import Targets, build_targets, region_loss
from berrydet.model import YOLO, decode, postprocess


@pytest.mark.parametrize("name,stride", [("yolov2-tiny", 32), ("yolov2", 32), ("yolov2-tiny-s16", 16)])
@pytest.mark.parametrize("size", [(96, 96), (128, 64)])
def test_models_shapes(name, stride, size):
    m = YOLO(name, num_classes=2, width=0.25).eval()
    assert m.stride == stride
    with torch.no_grad():
        raw = m(torch.rand(2, 3, *size))
    assert raw.shape == (2, 5, size[0] // stride, size[1] // stride, 7)
    with pytest.raises(ValueError, match="divisible by 32"):
        m(torch.rand(1, 3, 100, 96))


def test_width_multiplier_scales_parameters():
    n = lambda w: sum(p.numel() for p in YOLO("yolov2-tiny", 2, width=w).parameters())  # noqa: E731
    assert n(0.25) < n(0.5) < n(1.0)


def test_encode_decode_round_trip():
    anchors = torch.tensor([[0.5, 0.5], [1.0, 2.0], [2.0, 1.0], [3.0, 3.0], [5.0, 4.0]])
    boxes = torch.tensor([[10.0, 12.0, 30.0, 28.0], [40.0, 5.0, 100.0, 125.0], [70.0, 70.0, 120.0, 90.0]])
    t = Targets(boxes, torch.tensor([0, 1, 1]), torch.tensor([0, 0, 1]), torch.tensor([False, False, False]))
    a = build_targets(t, anchors, (4, 4))
    assert torch.equal(a.boxes, boxes) and a.wh_norm.shape == (3, 2)
    bi, ai, gy, gx = a.index
    raw = torch.zeros(2, 5, 4, 4, 7)
    raw[bi, ai, gy, gx, 0] = torch.logit(a.tx)
    raw[bi, ai, gy, gx, 1] = torch.logit(a.ty)
    raw[bi, ai, gy, gx, 2] = a.tw
    raw[bi, ai, gy, gx, 3] = a.th
    raw[..., 4] = -20.0
    raw[bi, ai, gy, gx, 4] = 20.0
    raw[bi, ai, gy, gx, 5 + a.classes] = 10.0
    dets = postprocess(*decode(raw, anchors), conf_thresh=0.5)
    assert torch.allclose(dets[0].boxes[dets[0].boxes[:, 0].argsort()], boxes[:2], atol=1e-3)
    assert torch.allclose(dets[1].boxes, boxes[2:], atol=1e-3)
    assert dets[0].classes.sort().values.tolist() == [0, 1] and dets[1].classes.tolist() == [1]


def test_kmeans_recovers_clustered_boxes():
    rng = np.random.default_rng(0)
    centres = np.array([[10, 12], [30, 60], [80, 40]], float)
    wh = np.concatenate([c * np.exp(rng.normal(0, 0.05, (300, 2))) for c in centres])
    a = kmeans_anchors(wh, 3, seed=1, stride=1.0)
    for c in centres:
        assert shape_iou(c[None], a).max() > 0.95


def _batch():
    t = Targets(torch.tensor([[10.0, 12.0, 30.0, 28.0], [40.0, 40.0, 60.0, 70.0], [0.0, 0.0, 20.0, 20.0]]),
                torch.tensor([1, 0, 0]), torch.tensor([0, 1, 1]), torch.tensor([False, False, True]))
    return torch.rand(2, 3, 96, 96), t


def test_loss_is_finite_even_for_wild_outputs():
    m = YOLO("yolov2-tiny", 2, width=0.25)
    x, t = _batch()
    raw = m(x)
    loss, terms = region_loss(raw, t, m.anchors)
    assert torch.isfinite(loss) and loss > 0 and set(terms) >= {"coord", "obj", "noobj", "cls"}
    wild = (raw.detach() * 0 + 1e4).requires_grad_()  # what a diverging learning rate produces
    loss, _ = region_loss(wild, t, m.anchors)
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(wild.grad).all()
    with pytest.raises(FloatingPointError, match="lower the learning rate"):
        region_loss(raw.detach() * float("nan"), t, m.anchors)


def test_crowd_boxes_are_never_positives():
    anchors = torch.ones(5, 2)
    _, t = _batch()
    a = build_targets(t, anchors, (3, 3))
    assert len(a.batch_index) == 2 and a.batch_index.tolist() == [0, 1]  # the crowd box is not assigned
    assert torch.equal(a.boxes, t.boxes[:2])


@pytest.mark.parametrize("name", ["yolov2-tiny", "yolov2-tiny-s16"])
def test_a_loss_step_lowers_the_loss_on_a_fixed_batch(name):
    torch.manual_seed(0)
    m = YOLO(name, 2, width=0.25)
    x, t = _batch()
    opt = torch.optim.Adam(m.parameters(), 1e-3)
    first = None
    for _ in range(40):
        loss, _ = region_loss(m(x), t, m.anchors, seen=10**6, stride=m.stride)
        first = first if first is not None else float(loss.detach())
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.6 * first


def test_detector_on_cpu_runs_channels_last_with_the_same_outputs():
    """The oracle converts the model to NHWC on a CPU (faster convolutions); its raw outputs stay the
    plain model's within 1e-4, and an input size that is not a multiple of the stride is refused."""
    import copy

    import numpy as np
    import torch

    from berrydet import Detector
    from berrydet.errors import DetError
    from berrydet.model import YOLO

    torch.manual_seed(0)
    model = YOLO("yolov2-tiny", 2, width=0.25).eval()
    plain = copy.deepcopy(model)
    det = Detector(model, 96, ["unripe", "ripe"], device="cpu")
    assert det.memory_format == torch.channels_last
    imgs = [np.random.default_rng(i).integers(0, 255, (80, 120, 3), dtype=np.uint8) for i in range(3)]
    x, _ = det._batch(imgs)
    with torch.no_grad():
        assert torch.allclose(det.model(x), plain(x.contiguous()), atol=1e-4)
    with pytest.raises(DetError, match="multiple of 32"):
        Detector(plain, 100, ["unripe", "ripe"], device="cpu")


@pytest.mark.parametrize("name,head", [("yolov2-tiny", "coupled"), ("yolov2-tiny-s8", "decoupled"), ("yolov2", "coupled")])
def test_the_oracle_folds_batchnorm_into_convs_leaving_the_model_as_it_was(name, head):
    """``Detector`` runs an inference copy with every BatchNorm folded into its conv: the same raw outputs
    as the model in eval mode (trained-looking BatchNorm statistics, not the identity ones), no BatchNorm
    left in the copy, and the caller's model untouched (its BatchNorms, weights and training mode)."""
    import copy

    import torch

    from berrydet import Detector
    from berrydet.model import YOLO, fused_for_inference

    torch.manual_seed(1)
    model = YOLO(name, 2, width=0.25, head=head)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.3, 3.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.3, 0.3)
    before = copy.deepcopy(model.state_dict())
    det = Detector(model, 64, ["unripe", "ripe"], device="cpu")
    assert model.training and not any(isinstance(m, torch.nn.BatchNorm2d) for m in det.model.modules())
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        ref = model.eval()(x)
        assert torch.allclose(fused_for_inference(model)(x), ref, atol=1e-4, rtol=1e-4)
        assert torch.allclose(det.model(x.contiguous(memory_format=det.memory_format)), ref, atol=1e-4, rtol=1e-4)
        assert ref.abs().max() > 0.1  # the comparison is not of two near-zero outputs


def test_tta_runs_each_image_with_its_mirror_and_keeps_the_better_view():
    """``Detector(tta=True)``: the image's predictions as they are, then its mirror's mapped back to the
    image; the oracle's confidence is the higher of the two views'; the detections of a mirrored image are
    the mirrored detections of the image (the two views are the same two, swapped)."""
    import numpy as np
    import torch

    from berrydet import Detector
    from berrydet.model import YOLO

    torch.manual_seed(2)
    model = YOLO("yolov2-tiny-s8", 2, width=0.25, head="decoupled").eval()
    with torch.no_grad():  # away from the initial objectness prior, so that confidences vary over the image
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    plain = Detector(model, 96, ["unripe", "ripe"], device="cpu", conf_thresh=0.0)
    tta = Detector(model, 96, ["unripe", "ripe"], device="cpu", conf_thresh=0.0, tta=True)
    assert tta.at_size(64).tta and not plain.at_size(64).tta
    imgs = [np.random.default_rng(i).integers(0, 255, (96, 96, 3), dtype=np.uint8) for i in range(3)]
    mirrored = [im[:, ::-1].copy() for im in imgs]
    x, _ = plain._batch(imgs)
    with torch.no_grad():
        b, c = tta.forward(x)
        b0, c0 = plain.forward(x)
        b1, c1 = plain.forward(x.flip(-1))
    n = b0.shape[1]
    assert b.shape == (3, 2 * n, 4) and c.shape == (3, 2 * n, 2)
    assert torch.allclose(b[:, :n], b0, atol=1e-4) and torch.allclose(c[:, :n], c0, atol=1e-5)
    assert torch.allclose(b[:, n:, [0, 2]], 96 - b1[:, :, [2, 0]], atol=1e-4)
    assert torch.allclose(b[:, n:, [1, 3]], b1[:, :, [1, 3]], atol=1e-4) and torch.allclose(c[:, n:], c1, atol=1e-5)
    assert not torch.allclose(c0, c1, atol=1e-3)  # a random model is no mirror-symmetric: two views differ
    both = np.maximum(plain.max_confidence(imgs), plain.max_confidence(mirrored))
    assert np.allclose(tta.max_confidence(imgs), both, atol=1e-6)
    assert (tta.max_confidence(imgs) >= plain.max_confidence(imgs) - 1e-6).all()
    for d, dm in zip(tta.detect(imgs, conf_thresh=0.03), tta.detect(mirrored, conf_thresh=0.03)):
        assert len(d.scores) == len(dm.scores) > 10
        back = dm.boxes.clone()
        back[:, [0, 2]] = 96 - dm.boxes[:, [2, 0]]
        assert torch.allclose(d.scores.sort().values, dm.scores.sort().values, atol=1e-5)
        gap = (d.boxes[:, None] - back[None]).abs().amax(-1)  # each box has its mirror among the other's
        assert (gap.min(1).values <= 1e-3).all()
