"""berrydet's distribution box target (``--box-bins``, GFL's distribution focal loss): the decode of a
head whose sides are distributions, the loss's targets and minimum, its start at the anchors, and a real
training run through checkpoint, fine-tuning, ONNX and the CLI's refusals."""

import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from berrydet.checkpoint import init_weights, load_checkpoint, model_from_checkpoint
from berrydet.cli import main
from berrydet.config import TrainConfig
from berrydet.detector import Detector
from berrydet.errors import DetError
from berrydet.loss import LossConfig, Targets, build_targets, dfl, dfl_targets, region_loss
from berrydet.model import YOLO, decode, dfl_distances, dfl_offset

ANCHORS5 = [[0.6, 0.6], [1.0, 1.0], [1.6, 1.6], [2.5, 2.5], [4.0, 3.0]]


def _two_bins(y: torch.Tensor, n: int, eps: float = 1e-9) -> torch.Tensor:
    """Logits whose softmax puts DFL's two weights around each distance y (..., 4): (..., 4 n)."""
    lo = y.floor().long()
    p = torch.full((*y.shape, n), eps, dtype=torch.float64)
    p.scatter_(-1, lo[..., None], (lo + 1 - y)[..., None].double())
    p.scatter_(-1, lo[..., None] + 1, (y - lo)[..., None].double())
    return p.log().reshape(*y.shape[:-1], 4 * n)


def test_a_side_is_the_expectation_of_its_distribution_from_the_cells_centre():
    n = 8
    d = torch.tensor([[0.75, 2.0, 3.25, 0.0]])
    assert torch.allclose(dfl_distances(_two_bins(d + 0.5, n)), d.double(), atol=1e-6)
    assert dfl_offset(1.0) == 0.5 and dfl_offset(2.0) == 1.5  # cells 3: a centre 1.5 cells from the cell's
    raw = torch.zeros(1, 1, 2, 3, 4 * n + 1 + 2, dtype=torch.float64)
    raw[0, 0, 1, 2, :4 * n] = _two_bins(d + 0.5, n)[0]
    boxes, obj, cls = decode(raw, torch.tensor([[1.0, 1.0]]), stride=16, box_bins=n)
    # the cell (row 1, column 2) has its centre at (2.5, 1.5) cells = (40, 24) px
    expect = torch.tensor([40 - 0.75 * 16, 24 - 2.0 * 16, 40 + 3.25 * 16, 24 + 0.0])
    assert torch.allclose(boxes[0, 5], expect.double(), atol=1e-4)
    assert obj.shape == (1, 6) and torch.allclose(cls, torch.full_like(cls, 0.5))


def test_the_targets_are_the_boxes_sides_and_the_loss_is_least_at_them():
    n = 16
    anchors = torch.tensor(ANCHORS5)
    box = torch.tensor([[20.0, 22.0, 40.0, 35.0]])  # centre (30, 28.5) px: cell (1, 1) at stride 16
    t = Targets(box, torch.tensor([1]), torch.tensor([0]), torch.tensor([False]))
    a = build_targets(t, anchors, (4, 4), 16)
    y = dfl_targets(a, 16, n)
    assert torch.allclose(y, torch.tensor([[24 - 20, 24 - 22, 40 - 24, 35 - 24]]) / 16 + 0.5)
    exact = _two_bins(y, n).float().requires_grad_(True)
    loss = dfl(exact, y)
    loss.sum().backward()
    assert exact.grad.abs().max() < 1e-5  # the softmax is the target: no gradient
    assert float(loss.detach()) < float(dfl(torch.zeros(1, 4 * n), y))
    far = dfl_targets(build_targets(Targets(torch.tensor([[0.0, 0.0, 400.0, 60.0]]), torch.tensor([0]), torch.tensor([0]),
                                            torch.tensor([False])), anchors, (4, 4), 16), 16, n)
    assert float(far.max()) == pytest.approx(n - 1 - 0.01)  # a side beyond the last bin: at it
    # in region_loss: the box term of a head that predicts the box exactly is the distribution's own
    # entropy-free minimum (CIoU 0), and without ciou the distributions are refused
    raw = torch.zeros(1, 5, 4, 4, 4 * n + 3)
    raw[a.index + (slice(0, 4 * n),)] = _two_bins(y, n).float()
    _, terms = region_loss(raw, t, anchors, cfg=LossConfig(box_loss="ciou"), stride=16, box_bins=n)
    scale = 2 - (20 / 64) * (13 / 64)  # YOLOv2's 2 - w h, the box's size over the image's
    expect = LossConfig().dfl_scale * scale * float(dfl(_two_bins(y, n).float(), y))
    assert terms["coord"] == pytest.approx(expect, abs=1e-4)
    with pytest.raises(ValueError, match="ciou"):
        region_loss(raw, t, anchors, cfg=LossConfig(box_loss="mse"), stride=16, box_bins=n)


