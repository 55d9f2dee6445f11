"""berrydet's CLI and files: one default per setting, category ids from the checkpoint, atomic writes,
figures without pyplot."""

import dataclasses
import inspect
import json
import shutil
import subprocess
import sys

import click
import cv2
import numpy as np
import pytest
import torch
from click.testing import CliRunner

from berrydet.anchors import kmeans_anchors
from berrydet.checkpoint import load_checkpoint, save_checkpoint
from berrydet.cli import main
from berrydet.config import (ANCHOR_SOURCES, CONFIGS, DEFAULT_CONFIG, MODEL_NAMES, NUM_ANCHORS, OPTIMIZERS, TrainConfig,
                             default_of)
from berrydet.errors import DetError
from berrydet.model import MODELS, YOLO

CLI_ONLY = {"out", "quiet", "nproc"}  # train options no TrainConfig field holds


def _defaults(command: str) -> dict:
    cmd = main.commands[command]
    ctx = click.Context(cmd)
    return {p.name: p.get_default(ctx) for p in cmd.params if isinstance(p, click.Option)}


def _options(command: str) -> dict[str, click.Option]:
    return {p.name: p for p in main.commands[command].params if isinstance(p, click.Option)}


def _train_config(args: list[str]) -> TrainConfig:
    """The TrainConfig ``berrydet train DATA --out RUN ARGS`` resolves (parsed by the command, not run)."""
    cmd = main.commands["train"]
    ctx = cmd.make_context("train", [".", "--out", "RUN", *args])
    given = {k: v for k, v in ctx.params.items() if k not in CLI_ONLY | {"data", "resume"}}
    return TrainConfig.named(given.pop("config") or DEFAULT_CONFIG, data=".", out="RUN", **given)


def test_train_options_are_generated_from_train_config():
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    for name, default in _defaults("train").items():
        if name in CLI_ONLY | {"resume"}:
            continue
        assert name in fields, f"--{name} has no TrainConfig field"
        assert default is None, f"--{name} has a default of its own"  # not given: the config's
        help_ = _options("train")[name].help
        assert fields[name].metadata["help"] in help_, name
    opts = _options("train")
    assert list(opts["model"].type.choices) == list(MODEL_NAMES) == list(MODELS)
    assert list(opts["optimizer"].type.choices) == list(OPTIMIZERS)
    assert list(opts["anchors"].type.choices) == list(ANCHOR_SOURCES)
    assert list(opts["config"].type.choices) == list(CONFIGS)


def test_no_flags_train_the_default_config_and_yolov2_turns_every_departure_off():
    berry = _train_config([])
    assert berry == TrainConfig(data=".", out="RUN") and berry.config == DEFAULT_CONFIG == "berry"
    assert (berry.model, berry.width, berry.epochs, berry.ema, berry.box_loss, berry.positive_iou) == \
        ("yolov2-tiny-s8", 0.5, 12, 0.999, "ciou", 0.35)
    before = _train_config(["--config", "berry-s16"])
    assert dataclasses.replace(before, model="yolov2-tiny-s8", epochs=12, head="decoupled", config="berry") == berry
    s8 = _train_config(["--config", "berry-s8"])
    assert dataclasses.replace(s8, head="decoupled", config="berry") == berry and s8.head == "coupled"
    paper = _train_config(["--config", "yolov2"])
    assert paper.config == "yolov2" and all(getattr(paper, k) == v for k, v in CONFIGS["yolov2"].items())
    assert (paper.ema, paper.positive_iou, paper.box_loss, paper.mosaic) == (0.0, 0.0, "mse", 0.0)
    one = _train_config(["--config", "yolov2", "--width", "0.5", "--no-augment"])
    assert (one.model, one.width, one.augment) == ("yolov2-tiny", 0.5, False)  # a flag overrides one field
    assert dataclasses.replace(one, width=1.0, augment=True) == paper


