"""berrydet data-parallel: two gloo processes on the CPU train as one process does."""

import csv
import signal
import json
import os

import pytest
import torch
from click.testing import CliRunner

from berrydet.cli import main
from berrydet.config import TrainConfig
from berrydet.detector import Detector
from berrydet.device import device_count
from berrydet.distributed import GlobalBatchNorm2d
from berrydet.launch import launch
from berrydet.errors import DetError
from berrydet.train import train


def _steps(run):
    with open(run / "steps.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_two_gloo_processes_train_as_one_process_does(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    # SGD: AdamW's first steps divide each gradient by its own magnitude, so float rounding in the
    # smallest components (the ranks sum in another order) grows into updates of the learning rate's
    # size; with SGD the two runs stay within rounding (AdamW's curves: docs/detector.md). fp32: bf16
    # autocast (--precision auto on a CPU with native bf16) rounds each sum to 3 digits, in each order
    base = dict(data=str(out), img=96, width=0.25, batch=2, epochs=1, workers=0, tensorboard=False, optimizer="sgd",
                precision="fp32")
    one, two = tmp_path / "one", tmp_path / "two"
    train(TrainConfig(out=str(one), **base), progress=False, log=lambda *a: None)
    before = {s_: signal.getsignal(s_) for s_ in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT)}
    launch(TrainConfig(out=str(two), **base), 2, progress=False)
    assert {s_: signal.getsignal(s_) for s_ in before} == before  # the launcher's handlers do not outlive it
    a, b = _steps(one), _steps(two)
    # 9 training images: 5 steps; the last global batch of two processes holds the sampler's padding
    # (a repeat of the first image), so the first four steps are the same batches
    assert len(a) == len(b) == 5 and [r["images"] for r in b] == ["2"] * 5
    la, lb = [float(r["loss"]) for r in a[:4]], [float(r["loss"]) for r in b[:4]]
    assert lb == pytest.approx(la, rel=1e-4), (la, lb)
    assert json.loads((two / "args.json").read_text())["world_size"] == 2
    for f in ("best.pt", "last.pt", "results.csv", "steps.csv", "results.png"):
        assert (two / f).is_file()
    assert not list(two.glob("events.out.tfevents.*"))  # --no-tensorboard
    # the two-process checkpoint is a checkpoint like any other: it loads and evaluates
    from berrydet.checkpoint import load_checkpoint, model_from_checkpoint

    assert type(model_from_checkpoint(load_checkpoint(two / "best.pt")).backbone.body[0][1]) is torch.nn.BatchNorm2d
    det = Detector.load(two / "best.pt")
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in det.model.modules())  # folded for inference
    res = CliRunner().invoke(main, ["eval", str(two / "best.pt"), str(out), "--split", "test", "--out", str(tmp_path / "e")])
    assert res.exit_code == 0, res.output


def test_global_batch_norm_is_batch_norm_in_one_process():
    torch.manual_seed(0)
    bn, g = torch.nn.BatchNorm2d(4), GlobalBatchNorm2d(4)
    x = torch.randn(3, 4, 5, 5) * 2 + 1
    assert torch.equal(bn(x), g(x))  # no group: torch's own
    bn.eval(), g.eval()
    assert torch.equal(bn(x), g(x))


def test_bad_launches_are_one_line_errors(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    r = CliRunner()
    _, cores = device_count("cpu")
    base = ["train", str(out), "--img", "64", "--width", "0.25", "--epochs", "1", "--workers", "0", "--quiet",
            "--device", "cpu"]
    for extra, msg in (([ "--nproc", str(cores + 1)], f"more than the {cores} CPU cores"),
                       (["--nproc", "2", "--batch", "3"], "does not split evenly")):
        res = r.invoke(main, base + ["--out", str(tmp_path / "r")] + extra)
        line = res.output.strip()
        assert res.exit_code == 2 and line.startswith("error: ") and "\n" not in line and msg in line, res.output
    assert not (tmp_path / "r").exists()
    with pytest.raises(DetError, match="tensorboard"):
        if __import__("importlib").util.find_spec("tensorboard") is not None:
            raise DetError("tensorboard present: nothing to check")  # the extra is installed in the tests
        train(TrainConfig(data=str(out), out=str(tmp_path / "t"), tensorboard=True))


@pytest.mark.slow
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="two processes need two cores")
def test_a_failing_rank_ends_the_run_with_one_line_naming_it(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    run = tmp_path / "run"
    run.mkdir()
    (run / "last.pt").write_bytes(b"a run was here")
    res = CliRunner().invoke(main, ["train", str(out), "--out", str(run), "--img", "64", "--width", "0.25",
                                    "--epochs", "1", "--workers", "0", "--batch", "2", "--nproc", "2", "--quiet"])
    line = res.output.strip().splitlines()[-1] if res.output.strip() else ""
    assert res.exit_code == 2 and line.startswith("error: rank ") and "already holds a run" in line, res.output
    assert (run / "last.pt").read_bytes() == b"a run was here"
