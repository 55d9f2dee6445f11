"""stats, show, validate, export and the hardened reader behind them."""

import json
import shutil

import cv2
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from berrydata.cli import main
from berrydata.coco import annotation_path, check_dataset, image_dir, read_split, safe_relative, split_problems
from berrydata.errors import DatasetError
from berrydata.stats import dataset_stats


def _copy(tiny_dataset, tmp_path):
    src, _ = tiny_dataset
    dst = tmp_path / "copy"
    shutil.copytree(src, dst)
    return dst


def test_stats_text_and_json(tiny_dataset):
    out, manifest = tiny_dataset
    st_ = dataset_stats(out)
    for split, s in st_["splits"].items():
        assert s["images"] == manifest["counts"][split]["images"]
        assert s["boxes"] == manifest["counts"][split]["annotations"]
        assert sum(s["box_size_px"]["counts"]) == s["boxes"]
        assert sum(s["visible_fraction"]["counts"]) == s["boxes"] + s["ignored"]
    res = CliRunner().invoke(main, ["stats", str(out), "--json"])
    assert res.exit_code == 0 and json.loads(res.output) == st_
    res = CliRunner().invoke(main, ["stats", str(out)])
    assert res.exit_code == 0 and "boxes per image" in res.output and "visible fraction" in res.output


