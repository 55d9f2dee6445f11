"""berrydet's departures from YOLOv2's training recipe, each off by default: several positive anchors
per box, the CIoU box loss, mosaics, the weights' moving average (real torch, a real tiny dataset)."""

import numpy as np
import pytest
import torch

from berrydet.checkpoint import load_checkpoint
from berrydet.config import TrainConfig
from berrydet.data import Augment, CocoDetection, resolve_split
from berrydet.detector import Detector
from berrydet.errors import DetError
from berrydet.loss import LossConfig, Targets, build_targets, region_loss
from berrydet.model import YOLO


def _one_box(w, h):
    return Targets(torch.tensor([[40.0, 40.0, 40.0 + w, 40.0 + h]]), torch.tensor([1]), torch.tensor([0]),
                   torch.tensor([False]))


def test_positive_iou_adds_every_anchor_close_enough_in_shape_best_first():
    anchors = torch.tensor([[1.0, 1.0], [1.2, 1.2], [3.0, 3.0], [1.0, 2.0], [0.5, 0.5]])
    t = _one_box(34.0, 34.0)  # 1.06 cells at stride 32: best anchor 0, then 1 (IoU 0.78), 3 (0.56), 4 (0.22)
    one = build_targets(t, anchors, (4, 4))
    assert one.anchor.tolist() == [0]
    many = build_targets(t, anchors, (4, 4), positive_iou=0.5)
    assert many.anchor.tolist() == [0, 1, 3]  # the best first, then the others in anchor order
    assert (many.row == one.row).all() and (many.col == one.col).all() and (many.classes == 1).all()
    assert torch.allclose(many.tw[0], one.tw[0]) and not torch.allclose(many.tw[1], one.tw[0])
    assert torch.equal(many.boxes, t.boxes.expand(3, 4))
    crowd = Targets(t.boxes, t.classes, t.batch_index, torch.tensor([True]))
    assert len(build_targets(crowd, anchors, (4, 4), positive_iou=0.5).anchor) == 0


@pytest.mark.parametrize("cfg", [LossConfig(box_loss="ciou"), LossConfig(positive_iou=0.4),
                                 LossConfig(box_loss="ciou", positive_iou=0.4)])
def test_the_departures_losses_fall_on_a_fixed_batch(cfg):
    torch.manual_seed(0)
    m = YOLO("yolov2-tiny-s16", 2, [[0.6, 0.6], [1.0, 1.0], [1.6, 1.6], [2.5, 2.5], [4.0, 3.0]], width=0.25)
    x = torch.rand(2, 3, 96, 96)
    t = Targets(torch.tensor([[10.0, 10.0, 30.0, 28.0], [50.0, 40.0, 62.0, 54.0], [20.0, 60.0, 60.0, 90.0]]),
                torch.tensor([0, 1, 1]), torch.tensor([0, 0, 1]), torch.tensor([False, False, False]))
    opt = torch.optim.Adam(m.parameters(), 1e-3)
    first = None
    for _ in range(40):
        loss, terms = region_loss(m(x), t, m.anchors, seen=10**6, cfg=cfg, stride=m.stride)
        first = first if first is not None else terms
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert terms["coord"] < 0.7 * first["coord"] and float(loss.detach()) < 0.6 * sum(first.values())


def test_ciou_coord_term_is_zero_for_a_perfect_box_and_large_for_a_wrong_one():
    anchors = torch.ones(5, 2)
    t = _one_box(32.0, 32.0)  # exactly one cell at stride 32, centred on (56, 56): cell (1, 1), offset 0.75
    a = build_targets(t, anchors, (4, 4))
    raw = torch.zeros(1, 5, 4, 4, 7)
    raw[0, a.anchor, a.row, a.col, 0] = torch.logit(a.tx)
    raw[0, a.anchor, a.row, a.col, 1] = torch.logit(a.ty)
    _, good = region_loss(raw, t, anchors, cfg=LossConfig(box_loss="ciou"))
    raw[0, a.anchor, a.row, a.col, 2:4] = 1.5  # 4.5 times too large
    _, bad = region_loss(raw, t, anchors, cfg=LossConfig(box_loss="ciou"))
    assert good["coord"] < 1e-4 and bad["coord"] > 0.5


