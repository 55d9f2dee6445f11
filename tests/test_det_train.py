"""berrydet end to end on a tiny berrydata dataset: overfitting, checkpoints, CLI, oracle."""

import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from torchvision.ops import box_iou

from berrydet.checkpoint import load_checkpoint, save_checkpoint
from berrydet.cli import main
from berrydet.data import CocoDetection, collate, resolve_split
from berrydet.detector import Detector
from berrydet.errors import DetError
from berrydet.evaluate import predict_dataset
from berrydet.loss import region_loss
from berrydet.model import YOLO, decode, postprocess


@pytest.mark.slow
@pytest.mark.parametrize("name", ["yolov2-tiny", "yolov2-tiny-s16"])
def test_overfitting_a_handful_of_images_finds_their_boxes(tiny_dataset, name):
    out, _ = tiny_dataset
    ds = CocoDetection(*resolve_split(out, "train"), img_size=256)  # the 160 px images, upsampled: berries of 8-30 px
    idx = [i for i in range(len(ds)) if (ds.targets[i][:, 5] == 0).sum() >= 1][:4]
    x, tg, _ = collate([ds[i] for i in idx])
    torch.manual_seed(0)
    from berrydet.anchors import kmeans_anchors

    stride = 16 if name.endswith("-s16") else 32
    m = YOLO(name, 2, kmeans_anchors(ds.box_sizes(), 5, stride=stride).tolist(), 0.5)
    assert m.stride == stride
    opt = torch.optim.AdamW(m.parameters(), 2e-3, weight_decay=0.0)
    for _ in range(300):  # at 200, yolov2-tiny's loss spiked with AVX-512's kernels (14 of 20 found; 20 at 300)
        loss, _ = region_loss(m(x), tg, m.anchors, seen=10**6, stride=m.stride)
        opt.zero_grad()
        loss.backward()
        opt.step()
    m.eval()
    with torch.no_grad():
        dets = postprocess(*decode(m(x), m.anchors, m.stride), conf_thresh=0.3)
    found = total = 0
    for k, d in enumerate(dets):
        gt = tg.boxes[(tg.batch_index == k) & ~tg.crowd]
        total += len(gt)
        if len(d.boxes) and len(gt):
            found += int((box_iou(gt, d.boxes).max(1).values > 0.5).sum())
    assert total >= 4 and found >= 0.8 * total


