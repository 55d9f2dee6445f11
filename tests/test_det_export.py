"""berrydet's ONNX export and its onnxruntime detector, on real rendered frames."""

import io
import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from berrydet.checkpoint import save_checkpoint
from berrydet.cli import main
from berrydet.detector import Detector
from berrydet.errors import DetError
from berrydet.model import YOLO

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

from berrydet.export import OUTPUTS, OnnxDetector, export_onnx, read_metadata  # noqa: E402


def _checkpoint(path, img=128, ids=(1, 2)):
    """A yolov2-tiny x0.25 with random weights and batch-norm statistics far from the identity, so
    that its outputs span a range a trained model's do (a fresh model's are all near zero)."""
    torch.manual_seed(0)
    m = YOLO("yolov2-tiny", 2, width=0.25)
    with torch.no_grad():
        for name, p in m.named_parameters():
            p.normal_(0, 0.3 if "head" in name else 0.15)
        for mod in m.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.running_mean.normal_(0, 0.2)
                mod.running_var.uniform_(0.5, 2.0)
    save_checkpoint(path, m.eval(), img, ["unripe", "ripe"], list(ids))
    return m.eval()


def _frames(tiny_dataset, n=4):
    import cv2

    out, _ = tiny_dataset
    files = sorted((out / "images" / "train").glob("*.jpg"))[:n]
    return [cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2RGB) for f in files]


def test_the_export_gives_torchs_outputs_on_real_frames(tiny_dataset, tmp_path):
    ck = tmp_path / "det.pt"
    model = _checkpoint(ck)
    frames = _frames(tiny_dataset)
    ref = Detector(model, 128, ["unripe", "ripe"], device="cpu")
    for dynamic in (False, True):
        f = tmp_path / f"det{int(dynamic)}.onnx"
        meta = export_onnx(ck, f, dynamic_batch=dynamic)
        assert meta["img_size"] == 128 and meta["class_names"] == ["unripe", "ripe"] and meta["category_ids"] == [1, 2]
        det = Detector.load(f)
        assert isinstance(det, OnnxDetector) and det.img_size == 128 and det.category_ids == [1, 2]
        x, _ = det._batch(frames)
        with torch.no_grad():
            raw = model(x)
        got = det.run(x)
        assert set(got) == set(OUTPUTS) and got["raw"].shape == tuple(raw.shape)
        assert float(raw.abs().max()) > 1.0  # outputs of a trained model's range, not all near zero
        np.testing.assert_allclose(got["raw"], raw.numpy(), atol=1e-4, rtol=0)
        np.testing.assert_allclose(det.max_confidence(frames), ref.max_confidence(frames), atol=1e-4, rtol=0)
        for a, b in zip(det.detect(frames, conf_thresh=0.05), ref.detect(frames, conf_thresh=0.05)):
            assert len(a.scores) == len(b.scores) and torch.equal(a.classes, b.classes)
            assert torch.allclose(a.boxes, b.boxes, atol=1e-2) and torch.allclose(a.scores, b.scores, atol=1e-4)
    # a fixed-batch export runs a batch of any size one frame at a time; the same answers
    assert Detector.load(tmp_path / "det0.onnx").max_batch == 1
    assert Detector.load(tmp_path / "det1.onnx").max_batch is None
    # test-time augmentation runs the mirror through the graph as through the checkpoint
    tta = Detector(model, 128, ["unripe", "ripe"], device="cpu", tta=True)
    for f in ("det0.onnx", "det1.onnx"):
        np.testing.assert_allclose(Detector.load(tmp_path / f, tta=True).max_confidence(frames),
                                   tta.max_confidence(frames), atol=1e-4, rtol=0)


