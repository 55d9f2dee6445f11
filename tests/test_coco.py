"""The dataset on disk is a COCO dataset every tool reads."""

import contextlib
import io
import json

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from berrydata.annotate import BerryAnnotation
from berrydata.coco import annotation_path, annotation_record, image_dir, is_dataset, read_manifest
from berrydata.plant import PlantConfig, generate_plant

SPLITS = ("train", "val", "test")
ANN_KEYS = {"id", "image_id", "category_id", "bbox", "area", "iscrowd", "segmentation", "berry_id", "stage",
            "center_world", "radius", "visible_fraction", "hue_fraction", "bbox_visible"}
IMG_KEYS = {"id", "file_name", "width", "height", "plant_id", "view_id", "theta", "phi", "camera_K", "world_to_camera"}


def _quiet(fn, *a):
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*a)


def test_manifest_is_complete(tiny_dataset):
    out, manifest = tiny_dataset
    m = read_manifest(out)
    assert m["complete"] is True and is_dataset(out)
    assert m["seed"] == 0 and m["recipe"]["dataset"]["num_plants"] == 5
    assert m["num_images"] == 15
    assert {s: m["counts"][s]["images"] for s in SPLITS} == {"train": 9, "val": 3, "test": 3}
    assert "version" in m and m == manifest


@pytest.mark.parametrize("split", SPLITS)
def test_pycocotools_loads_every_split_with_our_fields(tiny_dataset, split):
    out, _ = tiny_dataset
    coco = _quiet(COCO, str(annotation_path(out, split)))
    assert [c["name"] for c in coco.loadCats(coco.getCatIds())] == ["unripe", "ripe"]
    plants = set()
    for img in coco.dataset["images"]:
        assert IMG_KEYS <= img.keys()
        path = image_dir(out, split) / img["file_name"]
        im = cv2.imread(str(path))
        assert im.shape == (img["height"], img["width"], 3)
        assert np.asarray(img["camera_K"]).shape == (3, 3) and np.asarray(img["world_to_camera"]).shape == (4, 4)
        plants.add(img["plant_id"])
    for ann in coco.dataset["annotations"]:
        assert ANN_KEYS <= ann.keys()
        x, y, w, h = ann["bbox"]
        img = coco.imgs[ann["image_id"]]
        assert 0 <= x and 0 <= y and w > 0 and h > 0
        assert x + w <= img["width"] + 1e-6 and y + h <= img["height"] + 1e-6
        m = mask_utils.decode(ann["segmentation"])
        assert m.shape == (img["height"], img["width"])
        assert int(m.sum()) == ann["area"]
        assert 0.0 <= ann["visible_fraction"] <= 1.0 and 0.0 <= ann["hue_fraction"] <= 1.0
        # the default filter: kept berries are visible enough, the others are ignore regions
        assert (ann["iscrowd"] == 0) == (ann["visible_fraction"] >= 0.5)
    # splits are by plant
    assert plants


def test_splits_are_disjoint_by_plant(tiny_dataset):
    out, _ = tiny_dataset
    seen = {}
    for split in SPLITS:
        doc = json.loads(annotation_path(out, split).read_text())
        for img in doc["images"]:
            assert seen.setdefault(img["plant_id"], split) == split
    assert len(seen) == 5


def test_cocoeval_of_ground_truth_against_itself_is_perfect(tiny_dataset):
    out, _ = tiny_dataset
    total = 0
    for split in SPLITS:
        gt = _quiet(COCO, str(annotation_path(out, split)))
        dets = [{"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"], "score": 1.0}
                for a in gt.dataset["annotations"] if not a["iscrowd"]]
        if not dets:
            continue
        total += len(dets)
        dt = _quiet(gt.loadRes, dets)
        ev = COCOeval(gt, dt, "bbox")
        _quiet(ev.evaluate)
        _quiet(ev.accumulate)
        _quiet(ev.summarize)
        assert ev.stats[0] == pytest.approx(1.0)  # AP@[.5:.95]
        assert ev.stats[1] == pytest.approx(1.0)  # AP50
    assert total > 10


def test_torchvision_coco_detection_reads_every_split(tiny_dataset):
    """torchvision's own reader, CocoDetection(root=images/{split}, annFile=...), on every split."""
    from torchvision.datasets import CocoDetection

    out, _ = tiny_dataset
    for split in SPLITS:
        doc = json.loads(annotation_path(out, split).read_text())
        ds = CocoDetection(str(image_dir(out, split)), str(annotation_path(out, split)))
        assert len(ds) == len(doc["images"]) > 0
        for i in (0, len(ds) - 1):
            img, target = ds[i]
            rec = doc["images"][i] if doc["images"][i]["id"] == ds.ids[i] else next(
                r for r in doc["images"] if r["id"] == ds.ids[i])
            assert img.size == (rec["width"], rec["height"]) and img.mode == "RGB"
            assert [t["id"] for t in target] == [a["id"] for a in doc["annotations"] if a["image_id"] == rec["id"]]
            assert all(t["image_id"] == rec["id"] and len(t["bbox"]) == 4 for t in target)


def test_annotation_record_box_is_the_sphere_s_the_visible_or_the_amodal_one():
    berry = generate_plant(PlantConfig(), np.random.default_rng(0)).berries[0]
    a = BerryAnnotation(berry_id=berry.berry_id, stage="red_1", category_id=2, bbox_sphere=(1.0, 2.0, 11.0, 12.5),
                        bbox_visible=(3.0, 4.0, 9.0, 10.0), visible_fraction=0.71234, hue_fraction=0.5, visible_pixels=30,
                        silhouette_pixels=42, segmentation={"size": [1, 1], "counts": "0"}, keep=False)
    rec = annotation_record(a, berry)
    assert rec["bbox"] == rec["bbox_sphere"] == [1.0, 2.0, 10.0, 10.5] and rec["bbox_visible"] == [3.0, 4.0, 6.0, 6.0]
    assert rec["iscrowd"] == 1 and rec["area"] == 30.0 and rec["visible_fraction"] == 0.7123
    assert "id" not in rec and "image_id" not in rec
    assert annotation_record(a, berry, "visible")["bbox"] == [3.0, 4.0, 6.0, 6.0]
    hidden = BerryAnnotation(**{**vars(a), "bbox_visible": None})
    assert annotation_record(hidden, berry, "visible")["bbox"] == [1.0, 2.0, 10.0, 10.5]
    assert annotation_record(a, berry, "amodal")["bbox"] == [1.0, 2.0, 10.0, 10.5]  # no silhouette: the sphere's
    whole = BerryAnnotation(**{**vars(a), "bbox_amodal": (2.0, 3.0, 10.0, 12.0)})
    assert annotation_record(whole, berry, "amodal")["bbox"] == [2.0, 3.0, 8.0, 9.0]
    assert annotation_record(whole, berry, "visible") == rec | {"bbox": [3.0, 4.0, 6.0, 6.0]}  # no other key changes
