"""berrydet's box-quality departures (neighbour cells with centre offsets that reach them, BCE
objectness, the stride-8 model), the training's arithmetic (--precision) and the augmentation's lookup
tables (real torch, real training runs on a tiny rendered dataset)."""

import json

import cv2
import numpy as np
import pytest
import torch

from berrydet.checkpoint import load_checkpoint
from berrydet.config import TrainConfig
from berrydet.data import Augment, _augment
from berrydet.detector import Detector
from berrydet.device import autocast_dtype, native_bf16
from berrydet.errors import DetError
from berrydet.loss import LossConfig, Targets, build_targets, region_loss
from berrydet.model import YOLO, cell_offset, decode, postprocess

ANCHORS = torch.tensor([[1.0, 1.0], [2.0, 2.0]])


def test_three_cells_add_the_neighbours_nearest_the_centre_and_none_past_the_edge():
    # centres (in 16 px cells): (1.25, 1.75) -> left and below; (3.9, 0.2) -> right is past the 4-cell
    # edge, above is past the edge too: only its own cell
    boxes = torch.tensor([[12.0, 20.0, 28.0, 36.0], [54.4, -4.8, 70.4, 11.2]])
    t = Targets(boxes, torch.tensor([0, 1]), torch.tensor([0, 0]), torch.tensor([False, False]))
    one = build_targets(t, ANCHORS, (4, 4), stride=16)
    three = build_targets(t, ANCHORS, (4, 4), stride=16, cells=3)
    assert list(zip(one.row.tolist(), one.col.tolist())) == [(1, 1), (0, 3)]
    assert list(zip(three.row.tolist(), three.col.tolist())) == [(1, 1), (0, 3), (1, 0), (2, 1)]
    assert three.classes.tolist() == [0, 1, 0, 0] and torch.equal(three.boxes[2:], boxes[[0, 0]])
    assert torch.allclose(three.tx, torch.tensor([0.25, 0.9, 1.25, 0.25])) and three.tx.min() > -0.5
    assert torch.allclose(three.ty, torch.tensor([0.75, 0.2, 0.75, -0.25]))


def test_centre_offsets_at_xy_scale_2_reach_half_a_cell_beyond_and_decode_a_neighbours_box():
    t = torch.tensor([-30.0, 0.0, 30.0])
    assert torch.equal(cell_offset(t), torch.sigmoid(t))
    assert torch.allclose(cell_offset(t, 2.0), torch.tensor([-0.5, 0.5, 1.5]))
    box = torch.tensor([[12.0, 20.0, 28.0, 36.0]])
    a = build_targets(Targets(box, torch.tensor([1]), torch.tensor([0]), torch.tensor([False])), ANCHORS, (4, 4),
                      stride=16, cells=3)
    raw = torch.zeros(1, 2, 4, 4, 7)
    raw[..., 4] = -20.0
    k = 2  # the left neighbour: offset 1.25 cells, beyond its own cell
    inv = lambda v: torch.logit((v + 0.5) / 2)  # noqa: E731
    raw[0, a.anchor[k], a.row[k], a.col[k], :5] = torch.stack([inv(a.tx[k]), inv(a.ty[k]), a.tw[k], a.th[k],
                                                               torch.tensor(20.0)])
    raw[0, a.anchor[k], a.row[k], a.col[k], 6] = 10.0
    det = postprocess(*decode(raw, ANCHORS, 16, xy_scale=2.0), conf_thresh=0.5)[0]
    assert torch.allclose(det.boxes, box, atol=1e-3) and det.classes.tolist() == [1]
    with pytest.raises(ValueError, match="xy_scale"):
        region_loss(raw, Targets(box, torch.tensor([1]), torch.tensor([0]), torch.tensor([False])), ANCHORS,
                    cfg=LossConfig(cells=3), stride=16, xy_scale=1.0)


@pytest.mark.parametrize("cfg", [LossConfig(cells=3, box_loss="ciou", positive_iou=0.35), LossConfig(cells=3),
                                 LossConfig(obj_loss="bce", box_loss="ciou"), LossConfig(obj_loss="qfl", box_loss="ciou")])
