"""Real photographs as datasets: berrydata import of YOLO/Roboflow and COCO sources (the committed
field-sample photos, CC BY 4.0, and round trips of rendered datasets), bad sources refused in one line
with nothing written, and berrydet's eval (partial labels) and fine-tuning (--init) on them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from berrydata.cli import main as data_main
from berrydata.coco import check_dataset, read_manifest, read_split
from berrydata.errors import DatasetError
from berrydata.importer import import_dataset

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "datasets" / "field-sample"
FIELD = dict(fmt="yolo", class_map={"0": "ripe"}, partial_labels=True, missing_labels="empty")


@pytest.fixture(scope="module")
def field(tmp_path_factory):
    out = tmp_path_factory.mktemp("field") / "ds"
    import_dataset(SAMPLE, out, **FIELD)
    return out


def _label_lines(split: str) -> list[list[float]]:
    return [[float(v) for v in line.split()] for f in sorted((SAMPLE / split / "labels").glob("*.txt"))
            for line in f.read_text().splitlines() if line.strip()]


def test_the_field_sample_imports_as_a_dataset_every_tool_reads(field, tmp_path):
    assert check_dataset(field) == []
    m = read_manifest(field)
    assert m["complete"] and m["partial_labels"] and m["splits"] == ["train", "val", "test"]
    assert m["source"]["map"] == {"0": "ripe"} and m["source"]["splits"] == "as given"
    for split, src in (("train", "train"), ("val", "valid"), ("test", "test")):
        doc = read_split(field, split)
        assert [c["name"] for c in doc["categories"]] == ["unripe", "ripe"]  # berrydata's ids: 1, 2
        assert {a["category_id"] for a in doc["annotations"]} == {2}
        assert len(doc["annotations"]) == len(_label_lines(src))
        for img in doc["images"]:  # copied byte for byte
            assert (field / "images" / split / img["file_name"]).read_bytes() == (SAMPLE / img["source_file"]).read_bytes()
    val = read_split(field, "val")
    assert len(val["images"]) == 3 and len({a["image_id"] for a in val["annotations"]}) == 2  # one without labels
    r = CliRunner().invoke(data_main, ["stats", str(field)])
    assert r.exit_code == 0 and "train: 6 images, 22 boxes (unripe 0, ripe 22)" in r.output
    r = CliRunner().invoke(data_main, ["show", str(field), "--out", str(tmp_path / "s.png"), "--n", "3"])
    assert r.exit_code == 0 and (tmp_path / "s.png").stat().st_size > 0


def test_polygon_lines_become_the_box_around_their_points(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(SAMPLE, src)
    label = sorted((src / "train" / "labels").glob("*.txt"))[0]
    label.write_text("0 0.1 0.2 0.3 0.25 0.2 0.4 0.05 0.3\n0 0.5 0.5 0.1 0.1")  # a polygon; a box, no newline
    import_dataset(src, tmp_path / "ds", **FIELD)
    doc = read_split(tmp_path / "ds", "train")
    first = [a["bbox"] for a in doc["annotations"] if a["image_id"] == doc["images"][0]["id"]]
    assert np.allclose(first, [[0.05 * 640, 0.2 * 640, 0.25 * 640, 0.2 * 640], [0.45 * 640, 0.45 * 640, 64, 64]])


def _broken(tmp_path, how: str) -> Path:
    src = tmp_path / "src"
    shutil.copytree(SAMPLE, src)
    label = sorted((src / "train" / "labels").glob("*.txt"))[0]
    if how == "outside":
        label.write_text("0 0.95 0.5 0.2 0.1\n")
    elif how == "class":
        label.write_text("7 0.5 0.5 0.1 0.1\n")
    elif how == "orphan":
        (src / "train" / "labels" / "no_such_photo.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    elif how == "image":
        sorted((src / "test" / "images").glob("*.jpg"))[0].write_bytes(b"not a jpeg")
    elif how == "numbers":
        label.write_text("0 0.5 0.5 zero 0.1\n")
    return src


@pytest.mark.parametrize("how, words", [("outside", "outside the image"), ("class", "class id 7"),
                                        ("orphan", "a label file without an image"),
                                        ("image", "not a readable image"), ("numbers", "not 'class cx cy w h'"),
                                        ("missing", "no label file")])
def test_bad_sources_are_one_line_errors_and_nothing_is_written(tmp_path, how, words):
    src = _broken(tmp_path, how) if how != "missing" else SAMPLE
    out = tmp_path / "out"
    args = ["import", str(src), "--format", "yolo", "--map", "0=ripe", "--out", str(out)]
    if how != "missing":
        args += ["--missing-labels", "empty"]
    r = CliRunner().invoke(data_main, args)
    assert r.exit_code == 2, r.output
    line = r.output.strip()
    assert "\n" not in line and words in line and "Traceback" not in line
    assert not out.exists() and not [p for p in tmp_path.iterdir() if "importing" in p.name]


def test_a_map_naming_a_class_the_source_lacks_is_refused(tmp_path):
    with pytest.raises(DatasetError, match="source class '5'"):
        import_dataset(SAMPLE, tmp_path / "o", **{**FIELD, "class_map": {"5": "ripe"}})


def test_splits_drawn_by_seed_are_deterministic_and_keep_every_image(tmp_path):
    fr = {"train": 0.5, "val": 0.25, "test": 0.25}
    a = import_dataset(SAMPLE, tmp_path / "a", **FIELD, fractions=fr, seed=3)
    b = import_dataset(SAMPLE, tmp_path / "b", **FIELD, fractions=fr, seed=3)
    assert a["counts"] == b["counts"] and {s: c["images"] for s, c in a["counts"].items()} == \
        {"train": 6, "val": 3, "test": 3}
    names = lambda root: {s: [i["file_name"] for i in read_split(root, s)["images"]] for s in fr}  # noqa: E731
    assert names(tmp_path / "a") == names(tmp_path / "b")
    c = import_dataset(SAMPLE, tmp_path / "c", **FIELD, fractions=fr, seed=4)
    assert names(tmp_path / "c") != names(tmp_path / "a") and c["source"]["splits"] == "drawn by seed"


def test_a_rendered_dataset_round_trips_through_yolo_and_coco(tiny_dataset, tmp_path):
    from berrydata.export import export_yolo

    ds, _ = tiny_dataset
    export_yolo(ds, tmp_path / "yolo")
    import_dataset(tmp_path / "yolo", tmp_path / "back", "yolo")
    # COCO: a Roboflow-style folder of split folders, each with _annotations.coco.json beside its images
    rf = tmp_path / "roboflow"
    for split in ("train", "val", "test"):
        shutil.copytree(ds / "images" / split, rf / ("valid" if split == "val" else split))
        shutil.copy(ds / "annotations" / f"instances_{split}.json", rf / ("valid" if split == "val" else split) /
                    "_annotations.coco.json")
    import_dataset(rf, tmp_path / "coco", "coco")
    for back in (tmp_path / "back", tmp_path / "coco"):
        assert check_dataset(back) == []
        for split in ("train", "val", "test"):
            orig, got = read_split(ds, split), read_split(back, split)
            assert [i["file_name"] for i in got["images"]] == [i["file_name"] for i in orig["images"]]
            name = {i["id"]: i["file_name"] for i in orig["images"]}
            gname = {i["id"]: i["file_name"] for i in got["images"]}
            want = sorted((name[a["image_id"]], a["category_id"], *np.round(a["bbox"], 1)) for a in orig["annotations"]
                          if not a["iscrowd"])
            have = sorted((gname[a["image_id"]], a["category_id"], *np.round(a["bbox"], 1)) for a in got["annotations"])
            assert len(have) == len(want)
            assert all(h[:2] == w[:2] and np.allclose(h[2:], w[2:], atol=0.11) for h, w in zip(have, want))


@pytest.mark.slow
def test_eval_on_partial_labels_heads_with_recall_and_fine_tuning_maps_classes_by_name(field, tiny_dataset, tmp_path):
    import torch

    from berrydet.checkpoint import init_weights, load_checkpoint
    from berrydet.cli import main as det_main
    from berrydet.model import YOLO

    ds, _ = tiny_dataset
    small = ["--config", "yolov2", "--img", "64", "--width", "0.25", "--batch", "4", "--workers", "0", "--epochs", "1",
             "--quiet", "--no-tensorboard"]
    r = CliRunner()
    res = r.invoke(det_main, ["train", str(ds), "--out", str(tmp_path / "synth"), *small])
    assert res.exit_code == 0, res.output
    synth = tmp_path / "synth" / "best.pt"
    res = r.invoke(det_main, ["eval", str(synth), str(field), "--split", "test", "--out", str(tmp_path / "ev"),
                              "--unmatched", "4"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "ev" / "unmatched.json").is_file() and "unmatched at the reward point" in res.output
    assert "partially labelled" in res.output and "lower bounds" in res.output
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert m["partial_labels"] and m["headline"]["recall"] == m["operating_point"]["recall"] and m["img_size"] == 64
    assert not m["tta"]
    res = r.invoke(det_main, ["eval", str(synth), str(field), "--split", "val", "--img", "96", "--tta", "--out",
                              str(tmp_path / "ev96")])
    assert res.exit_code == 0, res.output
    m96 = json.loads((tmp_path / "ev96" / "metrics.json").read_text())
    assert m96["img_size"] == 96 and m96["tta"]
    res = r.invoke(det_main, ["train", str(field), "--out", str(tmp_path / "ft"), *small, "--init", str(synth)])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "ft" / "args.json").read_text())["init"] == str(synth)
    res = r.invoke(det_main, ["train", str(field), "--out", str(tmp_path / "bad"), *small[:-4], "--width", "0.5",
                              "--quiet", "--init", str(synth)])
    assert res.exit_code == 2 and "give its --model and --width" in res.output
    # the head's rows follow the class names: a model of classes (ripe, other) takes ripe's from (unripe, ripe)
    c = load_checkpoint(synth)
    torch.manual_seed(0)
    m2 = YOLO("yolov2-tiny", 2, c["anchors"], 0.25)
    assert init_weights(m2, c, ["ripe", "other"]) == ["ripe"]
    src = c["state_dict"]["head.weight"].reshape(5, 7, -1)
    got = m2.state_dict()["head.weight"].reshape(5, 7, -1)
    assert torch.equal(got[:, :5], src[:, :5]) and torch.equal(got[:, 5], src[:, 6])


def test_unmatched_detections_are_those_no_labelled_box_takes():
    from berrydet.evaluate import unmatched_detections

    doc = {"images": [{"id": 1}, {"id": 2}],
           "annotations": [{"image_id": 1, "category_id": 2, "bbox": [10, 10, 10, 10]},
                           {"image_id": 1, "category_id": 2, "bbox": [50, 50, 10, 10], "iscrowd": 1}]}
    res = [{"image_id": 1, "category_id": 2, "bbox": [10, 10, 10, 10], "score": 0.9},   # matched
           {"image_id": 1, "category_id": 2, "bbox": [11, 11, 10, 10], "score": 0.8},   # a duplicate: unmatched
           {"image_id": 2, "category_id": 2, "bbox": [0, 0, 5, 5], "score": 0.95},      # nothing labelled there
           {"image_id": 2, "category_id": 2, "bbox": [0, 0, 5, 5], "score": 0.5},       # under the threshold
           {"image_id": 2, "category_id": 1, "bbox": [0, 0, 5, 5], "score": 0.99}]      # another class
    got = unmatched_detections(doc, res, 2, conf=0.6, iou=0.5)
    assert [r["score"] for r in got] == [0.95, 0.8]


def test_the_learning_curves_subsets_keep_val_and_test_and_repeat_n_training_photos(field, tmp_path):
    from research.field_learning_curve import BUDGET, subset

    d = subset(field, tmp_path, 3)
    train = read_split(d, "train")
    names = [i["file_name"] for i in train["images"]]
    assert len(set(names)) == 3 and len(names) == 3 * -(-BUDGET // 3)
    assert len({i["id"] for i in train["images"]}) == len(names)  # every listing its own image id
    assert read_split(d, "val") == read_split(field, "val") and read_split(d, "test") == read_split(field, "test")
    assert check_dataset(d) == [] and read_manifest(d)["partial_labels"]


def test_the_learning_curves_plot_is_drawn_from_its_rows(tmp_path):
    from research.field_learning_curve import plot

    rows = [{"photos": n, "start": s, "test": {"AP50": 0.5 + n / 1000, "recall": 0.6}}
            for n, s in ((0, "synthetic"), (10, "synthetic"), (10, "scratch"), (302, "scratch"))]
    plot(rows, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