def test_an_export_evaluates_and_rewards_like_its_checkpoint(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    ck = tmp_path / "det.pt"
    _checkpoint(ck, img=160)
    onnx_file = tmp_path / "det.onnx"
    r = CliRunner()
    res = r.invoke(main, ["export", str(ck), "--out", str(onnx_file), "--dynamic-batch"])
    assert res.exit_code == 0, res.output
    metrics = []
    for model in (ck, onnx_file):
        ev = tmp_path / f"eval-{model.suffix[1:]}"
        res = r.invoke(main, ["eval", str(model), str(out), "--split", "train", "--out", str(ev)])
        assert res.exit_code == 0, res.output
        metrics.append(json.loads((ev / "metrics.json").read_text()))
    a, b = metrics
    for k in ("AP", "AP50", "AP75"):
        assert b[k] == pytest.approx(a[k], abs=1e-3)
    # the berryrl oracle takes the file as it takes a checkpoint
    from berryrl.env import DetectorOracle, ViewpointEnv

    seen = []
    for model in (ck, onnx_file):
        oracle = DetectorOracle(str(model))
        assert oracle.render_size == 160
        env = ViewpointEnv(oracle=oracle, image_size=32)
        env.reset(seed=0)
        steps = [env.step(np.array(a, np.float32)) for a in ((0.0, 0.0), (0.5, -0.3), (-0.2, 0.4))]
        seen.append([(r, info["confidence"]) for _, r, _, _, info in steps])
        env.close()
    for (r1, c1), (r2, c2) in zip(*seen):
        assert r1 == r2 and c1 == pytest.approx(c2, abs=1e-4)
    with pytest.raises(DetError, match="exported at 160 px"):
        DetectorOracle(str(onnx_file), input_size=128)


def test_bad_exports_and_files_are_one_line_errors(tmp_path):
    r = CliRunner()
    (tmp_path / "junk.pt").write_bytes(b"nothing")
    torch.save({"hello": 1}, tmp_path / "foreign.pt")
    for args, msg in ((["export", str(tmp_path / "junk.pt"), "--out", str(tmp_path / "a.onnx")], "not a readable"),
                      (["export", str(tmp_path / "foreign.pt"), "--out", str(tmp_path / "a.onnx")], "not a berrydet checkpoint"),
                      (["export", str(tmp_path / "none.pt"), "--out", str(tmp_path / "a.onnx")], "not found")):
        res = r.invoke(main, args)
        line = res.output.strip()
        assert res.exit_code == 2 and line.startswith("error: ") and "\n" not in line and msg in line, res.output
    assert not (tmp_path / "a.onnx").exists()
    ck = tmp_path / "det.pt"
    _checkpoint(ck, img=96)
    res = r.invoke(main, ["export", str(ck), "--out", str(tmp_path / "a.onnx"), "--img", "100"])
    assert res.exit_code == 2 and "multiple of" in res.output and not (tmp_path / "a.onnx").exists()
    # an ONNX file that is not a berrydet export: no metadata
    plain = tmp_path / "plain.onnx"
    buf = io.BytesIO()
    torch.onnx.export(torch.nn.Conv2d(3, 4, 1), (torch.zeros(1, 3, 8, 8),), buf, dynamo=False)
    plain.write_bytes(buf.getvalue())
    with pytest.raises(DetError, match="not a berrydet export"):
        Detector.load(plain)
    (tmp_path / "junk.onnx").write_bytes(b"\x00garbage")
    with pytest.raises(DetError, match="not a readable ONNX model"):
        Detector.load(tmp_path / "junk.onnx")
    with pytest.raises(DetError, match="not found"):
        Detector.load(tmp_path / "missing.onnx")
    export_onnx(ck, tmp_path / "ok.onnx")
    assert read_metadata(tmp_path / "ok.onnx")["format"] == "berrydet-onnx-1"
    with pytest.raises(DetError, match="export it again with --img 128"):
        Detector.load(tmp_path / "ok.onnx", img_size=128)
    res = r.invoke(main, ["eval", str(plain), str(tmp_path), "--out", str(tmp_path / "e")])
    assert res.exit_code == 2 and "not a berrydet export" in res.output


_FORK_SCRIPT = r"""
import multiprocessing as mp
import os, sys
import torch
from berrydet.detector import Detector
from berrydet.errors import DetError

det = Detector.load(sys.argv[1])
x = torch.rand(2, 3, 128, 128, generator=torch.Generator().manual_seed(0))
before = det.forward(x)[1]


def child(q):  # the inherited detector refuses; a detector loaded here runs
    try:
        det.forward(x)
        q.put("inherited ran")
        return
    except DetError as e:
        if "forked" not in str(e):
            q.put(str(e))
            return
    again = Detector.load(sys.argv[1])
    q.put("ok" if torch.allclose(again.forward(x)[1], before, atol=1e-5) else "differs")


ctx = mp.get_context("fork")  # its children end with os._exit, as berry's process pools' do
q = ctx.Queue()
p = ctx.Process(target=child, args=(q,))
p.start()
answer = q.get(timeout=60)
p.join(60)
print(answer, p.exitcode, bool(torch.equal(det.forward(x)[1], before)))
"""


@pytest.mark.slow
def test_an_onnx_detector_inherited_through_a_fork_refuses_and_the_parent_goes_on(tmp_path):
    """In a fresh interpreter (a fork inside the test process would inherit pytest's torch threads)."""
    import subprocess
    import sys

    _checkpoint(tmp_path / "m.pt")
    export_onnx(tmp_path / "m.pt", tmp_path / "m.onnx")
    res = subprocess.run([sys.executable, "-c", _FORK_SCRIPT, str(tmp_path / "m.onnx")], capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["ok", "0", "True"], res.stdout + res.stderr