def test_the_box_quality_departures_learn_a_fixed_batch(cfg):
    torch.manual_seed(0)
    m = YOLO("yolov2-tiny-s16", 2, [[0.6, 0.6], [1.0, 1.0], [1.6, 1.6], [2.5, 2.5], [4.0, 3.0]], width=0.25,
             xy_scale=2.0 if cfg.cells == 3 else 1.0)
    x = torch.rand(2, 3, 96, 96)
    t = Targets(torch.tensor([[10.0, 10.0, 30.0, 28.0], [50.0, 40.0, 62.0, 54.0], [20.0, 60.0, 60.0, 90.0]]),
                torch.tensor([0, 1, 1]), torch.tensor([0, 0, 1]), torch.tensor([False, False, False]))
    opt = torch.optim.Adam(m.parameters(), 1e-3)
    first = None
    for _ in range(40):
        loss, terms = region_loss(m(x), t, m.anchors, seen=10**6, cfg=cfg, stride=m.stride, xy_scale=m.xy_scale)
        first = first if first is not None else terms
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert terms["coord"] < 0.7 * first["coord"] and terms["obj"] + terms["noobj"] < first["obj"] + first["noobj"]


def test_bce_objectness_is_the_cross_entropy_to_the_same_targets():
    raw = torch.zeros(1, 2, 2, 2, 7)
    raw[..., 4] = -3.0
    t = Targets(torch.tensor([[0.0, 0.0, 16.0, 16.0]]), torch.tensor([0]), torch.tensor([0]), torch.tensor([False]))
    _, mse = region_loss(raw, t, ANCHORS, cfg=LossConfig(), stride=16)
    _, bce = region_loss(raw, t, ANCHORS, cfg=LossConfig(obj_loss="bce"), stride=16)
    p = torch.sigmoid(torch.tensor(-3.0))
    # 7 negatives (no prediction overlaps the box by IoU > 0.6: sizes exp(0) anchors at offset 0.5 cells)
    assert mse["noobj"] == pytest.approx(7 * float(p) ** 2, rel=1e-5)
    assert bce["noobj"] == pytest.approx(7 * -float(torch.log(1 - p)), rel=1e-5)
    assert bce["coord"] == mse["coord"] and bce["cls"] == mse["cls"]
    _, qfl = region_loss(raw, t, ANCHORS, cfg=LossConfig(obj_loss="qfl"), stride=16)
    assert qfl["noobj"] == pytest.approx(7 * -float(torch.log(1 - p)) * float(p) ** 2, rel=1e-5)  # weighted by p^2
    assert qfl["obj"] < bce["obj"] and qfl["coord"] == mse["coord"]


def test_close_mosaic_turns_mosaics_off_for_the_last_epochs():
    from berrydet.train import mosaic_share

    cfg = TrainConfig(data="d", out="o", epochs=5, mosaic=0.5, close_mosaic=2)
    assert [mosaic_share(cfg, e) for e in range(5)] == [0.5, 0.5, 0.5, 0.0, 0.0]
    assert [mosaic_share(TrainConfig(data="d", out="o", epochs=3, mosaic=0.5), e) for e in range(3)] == [0.5] * 3


def test_the_scale_jitter_is_a_setting_with_its_schedule():
    """--scale-jitter j rescales each training image by U(1 - j, 1 + j) (the default 0.25: the rescale
    every earlier run had, the same Augment); --close-scale N turns it off for the last N epochs."""
    from berrydet.train import epoch_augment

    assert epoch_augment(TrainConfig(data="d", out="o"), 0) == Augment()
    cfg = TrainConfig(data="d", out="o", epochs=4, scale_jitter=0.5, close_scale=1, mosaic=0.25, close_mosaic=2)
    assert [epoch_augment(cfg, e).scale for e in range(4)] == [(0.5, 1.5)] * 3 + [(1.0, 1.0)]
    assert [epoch_augment(cfg, e).mosaic for e in range(4)] == [0.25, 0.25, 0.0, 0.0]
    img = np.full((64, 64, 3), 100, np.uint8)
    t = np.array([[16.0, 16.0, 48.0, 40.0, 1.0, 0.0]], np.float32)
    sides = []
    for seed in range(40):  # no translation or flip: a box's width is 32 times the drawn scale
        aug = Augment(scale=(0.5, 1.5), translate=0.0, flip=0.0, min_visible=0.0)
        _, moved = _augment(img, t, aug, np.random.default_rng(seed))
        sides.append(float(moved[0, 2] - moved[0, 0]) / 32)
    assert 0.5 <= min(sides) < 0.7 and 1.3 < max(sides) <= 1.5
    _, still = _augment(img, t, Augment(scale=(1.0, 1.0), translate=0.0, flip=0.0), np.random.default_rng(0))
    assert np.allclose(still[0, :4], t[0, :4])
    with pytest.raises(DetError, match="scale_jitter|scale-jitter"):
        TrainConfig(data="d", out="o", scale_jitter=1.0)