def test_args_json_records_the_config_and_every_field_and_resume_compares_them(tiny_dataset, tmp_path):
    from berrydet.train import train

    data, _ = tiny_dataset
    run = tmp_path / "r"
    small = dict(img=64, width=0.25, batch=4, epochs=1, workers=0, tensorboard=False)
    train(TrainConfig.named("yolov2", data=str(data), out=str(run), **small), progress=False, log=lambda *a: None)
    args = json.loads((run / "args.json").read_text())
    assert args["config"] == "yolov2" and {f.name for f in dataclasses.fields(TrainConfig)} <= set(args)
    res = CliRunner().invoke(main, ["train", str(data), "--out", str(run), "--resume", "--img", "64", "--width", "0.25",
                                    "--batch", "4", "--epochs", "2", "--workers", "0", "--quiet"])
    assert res.exit_code == 2, res.output  # the default config is not the run's: refused, naming the change
    line = res.output.strip()
    assert "\n" not in line and "config yolov2" in line and "model: 'yolov2-tiny' there, 'yolov2-tiny-s8' here" in line
    res = CliRunner().invoke(main, ["train", str(data), "--out", str(run), "--resume", "--config", "yolov2", "--img",
                                    "64", "--width", "0.25", "--batch", "4", "--epochs", "2", "--workers", "0", "--quiet",
                                    "--no-tensorboard"])
    assert res.exit_code == 0, res.output


def test_a_run_folder_from_before_the_named_configs_resumes_as_yolov2(tiny_dataset, tmp_path):
    """A checkpoint whose args have no "config" (written before it existed, with that day's defaults,
    which are the config yolov2's) resumes with --config yolov2 and is refused without it."""
    from berrydet.train import train

    data, _ = tiny_dataset
    run = tmp_path / "old"
    small = dict(img=64, width=0.25, batch=4, epochs=1, workers=0, tensorboard=False)
    train(TrainConfig.named("yolov2", data=str(data), out=str(run), **small), progress=False, log=lambda *a: None)
    c = load_checkpoint(run / "last.pt")
    c["args"].pop("config")
    torch.save(c, run / "last.pt")
    more = {**small, "epochs": 2}
    with pytest.raises(DetError, match="config yolov2 .written before the named configs.*box_loss"):
        train(TrainConfig.named("berry", data=str(data), out=str(run), resume=True, **{**more, "width": 0.25}),
              progress=False, log=lambda *a: None)
    row = train(TrainConfig.named("yolov2", data=str(data), out=str(run), resume=True, **more), progress=False,
                log=lambda *a: None)
    assert row["epoch"] == 2


def test_anchors_option_defaults_are_what_train_fits():
    d = _defaults("anchors")
    assert d["split"] == default_of(TrainConfig, "train_split")
    assert d["img"] == default_of(TrainConfig, "img")
    assert d["seed"] == default_of(TrainConfig, "seed")
    assert d["k"] == NUM_ANCHORS == inspect.signature(kmeans_anchors).parameters["k"].default


@pytest.mark.parametrize("args, name", [(["--epochs", "0"], "--epochs"), (["--batch", "0"], "--batch"),
                                        (["--workers", "-1"], "--workers"), (["--width", "0"], "--width"),
                                        (["--width", "5"], "--width")])
def test_out_of_range_options_are_usage_errors(tmp_path, args, name):
    res = CliRunner().invoke(main, ["train", str(tmp_path), "--out", str(tmp_path / "r"), *args])
    assert res.exit_code == 2, res.output
    line = res.output.strip()  # one line, like every user error
    assert line.startswith("error: ") and "\n" not in line and name in line and "Traceback" not in line
    assert not (tmp_path / "r").exists()


def _checkpoint_with_ids(path, ids):
    torch.manual_seed(0)
    save_checkpoint(path, YOLO("yolov2-tiny", 2, width=0.25).eval(), 64, ["unripe", "ripe"], ids)


def test_predict_writes_the_checkpoints_category_ids(tmp_path):
    ck = tmp_path / "det.pt"
    _checkpoint_with_ids(ck, [5, 9])
    img = tmp_path / "a.png"
    cv2.imwrite(str(img), np.random.default_rng(0).integers(0, 255, (80, 60, 3), dtype=np.uint8))
    res = CliRunner().invoke(main, ["predict", str(ck), str(img), "--out", str(tmp_path / "p"), "--conf", "0"])
    assert res.exit_code == 0, res.output
    dets = json.loads((tmp_path / "p" / "detections.json").read_text())
    assert dets and {d["category_id"] for d in dets} <= {5, 9}
    assert all(d["category_id"] == {"unripe": 5, "ripe": 9}[d["category"]] for d in dets)
    assert (tmp_path / "p" / "a_pred.png").is_file()
    res = CliRunner().invoke(main, ["predict", str(ck), str(img), "--out", str(tmp_path / "q"), "--conf", "2"])
    assert res.exit_code == 2 and "--conf" in res.output
    res = CliRunner().invoke(main, ["predict", str(ck), str(img), "--out", str(tmp_path / "t"), "--conf", "0",
                                    "--img", "64", "--tta"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "t" / "detections.json").read_text())  # detections written with --tta
    res = CliRunner().invoke(main, ["predict", str(ck), str(img), "--out", str(tmp_path / "u"), "--img", "100"])
    assert res.exit_code == 2 and "multiple of 32" in res.output and not (tmp_path / "u").exists()