def test_mosaics_are_seeded_native_scale_and_keep_boxes_inside(tiny_dataset):
    out, _ = tiny_dataset
    ann, root = resolve_split(out, "train")
    plain = CocoDetection(ann, root, 128, Augment(), seed=1)
    mos = CocoDetection(ann, root, 128, Augment(mosaic=1.0), seed=1)
    assert torch.equal(plain[0][0], CocoDetection(ann, root, 128, Augment(mosaic=0.0), seed=1)[0][0])
    x, t = mos[0]
    x2, t2 = mos[0]
    assert torch.equal(x, x2) and torch.equal(t["boxes"], t2["boxes"])  # the same item, the same mosaic
    differ = 0
    for i in range(len(mos)):
        x, t = mos[i]
        b = t["boxes"]
        assert x.shape == (3, 128, 128) and t["scale"] == 1.0
        assert len(b) == len(t["classes"]) == len(t["crowd"])
        assert ((b >= 0) & (b <= 128)).all() and ((b[:, 2:] - b[:, :2]) > 1).all()
        differ += not torch.equal(x, plain[i][0])
    assert differ == len(mos)
    # at native scale: the berries' sizes are those of the plain images (the same spread, not halved)
    sizes = lambda ds: np.concatenate([np.sqrt(np.prod((ds[i][1]["boxes"][:, 2:] - ds[i][1]["boxes"][:, :2]).numpy(), 1))  # noqa: E731
                                       for i in range(len(ds))])
    assert 0.6 < np.median(sizes(mos)) / np.median(sizes(plain)) < 1.5


def test_config_rejects_bad_departures():
    for kw, msg in [({"mosaic": 1.5}, "--mosaic"), ({"ema": 1.0}, "--ema"), ({"positive_iou": -0.1}, "--positive-iou"),
                    ({"box_loss": "giou"}, "--box-loss")]:
        with pytest.raises(DetError, match=msg):
            TrainConfig(data="d", out="o", **kw)


def test_ema_training_saves_the_average_and_resumes_exactly(tiny_dataset, tmp_path):
    from berrydet.train import train

    out, _ = tiny_dataset
    base = dict(data=str(out), img=64, width=0.25, epochs=2, batch=4, workers=0, seed=2, ema=0.99,
                mosaic=0.5, positive_iou=0.4, box_loss="ciou", tensorboard=False)
    train(TrainConfig(out=str(tmp_path / "whole"), **base), progress=False, log=lambda *_: None)
    ck = load_checkpoint(tmp_path / "whole" / "last.pt")
    steps = len(ck["steps"])
    assert ck["ema_updates"] == steps > 0 and set(ck["train_state_dict"]) == set(ck["state_dict"])
    w = ck["state_dict"]["head.box_out.weight"]  # the default's decoupled head
    assert not torch.equal(w, ck["train_state_dict"]["head.box_out.weight"])  # the average is not the last weights
    det = Detector.load(tmp_path / "whole" / "last.pt")  # predicts with the average
    assert torch.equal(det.model.head.box_out.weight.detach().cpu(), w)
    # one epoch, then resumed to two: the same weights and average as the whole run
    train(TrainConfig(out=str(tmp_path / "split"), **{**base, "epochs": 1}), progress=False, log=lambda *_: None)
    train(TrainConfig(out=str(tmp_path / "split"), **base, resume=True), progress=False, log=lambda *_: None)
    ck2 = load_checkpoint(tmp_path / "split" / "last.pt")
    assert ck2["ema_updates"] == steps
    for key in ("state_dict", "train_state_dict"):
        assert all(torch.allclose(ck[key][k].float(), ck2[key][k].float(), atol=1e-6) for k in ck[key]), key