@pytest.mark.parametrize("size", [(96, 96), (128, 64)])
def test_the_stride_8_model_predicts_on_8_px_cells(size):
    m = YOLO("yolov2-tiny-s8", 2, width=0.25).eval()
    assert m.stride == 8
    with torch.no_grad():
        raw = m(torch.rand(1, 3, *size))
    assert raw.shape == (1, 5, size[0] // 8, size[1] // 8, 7)
    n = lambda name: sum(p.numel() for p in YOLO(name, 2, width=0.5).parameters())  # noqa: E731
    assert n("yolov2-tiny-s16") < n("yolov2-tiny-s8") < 1.1 * n("yolov2-tiny-s16")


def test_precision_resolves_per_device_and_fp16_needs_cuda():
    cpu = torch.device("cpu")
    assert autocast_dtype(cpu, "fp32") is None and autocast_dtype(cpu, "bf16") == torch.bfloat16
    assert autocast_dtype(cpu, "auto") == (torch.bfloat16 if native_bf16() else None)
    assert autocast_dtype(torch.device("cuda"), "auto") == torch.float16
    with pytest.raises(DetError, match="fp16 needs a CUDA device"):
        autocast_dtype(cpu, "fp16")


def test_hsv_jitter_by_lookup_tables_is_the_float_formula():
    """The lookup tables give, pixel for pixel, the float HSV formula YOLOv2's jitter is written as."""
    rng_img = np.random.default_rng(5)
    img = rng_img.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    aug = Augment(flip=0.0, scale=(1.0, 1.0), translate=0.0)
    for seed in range(5):
        got, _ = _augment(img, np.zeros((0, 6), np.float32), aug, np.random.default_rng(seed))
        rng = np.random.default_rng(seed)
        rng.uniform(1.0, 1.0), rng.uniform(-0.0, 0.0, 2), rng.random()  # the geometry's draws
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV).astype(np.float32)
        hsv[..., 0] = (hsv[..., 0] + rng.uniform(-aug.hue, aug.hue) * 180.0) % 180.0
        for ch, r in ((1, aug.saturation), (2, aug.exposure)):
            hsv[..., ch] = np.clip(hsv[..., ch] * np.exp(rng.uniform(-np.log(r), np.log(r))), 0, 255)
        assert np.array_equal(got, cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB))


def test_training_with_three_cells_and_bf16_keeps_xy_scale_through_checkpoint_onnx_and_init(tiny_dataset, tmp_path):
    from berrydet.train import train

    out, _ = tiny_dataset
    kw = dict(data=str(out), img=64, width=0.25, batch=4, workers=0, epochs=1)
    train(TrainConfig(out=str(tmp_path / "c3"), cells=3, obj_loss="bce", precision="bf16", **kw), progress=False,
          log=lambda *_: None)
    ck = load_checkpoint(tmp_path / "c3" / "best.pt")
    args = json.loads((tmp_path / "c3" / "args.json").read_text())
    assert ck["xy_scale"] == 2.0 and args["cells"] == 3 and args["autocast"] == "bfloat16"
    det = Detector.load(tmp_path / "c3" / "best.pt")
    assert det.model.xy_scale == 2.0
    frame = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    pytest.importorskip("onnxruntime")
    from berrydet.export import export_onnx

    export_onnx(tmp_path / "c3" / "best.pt", tmp_path / "c3.onnx")
    onnx = Detector.load(tmp_path / "c3.onnx")
    assert np.allclose(onnx.max_confidence([frame]), det.max_confidence([frame]), atol=1e-4)
    with pytest.raises(DetError, match="--cells"):  # fine-tuning keeps the decoding it was trained with
        train(TrainConfig(out=str(tmp_path / "ft"), init=str(tmp_path / "c3" / "best.pt"), **kw), progress=False,
              log=lambda *_: None)


def test_a_detector_under_bf16_autocast_gives_the_fp32_confidences_to_bf16_rounding():
    torch.manual_seed(0)
    m = YOLO("yolov2-tiny-s8", 2, width=0.25)
    frames = list(np.random.default_rng(1).integers(0, 255, (2, 64, 64, 3), dtype=np.uint8))
    fp32 = Detector(m, 64, ["unripe", "ripe"], device="cpu")
    bf16 = Detector(m, 64, ["unripe", "ripe"], device="cpu", precision="bf16")
    assert fp32.autocast is None and bf16.autocast == torch.bfloat16 and bf16.at_size(96).precision == "bf16"
    a, b = fp32.max_confidence(frames), bf16.max_confidence(frames)
    assert b.dtype == np.float64 and np.allclose(a, b, rtol=0.05) and not np.array_equal(a, b)
    boxes = bf16.forward(bf16._batch(frames)[0])[0]
    assert boxes.dtype == torch.float32
    with pytest.raises(DetError, match="fp16 needs a CUDA device"):
        Detector(m, 64, ["unripe", "ripe"], device="cpu", precision="fp16")
