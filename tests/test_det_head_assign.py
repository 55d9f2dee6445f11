"""berrydet's decoupled head and task-aligned assignment (departures to measure): their layout, the
anchors the assignment picks, and real training runs through checkpoint, ONNX and fine-tuning."""

import json

import numpy as np
import pytest
import torch

from berrydet.checkpoint import init_weights, load_checkpoint, model_from_checkpoint
from berrydet.config import TrainConfig
from berrydet.detector import Detector
from berrydet.errors import DetError
from berrydet.loss import LossConfig, Targets, build_targets, region_loss, task_aligned
from berrydet.model import YOLO, decode

ANCHORS5 = [[0.6, 0.6], [1.0, 1.0], [1.6, 1.6], [2.5, 2.5], [4.0, 3.0]]


def test_the_decoupled_head_gives_the_coupled_layout_from_two_branches():
    torch.manual_seed(0)
    m = YOLO("yolov2-tiny-s16", 3, ANCHORS5, width=0.25, head="decoupled").eval()
    with torch.no_grad():
        raw = m(torch.rand(2, 3, 64, 96))
    assert raw.shape == (2, 5, 4, 6, 8)
    # the objectness prior, and each anchor's box channels from the box branch only
    assert torch.allclose(torch.sigmoid(raw[..., 4]), torch.full_like(raw[..., 4], 0.01), atol=0.01)
    with torch.no_grad():
        m.head.cls_out.bias.add_(5.0)
        moved = m(torch.rand(2, 3, 64, 96))
    assert not torch.allclose(moved[..., 5:], raw[..., 5:])
    n = lambda head: sum(p.numel() for p in YOLO("yolov2-tiny-s8", 2, width=0.5, head=head).parameters())  # noqa: E731
    assert n("coupled") < n("decoupled") < 1.1 * n("coupled")
    with pytest.raises(ValueError, match="unknown head"):
        YOLO("yolov2-tiny", 2, head="split")


@pytest.mark.parametrize("bins", [0, 16])
def test_the_decoupled_head_joins_its_branches_as_the_coupled_conv_splits(bins):
    """Each anchor's channels: its box branch's (box channels, objectness), then its class branch's, the
    raw head split_head makes of one conv's output; the same values and gradients whether the features
    are channels-first or channels-last (how training runs)."""
    from berrydet.model import split_head

    torch.manual_seed(0)
    m = YOLO("yolov2-tiny-s8", 2, width=0.25, head="decoupled", box_bins=bins).train()
    h = m.head
    for fmt in (torch.contiguous_format, torch.channels_last):
        f = torch.randn(2, m.backbone.out_channels, 5, 7).contiguous(memory_format=fmt).requires_grad_()
        box = h.box_out(h.box_branch(f)).reshape(2, 5, h.box_obj_ch, 5, 7)  # channels-first, then permuted
        cls = h.cls_out(h.cls_branch(f)).reshape(2, 5, 2, 5, 7)
        want = split_head(torch.cat([box, cls], 2).reshape(2, -1, 5, 7), 5)
        g = torch.randn_like(want)
        (grad_want,) = torch.autograd.grad((want * g).sum(), f)
        got = h(f)
        assert got.shape == (2, 5, 5, 7, h.box_obj_ch + 2) and got.is_contiguous()
        assert torch.equal(got, want)
        (grad_got,) = torch.autograd.grad((got * g).sum(), f)
        assert torch.equal(grad_got, grad_want)


def test_task_aligned_keeps_the_best_shape_and_the_most_aligned_others():
    anchors = torch.tensor(ANCHORS5)
    box = torch.tensor([[20.0, 20.0, 36.0, 36.0]])  # 16 px: 1 cell of 16 px, the best shape is anchor 1
    t = Targets(box, torch.tensor([1]), torch.tensor([0]), torch.tensor([False]))
    cand = build_targets(t, anchors, (4, 4), stride=16, every_anchor=True)
    assert cand.anchor.tolist() == [1, 0, 2, 3, 4] and cand.best.tolist() == [True] + [False] * 4
    assert cand.gt.tolist() == [0] * 5
    raw = torch.zeros(1, 5, 4, 4, 7)
    raw[..., 4] = -4.0
    r, c = int(cand.row[0]), int(cand.col[0])
    # anchor 3 predicts the box (size log(1 / 2.5)) confidently and of its class; anchor 4 the box, less sure
    raw[0, 3, r, c, 2:5] = torch.tensor([np.log(1 / 2.5), np.log(1 / 2.5), 3.0])
    raw[0, 3, r, c, 6] = 4.0
    raw[0, 4, r, c, 2:4] = torch.tensor([np.log(1 / 4.0), np.log(1 / 3.0)])
    boxes = decode(raw, anchors, 16)[0].view(1, 5, 4, 4, 4)
    keep = task_aligned(cand, raw, boxes, topk=3)
    assert cand.anchor[keep].tolist() == [1, 3, 4]
    assert cand.anchor[task_aligned(cand, raw, boxes, topk=1)].tolist() == [1]
    # in the loss: the kept anchors are the positives, each with its class term
    ce = lambda a: float(torch.nn.functional.cross_entropy(raw[0, a, r, c, 5:][None], torch.tensor([1])))  # noqa: E731
    _, terms = region_loss(raw, t, anchors, cfg=LossConfig(assign="task"), stride=16)
    _, shape = region_loss(raw, t, anchors, cfg=LossConfig(), stride=16)
    assert terms["cls"] == pytest.approx(ce(1) + ce(3) + ce(4), rel=1e-5) and shape["cls"] == pytest.approx(ce(1))