@pytest.mark.slow
def test_a_model_trained_on_other_category_ids_predicts_them(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    data = tmp_path / "ids"
    shutil.copytree(out, data)
    remap = {1: 5, 2: 9}
    for f in (data / "annotations").glob("instances_*.json"):
        doc = json.loads(f.read_text())
        assert {c["id"] for c in doc["categories"]} == set(remap)
        for c in doc["categories"]:
            c["id"] = remap[c["id"]]
        for a in doc["annotations"]:
            a["category_id"] = remap[a["category_id"]]
        f.write_text(json.dumps(doc))
    r = CliRunner()
    res = r.invoke(main, ["train", str(data), "--out", str(tmp_path / "run"), "--img", "64", "--width", "0.25",
                          "--epochs", "1", "--batch", "4", "--workers", "0", "--quiet"])
    assert res.exit_code == 0, res.output
    assert load_checkpoint(tmp_path / "run" / "last.pt")["category_ids"] == [5, 9]
    imgs = sorted((data / "images" / "test").glob("*.jpg"))[:2]
    res = r.invoke(main, ["predict", str(tmp_path / "run" / "last.pt"), *map(str, imgs), "--out", str(tmp_path / "p"),
                          "--conf", "0"])
    assert res.exit_code == 0, res.output
    dets = json.loads((tmp_path / "p" / "detections.json").read_text())
    assert dets and {d["category_id"] for d in dets} <= {5, 9}


def test_checkpoints_are_written_atomically(tmp_path, monkeypatch):
    p = tmp_path / "a.pt"
    _checkpoint_with_ids(p, [1, 2])
    _checkpoint_with_ids(p, [1, 2])  # overwriting works
    before = p.read_bytes()
    assert [q.name for q in tmp_path.iterdir()] == ["a.pt"]

    def broken_save(obj, f):
        f.write(b"half a checkpoint")
        raise OSError("disk full")

    monkeypatch.setattr("berrydet.checkpoint.torch.save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        _checkpoint_with_ids(p, [1, 2])
    assert p.read_bytes() == before and [q.name for q in tmp_path.iterdir()] == ["a.pt"]


def test_figures_leave_matplotlib_alone(tmp_path):
    """Drawing imports neither pyplot nor a backend: a notebook's backend and figures are untouched."""
    code = f"""
import sys
import matplotlib
backend = dict.__getitem__(matplotlib.rcParams, "backend")
from berrydet.plots import plot_history, plot_pr
pr = {{"ious": [0.1, 0.5], "recall": [[1.0, 0.5], [0.5, 0.0]], "precision": [[0.2, 0.8], [0.1, 1.0]]}}
plot_pr(pr, {str(tmp_path / "pr.png")!r}, title="t")
row = dict(epoch=1, loss=1.0, coord=0.5, obj=0.2, noobj=0.1, cls=0.2, val_AP=0.1, val_AP50=0.2, val_ripe_AP50=0.3)
plot_history([row, dict(row, epoch=2)], {str(tmp_path / "h.png")!r})
assert "matplotlib.pyplot" not in sys.modules, "pyplot was imported"
assert dict.__getitem__(matplotlib.rcParams, "backend") is backend or \\
    dict.__getitem__(matplotlib.rcParams, "backend") == backend, "the backend changed"
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for name in ("pr.png", "h.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["h.png", "pr.png"]  # no temporary files left


def test_the_cli_module_imports_no_torch():
    """Defaults and choices come from berrydet.config, which is torch-free: ``berrydet --help`` stays quick."""
    code = "import sys, berrydet.cli; assert 'torch' not in sys.modules, sorted(m for m in sys.modules if 'torch' in m)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