def test_checkpoint_round_trip_and_corrupt_files(tmp_path):
    torch.manual_seed(0)
    m = YOLO("yolov2-tiny", 2, width=0.25).eval()
    p = tmp_path / "a.pt"
    save_checkpoint(p, m, 96, ["unripe", "ripe"], [1, 2], epoch=3)
    ck = load_checkpoint(p)
    assert ck["model"] == "yolov2-tiny" and ck["img_size"] == 96 and ck["class_names"] == ["unripe", "ripe"]
    det = Detector.load(p)
    img = np.random.default_rng(0).integers(0, 255, (120, 90, 3), dtype=np.uint8)
    with torch.no_grad():
        a = det.max_confidence([img, img[:50]])
        assert a.shape == (2,) and np.all((a >= 0) & (a <= 1))
        # alone or in a batch of two: the same image, the same answer up to float32 convolution
        # rounding (the batched kernels may sum in another order)
        assert det.max_confidence(img)[0] == pytest.approx(a[0], rel=1e-4, abs=1e-7)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(DetError, match="not a readable"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"hello": torch.zeros(1)}, tmp_path / "foreign.pt")
    with pytest.raises(DetError, match="not a berrydet checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    raw = p.read_bytes()
    (tmp_path / "cut.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DetError):
        load_checkpoint(tmp_path / "cut.pt")
    with pytest.raises(DetError, match="uint8 HWC RGB"):
        det.max_confidence([img.astype(np.float32)])


@pytest.mark.slow
def test_cli_train_resume_eval_predict_anchors(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    run = tmp_path / "run"
    r = CliRunner()
    base = ["train", str(out), "--out", str(run), "--img", "128", "--width", "0.25", "--batch", "4", "--workers", "0",
            "--quiet"]
    args = base + ["--epochs", "1"]
    res = r.invoke(main, args)
    assert res.exit_code == 0, res.output
    for f in ("best.pt", "last.pt", "results.csv", "results.png", "args.json"):
        assert (run / f).is_file()
    res = r.invoke(main, args)
    assert res.exit_code == 2 and "--resume" in res.output
    res = r.invoke(main, base + ["--epochs", "2", "--resume"])
    assert res.exit_code == 0, res.output
    rows = (run / "results.csv").read_text().strip().splitlines()
    assert len(rows) == 3 and rows[0].startswith("epoch,lr,loss")
    ev = tmp_path / "eval"
    res = r.invoke(main, ["eval", str(run / "best.pt"), str(out), "--split", "test", "--out", str(ev)])
    assert res.exit_code == 0, res.output
    m = json.loads((ev / "metrics.json").read_text())
    assert {"AP", "AP50", "AP75", "per_class", "operating_point", "pr_curve"} <= set(m)
    assert len(m["pr_curve"]["ious"]) == 9 and len(m["pr_curve"]["confidences"]) == 100
    assert (ev / "pr_curve.png").is_file() and (ev / "pr_curve.csv").read_text().startswith("iou,confidence")
    img = next((out / "images" / "test").glob("*.jpg"))
    pr = tmp_path / "pred"
    res = r.invoke(main, ["predict", str(run / "last.pt"), str(img), "--out", str(pr), "--conf", "0.001"])
    assert res.exit_code == 0, res.output
    assert (pr / (img.stem + "_pred.png")).is_file() and isinstance(json.loads((pr / "detections.json").read_text()), list)
    res = r.invoke(main, ["anchors", str(out), "--img", "160"])
    assert res.exit_code == 0 and "mean best IoU" in res.output


def test_cli_errors_are_one_line(tmp_path, tiny_dataset):
    out, _ = tiny_dataset
    r = CliRunner()
    for args, msg in ((["train", str(out), "--out", str(tmp_path / "r"), "--img", "100"], "--img"),
                      (["train", str(out), "--out", str(tmp_path / "r"), "--lr", "50"], "--lr"),
                      (["eval", str(tmp_path / "nope.pt"), str(out), "--out", str(tmp_path / "e")], "checkpoint not found"),
                      (["train", str(tmp_path), "--out", str(tmp_path / "r")], "has no split")):
        res = r.invoke(main, args)
        assert res.exit_code == 2, res.output
        assert res.output.startswith("error: ") and msg in res.output


@pytest.mark.slow
def test_an_image_missing_in_a_loader_worker_is_a_one_line_error(tmp_path, tiny_dataset):
    import shutil
    import subprocess
    import sys

    out, _ = tiny_dataset
    ds = tmp_path / "ds"
    shutil.copytree(out, ds)
    victim = sorted((ds / "images" / "train").iterdir())[0]
    victim.unlink()
    res = subprocess.run([sys.executable, "-m", "berrydet", "train", str(ds), "--out", str(tmp_path / "r"), "--img", "64",
                          "--width", "0.25", "--epochs", "1", "--batch", "2", "--workers", "1", "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    errors = [line for line in res.stderr.splitlines() if line.startswith("error: ")]
    assert errors == [f"error: cannot read image {victim}"], res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "r" / "last.pt").exists()


@pytest.mark.slow
def test_multiscale_sgd_training_runs_and_records_its_epochs(tiny_dataset, tmp_path):
    from berrydet.train import TrainConfig, train

    out, _ = tiny_dataset
    row = train(TrainConfig(data=str(out), out=str(tmp_path / "ms"), img=128, width=0.25, epochs=2, batch=4,
                            workers=1, optimizer="sgd", multiscale=True, anchors="voc"), progress=False,
                log=lambda *_: None)
    assert row["epoch"] == 2 and np.isfinite(row["loss"])
    ck = load_checkpoint(tmp_path / "ms" / "last.pt")
    assert ck["args"]["multiscale"] is True and ck["epoch"] == 1 and len(ck["history"]) == 2


@pytest.mark.slow
def test_training_is_seeded_by_its_config_alone_and_leaves_the_callers_rng_alone(tiny_dataset, tmp_path, monkeypatch):
    from berrydet.train import TrainConfig, train

    out, _ = tiny_dataset
    runs = []
    for k, caller_seed in enumerate((1, 2)):  # the caller's own random state differs between the runs
        torch.manual_seed(caller_seed)
        np.random.seed(caller_seed)
        torch_state, np_state = torch.get_rng_state(), np.random.get_state()
        (tmp_path / f"r{k}").mkdir()
        monkeypatch.chdir(tmp_path / f"r{k}")  # the same command in two folders (a run folder's paths are relative)
        train(TrainConfig(data=str(out), out="run", img=64, width=0.25, epochs=1, batch=4,
                          workers=0, seed=3), progress=False, log=lambda *_: None)
        assert torch.equal(torch.get_rng_state(), torch_state)
        after = np.random.get_state()
        assert after[0] == np_state[0] and np.array_equal(after[1], np_state[1]) and after[2:] == np_state[2:]
        runs.append(load_checkpoint(tmp_path / f"r{k}" / "run" / "last.pt"))
    # best.pt, which leaves out the wall times, is the same file byte for byte (the oracle's SHA-256)
    assert (tmp_path / "r0" / "run" / "best.pt").read_bytes() == (tmp_path / "r1" / "run" / "best.pt").read_bytes()
    assert all("train_s" not in row for row in load_checkpoint(tmp_path / "r0" / "run" / "best.pt")["history"])
    det = Detector.load(tmp_path / "r0" / "run" / "last.pt")
    state = torch.get_rng_state()
    assert predict_dataset(det.model, CocoDetection(*resolve_split(out, "val"), img_size=64), det.device) is not None
    assert torch.equal(torch.get_rng_state(), state)  # evaluation draws from no global RNG either
    a, b = runs
    assert a["anchors"] == b["anchors"] and set(a["state_dict"]) == set(b["state_dict"])
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    strip = lambda h: [{k: v for k, v in row.items() if k not in ("train_s", "img_s")} for row in h]  # noqa: E731
    assert strip(a["history"]) == strip(b["history"])


def test_tensorboard_holds_the_scalars_of_results_csv(tiny_dataset, tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from berrydet.train import TrainConfig, train

    out, _ = tiny_dataset
    run = tmp_path / "run"
    train(TrainConfig(data=str(out), out=str(run), img=64, width=0.25, batch=4, epochs=2, workers=0),
          progress=False, log=lambda *a: None)
    assert list(run.glob("events.out.tfevents.*"))
    ea = EventAccumulator(str(run))
    ea.Reload()
    rows = list(__import__("csv").DictReader(open(run / "results.csv")))
    steps = list(__import__("csv").DictReader(open(run / "steps.csv")))
    for tag, col in (("train/loss", "loss"), ("val/AP50", "val_AP50"), ("train/lr", "lr"), ("train/img_s", "img_s")):
        got = [e.value for e in ea.Scalars(tag)]
        assert got == pytest.approx([float(r[col]) for r in rows], rel=1e-5), tag
    assert [e.value for e in ea.Scalars("train/step_loss")] == pytest.approx([float(s["loss"]) for s in steps], rel=1e-5)
    assert [int(s["step"]) for s in steps] == list(range(1, len(steps) + 1))


def test_a_cut_and_resumed_training_writes_the_best_checkpoint_of_one_run_in_one_go(tiny_dataset, tmp_path, monkeypatch):
    """best.pt's SHA-256 names an oracle across machines (berryrl reproduce), so a training cut after an epoch
    and resumed must write the same bytes as the same training run in one go."""
    import hashlib
    import shutil

    import berrydet.train as T
    from berrydet.config import CONFIGS, TrainConfig

    out, _ = tiny_dataset
    calls = []

    def rising(ann, preds):  # a tiny training's AP stays 0: every epoch is made a new best, so best.pt is
        calls.append(1)      # written after the resume too (the training itself is real)
        return {"AP": 0.1 * len(calls), "AP50": 0.2 * len(calls), "per_class": {"ripe": {"AP50": 0.3 * len(calls)}}}

    monkeypatch.setattr(T, "coco_metrics", rising)

    class Cut(Exception):
        pass

    def cut_after_epoch_2(msg):
        if msg.startswith("epoch 2/"):
            raise Cut

    cfg = dict(CONFIGS["yolov2"], config="yolov2", data=str(out), out=str(tmp_path / "run"), img=64, width=0.25,
               epochs=3, batch=4, workers=0, seed=0, tensorboard=False)
    T.train(TrainConfig(**cfg), progress=False, log=lambda *_: None)
    shutil.move(tmp_path / "run", tmp_path / "one-go")  # the same --out, so that args are the same
    calls.clear()
    with pytest.raises(Cut):
        T.train(TrainConfig(**cfg), progress=False, log=cut_after_epoch_2)
    T.train(TrainConfig(**cfg, resume=True), progress=False, log=lambda *_: None)
    ck = load_checkpoint(tmp_path / "run" / "best.pt")
    assert ck["epoch"] == 2 and not ck["args"]["resume"]
    digest = [hashlib.sha256((tmp_path / d / "best.pt").read_bytes()).hexdigest() for d in ("one-go", "run")]
    assert digest[0] == digest[1]