def test_task_aligned_ranks_within_each_box():
    anchors = torch.tensor(ANCHORS5)
    boxes = torch.tensor([[20.0, 20.0, 36.0, 36.0], [40.0, 8.0, 80.0, 40.0], [0.0, 40.0, 12.0, 52.0]])
    t = Targets(boxes, torch.tensor([1, 0, 1]), torch.tensor([0, 0, 1]), torch.tensor([False] * 3))
    raw = torch.randn(2, 5, 4, 4, 7, generator=torch.Generator().manual_seed(3))
    cand = build_targets(t, anchors, (4, 4), stride=16, every_anchor=True)
    keep = task_aligned(cand, raw, decode(raw, anchors, 16)[0].view(2, 5, 4, 4, 4), topk=2)
    assert torch.bincount(cand.gt[keep]).tolist() == [2, 2, 2] and bool(cand.best[keep].sum() == 3)


def test_decoupled_head_and_task_assignment_train_through_checkpoint_onnx_and_init(tiny_dataset, tmp_path):
    from berrydet.train import train

    out, _ = tiny_dataset
    kw = dict(data=str(out), img=64, width=0.25, batch=4, workers=0, epochs=2)
    run = tmp_path / "dec"
    train(TrainConfig(out=str(run), head="decoupled", assign="task", mosaic=0.5, close_mosaic=1, **kw),
          progress=False, log=lambda *_: None)
    ck = load_checkpoint(run / "best.pt")
    args = json.loads((run / "args.json").read_text())
    assert ck["head"] == "decoupled" and args["assign"] == "task" and args["close_mosaic"] == 1
    det = Detector.load(run / "best.pt")
    assert det.model.head_kind == "decoupled"
    frame = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    # fine-tuning to other classes: the class branch's outputs mapped by name, the box branch kept
    fresh = YOLO(ck["model"], 1, ck["anchors"], ck["width"], head="decoupled")
    kept = init_weights(fresh, ck, [ck["class_names"][1]])
    src = model_from_checkpoint(ck)
    assert kept == [ck["class_names"][1]]
    assert torch.equal(fresh.head.box_out.weight, src.head.box_out.weight)
    assert torch.equal(fresh.head.cls_out.weight, src.head.cls_out.weight.view(5, 2, -1, 1, 1)[:, 1:].reshape(5, -1, 1, 1))
    with pytest.raises(DetError, match="head"):
        init_weights(YOLO(ck["model"], 2, ck["anchors"], ck["width"]), ck, ck["class_names"])
    with pytest.raises(DetError, match="--head"):
        train(TrainConfig(out=str(tmp_path / "ft"), init=str(run / "best.pt"), head="coupled", **kw), progress=False,
              log=lambda *_: None)
    # scored under bf16 autocast: the run's metrics say so
    from click.testing import CliRunner

    from berrydet.cli import main

    res = CliRunner().invoke(main, ["eval", str(run / "best.pt"), str(out), "--split", "test", "--precision", "bf16",
                                    "--out", str(tmp_path / "e")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "e" / "metrics.json").read_text())["precision"] == "bf16"
    pytest.importorskip("onnxruntime")
    from berrydet.export import export_onnx

    meta = export_onnx(run / "best.pt", tmp_path / "dec.onnx")
    assert meta["head"] == "decoupled"
    assert np.allclose(Detector.load(tmp_path / "dec.onnx").max_confidence([frame]), det.max_confidence([frame]),
                       atol=1e-4)
    with pytest.raises(DetError, match="runs in fp32"):
        Detector.load(tmp_path / "dec.onnx", precision="bf16")