def test_show_writes_a_contact_sheet(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    png = tmp_path / "sheet.png"
    res = CliRunner().invoke(main, ["show", str(out), "--out", str(png), "--split", "train", "--n", "4", "--cols", "2"])
    assert res.exit_code == 0, res.output
    im = cv2.imread(str(png))
    assert im.shape == (2 * 320, 2 * 320, 3) and im.std() > 10
    res = CliRunner().invoke(main, ["show", str(out), "--out", str(png), "--split", "nope"])
    assert res.exit_code == 2 and "no split 'nope'" in res.output


def test_validate_passes_a_good_dataset_and_lists_each_problem(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    assert check_dataset(out) == []
    res = CliRunner().invoke(main, ["validate", str(out)])
    assert res.exit_code == 0 and "ok" in res.output
    bad = _copy(tiny_dataset, tmp_path)
    doc = json.loads(annotation_path(bad, "train").read_text())
    doc["images"][0]["width"] += 10  # size disagrees with the file
    doc["annotations"][1]["id"] = doc["annotations"][0]["id"]  # duplicate id
    doc["annotations"][2]["bbox"] = [150.0, 150.0, 40.0, 40.0]  # outside the 160 px image
    annotation_path(bad, "train").write_text(json.dumps(doc))
    victim = image_dir(bad, "val") / json.loads(annotation_path(bad, "val").read_text())["images"][0]["file_name"]
    victim.unlink()  # missing file
    problems = check_dataset(bad)
    text = "\n".join(problems)
    assert "is not unique" in text and "lies outside" in text and "is missing" in text and "the annotations say" in text
    res = CliRunner().invoke(main, ["validate", str(bad)])
    assert res.exit_code == 1 and len(res.output.strip().splitlines()) >= 4


def test_validate_of_a_non_dataset(tmp_path):
    res = CliRunner().invoke(main, ["validate", str(tmp_path)])
    assert res.exit_code == 1 and "not a berrydata dataset" in res.output


def test_export_yolo(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    y = tmp_path / "yolo"
    res = CliRunner().invoke(main, ["export", str(out), "--format", "yolo", "--out", str(y)])
    assert res.exit_code == 0, res.output
    text = (y / "data.yaml").read_text()
    assert "train: images/train" in text and "names: [unripe, ripe]" in text and "nc: 2" in text
    doc = read_split(out, "train")
    img = doc["images"][0]
    rows = [r.split() for r in (y / "labels" / "train" / img["file_name"].replace(".jpg", ".txt")).read_text().splitlines()]
    boxes = [a for a in doc["annotations"] if a["image_id"] == img["id"] and not a["iscrowd"]]
    assert len(rows) == len(boxes)
    for r, a in zip(rows, boxes):
        c, cx, cy, w, h = int(r[0]), *map(float, r[1:])
        x, y_, bw, bh = a["bbox"]
        assert c == a["category_id"] - 1
        assert (cx, cy, w, h) == pytest.approx(((x + bw / 2) / 160, (y_ + bh / 2) / 160, bw / 160, bh / 160), abs=1e-5)
    assert (y / "images" / "train" / img["file_name"]).is_file()
    res = CliRunner().invoke(main, ["export", str(out), "--format", "yolo", "--out", str(y)])
    assert res.exit_code == 2 and "--overwrite" in res.output


def test_export_copies_images_whole_where_it_cannot_link(tiny_dataset, tmp_path, monkeypatch):
    """Across filesystems the images are copied, atomically (no partial image under an image's name)."""
    import os

    def no_link(src, dst):
        raise OSError("cross-device link")

    monkeypatch.setattr(os, "link", no_link)
    out, _ = tiny_dataset
    y = tmp_path / "yolo"
    res = CliRunner().invoke(main, ["export", str(out), "--format", "yolo", "--out", str(y)])
    assert res.exit_code == 0, res.output
    for img in read_split(out, "train")["images"]:
        src, dst = image_dir(out, "train") / img["file_name"], y / "images" / "train" / img["file_name"]
        assert dst.read_bytes() == src.read_bytes() and dst.stat().st_ino != src.stat().st_ino
        assert dst.stat().st_mtime == src.stat().st_mtime
    assert not list(y.rglob("*.tmp"))


@pytest.mark.parametrize("name", ["../x.jpg", "/etc/passwd", "a/../../b.jpg", "C:\\x.jpg", "..\\x.jpg", "", "a\x00b"])
def test_file_names_that_escape_are_rejected(name):
    assert not safe_relative(name)
    doc = {"images": [{"id": 1, "file_name": name, "width": 10, "height": 10}], "annotations": [], "categories": []}
    assert any("escapes" in p or "file_name" in p for p in split_problems(doc, "train"))


def test_reader_rejects_malformed_json_and_missing_keys(tiny_dataset, tmp_path):
    bad = _copy(tiny_dataset, tmp_path)
    annotation_path(bad, "test").write_text("{not json")
    with pytest.raises(DatasetError, match="not readable JSON"):
        read_split(bad, "test")
    annotation_path(bad, "test").write_text(json.dumps({"images": []}))
    with pytest.raises(DatasetError, match="'annotations' is missing"):
        read_split(bad, "test")
    res = CliRunner().invoke(main, ["stats", str(bad)])
    assert res.exit_code == 2 and res.output.startswith("error: ")


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 5) | st.floats(allow_nan=True) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=25,
)
image = st.fixed_dictionaries({"id": st.integers(0, 3) | json_values, "file_name": st.sampled_from(["a.jpg", "../a.jpg", "/a"]) | json_values,
                               "width": st.integers(-1, 20) | json_values, "height": st.integers(-1, 20) | json_values})
ann = st.fixed_dictionaries({"id": st.integers(0, 3) | json_values, "image_id": st.integers(0, 3) | json_values,
                             "category_id": st.integers(0, 3) | json_values,
                             "bbox": st.lists(st.floats(-30, 30) | st.integers(-30, 30), min_size=0, max_size=5) | json_values,
                             "iscrowd": st.integers(0, 2) | json_values})
cat = st.fixed_dictionaries({"id": st.integers(0, 3) | json_values, "name": st.text(max_size=5) | json_values})
docs = json_values | st.fixed_dictionaries({"images": st.lists(image | json_values, max_size=4),
                                            "annotations": st.lists(ann | json_values, max_size=5),
                                            "categories": st.lists(cat | json_values, max_size=3)})


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(docs)
def test_fuzzed_documents_give_problems_never_crashes(doc):
    problems = split_problems(doc, "train")
    assert isinstance(problems, list) and all(isinstance(p, str) for p in problems)
    if not problems:  # well-formed: every annotation refers to a listed image and has a sane box
        ids = {i["id"] for i in doc["images"]}
        assert all(a["image_id"] in ids and a["bbox"][2] > 0 for a in doc["annotations"])


def test_calibrate_hue_reports_ranges_and_threshold():
    res = CliRunner().invoke(main, ["calibrate-hue", "--plants", "1", "--views", "2", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert set(out["ranges"]) == {"red_1", "red_2", "pink_1", "pink_2", "pink_3", "pink_4", "green"}
    assert all(len(r) == 5 for r in out["ranges"].values())
    assert 0.0 < out["best"]["min_hue"] < 1.0 and 0.0 <= out["best"]["f1"] <= 1.0
    res = CliRunner().invoke(main, ["calibrate-hue", "--plants", "0"])
    assert res.exit_code == 2