def test_the_distributions_start_at_the_anchors():
    torch.manual_seed(0)
    for head in ("coupled", "decoupled"):
        m = YOLO("yolov2-tiny-s16", 2, ANCHORS5, width=0.25, head=head, box_bins=16).eval()
        with torch.no_grad():
            raw = m(torch.rand(2, 3, 64, 96))
        assert raw.shape == (2, 5, 4, 6, 4 * 16 + 1 + 2)
        boxes, obj, _ = decode(raw, m.anchors, m.stride, box_bins=16)
        wh = ((boxes[..., 2:] - boxes[..., :2]) / m.stride).view(2, 5, -1, 2).mean((0, 2))
        assert torch.allclose(wh, torch.tensor(ANCHORS5), atol=0.05)
        assert torch.allclose(obj, torch.full_like(obj, 0.01), atol=0.01)
    with pytest.raises(ValueError, match="box_bins"):
        YOLO("yolov2-tiny", 2, box_bins=1)


def test_box_bins_train_through_checkpoint_init_onnx_and_the_cli(tiny_dataset, tmp_path):
    from berrydet.train import train

    out, _ = tiny_dataset
    kw = dict(data=str(out), img=64, width=0.25, batch=4, workers=0, epochs=1)
    run = tmp_path / "dfl"
    train(TrainConfig(out=str(run), head="coupled", box_bins=8, **kw), progress=False, log=lambda *_: None)
    ck = load_checkpoint(run / "best.pt")
    assert ck["box_bins"] == 8 and json.loads((run / "args.json").read_text())["box_bins"] == 8
    hist = json.loads(json.dumps(ck["history"]))
    assert np.isfinite(hist[-1]["coord"]) and hist[-1]["coord"] > 0
    det = Detector.load(run / "best.pt")
    assert det.model.box_bins == 8
    frame = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    assert 0.0 <= det.max_confidence([frame])[0] <= 1.0
    x, _ = det._batch([frame])  # the oracle's maximum, boxes left undecoded, is the decoded scores' maximum
    assert torch.equal(det.confidences(x), det.forward(x)[1])
    # fine-tuning to one class: each anchor's 4 x 8 box logits and objectness kept, the class mapped by name
    fresh = YOLO(ck["model"], 1, ck["anchors"], ck["width"], box_bins=8)
    assert init_weights(fresh, ck, [ck["class_names"][1]]) == [ck["class_names"][1]]
    src = model_from_checkpoint(ck).head.weight.view(5, 35, -1)
    dst = fresh.head.weight.view(5, 34, -1)
    assert torch.equal(dst[:, :33], src[:, :33]) and torch.equal(dst[:, 33], src[:, 34])
    with pytest.raises(DetError, match="box-bins"):
        init_weights(YOLO(ck["model"], 2, ck["anchors"], ck["width"]), ck, ck["class_names"])
    with pytest.raises(DetError, match="--box-bins 8"):
        train(TrainConfig(out=str(tmp_path / "ft"), init=str(run / "best.pt"), head="coupled", **kw), progress=False,
              log=lambda *_: None)
    # a resumed run with another target is refused, naming it
    with pytest.raises(DetError, match="box_bins"):
        train(TrainConfig(out=str(run), head="coupled", resume=True, **{**kw, "epochs": 2}), progress=False,
              log=lambda *_: None)
    # the CLI: one line, exit 2, for a distribution without CIoU or of one bin; nothing written
    for bad, word in ((["--box-bins", "8", "--box-loss", "mse"], "ciou"), (["--box-bins", "1"], "at least 2")):
        res = CliRunner().invoke(main, ["train", str(out), "--out", str(tmp_path / "bad"), *bad])
        assert res.exit_code == 2 and word in res.output and "Traceback" not in res.output, res.output
        assert not (tmp_path / "bad").exists()
    pytest.importorskip("onnxruntime")
    from berrydet.export import export_onnx

    meta = export_onnx(run / "best.pt", tmp_path / "dfl.onnx")
    assert meta["box_bins"] == 8
    assert np.allclose(Detector.load(tmp_path / "dfl.onnx").max_confidence([frame]), det.max_confidence([frame]),
                       atol=1e-4)
