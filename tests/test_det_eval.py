"""The paper's precision-recall evaluation, against direct counts and pycocotools."""

import contextlib
import io
import json

import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from berrydet.evaluate import greedy_matches, pr_curves


def _doc():
    images = [{"id": i, "file_name": f"{i}.jpg", "width": 100, "height": 100} for i in (1, 2)]
    anns = [
        {"id": 1, "image_id": 1, "category_id": 2, "bbox": [10, 10, 20, 20], "area": 400, "iscrowd": 0},
        {"id": 2, "image_id": 1, "category_id": 2, "bbox": [50, 50, 20, 20], "area": 400, "iscrowd": 0},
        {"id": 3, "image_id": 2, "category_id": 2, "bbox": [30, 30, 30, 30], "area": 900, "iscrowd": 0},
        {"id": 4, "image_id": 2, "category_id": 1, "bbox": [70, 70, 10, 10], "area": 100, "iscrowd": 0},
        {"id": 5, "image_id": 2, "category_id": 2, "bbox": [0, 70, 20, 20], "area": 400, "iscrowd": 1},
    ]
    cats = [{"id": 1, "name": "unripe"}, {"id": 2, "name": "ripe"}]
    return {"images": images, "annotations": anns, "categories": cats}


DETS = [
    {"image_id": 1, "category_id": 2, "bbox": [11, 11, 20, 20], "score": 0.9},   # TP at IoU 0.5 (IoU ~0.82)
    {"image_id": 1, "category_id": 2, "bbox": [58, 58, 20, 20], "score": 0.7},   # IoU ~0.29: TP only below 0.3
    {"image_id": 1, "category_id": 2, "bbox": [80, 0, 10, 10], "score": 0.8},    # FP
    {"image_id": 2, "category_id": 2, "bbox": [30, 30, 30, 30], "score": 0.4},   # TP (IoU 1)
    {"image_id": 2, "category_id": 1, "bbox": [70, 70, 10, 10], "score": 0.95},  # other class: ignored
    {"image_id": 2, "category_id": 2, "bbox": [1, 71, 18, 18], "score": 0.99},   # inside an ignore region
]


def test_pr_equals_a_direct_count():
    pr = pr_curves(_doc(), DETS, 2)
    i5, i2 = pr["ious"].index(0.5), pr["ious"].index(0.2)
    c = {conf: pr["confidences"].index(conf) for conf in (0.3, 0.5, 0.75, 0.85)}
    P, R = np.asarray(pr["precision"]), np.asarray(pr["recall"])
    assert pr["num_gt"] == 3
    # confidence 0.3: 4 ripe detections count (the ignored one is left out), TPs at IoU 0.5: 2
    assert (P[i5, c[0.3]], R[i5, c[0.3]]) == (pytest.approx(2 / 4), pytest.approx(2 / 3))
    assert (P[i2, c[0.3]], R[i2, c[0.3]]) == (pytest.approx(3 / 4), pytest.approx(3 / 3))
    # confidence 0.5: 3 detections (0.9, 0.7, 0.8), 1 TP at IoU 0.5
    assert (P[i5, c[0.5]], R[i5, c[0.5]]) == (pytest.approx(1 / 3), pytest.approx(1 / 3))
    # confidence 0.85: the 0.9 detection alone
    assert (P[i5, c[0.85]], R[i5, c[0.85]]) == (pytest.approx(1.0), pytest.approx(1 / 3))


def test_greedy_matching_is_one_to_one_by_iou():
    ious = np.array([[0.9, 0.6], [0.7, 0.0]])
    # (0,0) goes first; detection 1's only partner is then taken, and so is detection 0: greedy gives 1
    # where an optimal assignment would give 2 -- the original's rule, kept on purpose
    assert greedy_matches(ious, 0.5) == 1
    assert greedy_matches(np.array([[0.9, 0.6], [0.0, 0.7]]), 0.5) == 2
    assert greedy_matches(np.array([[0.9, 0.8]]), 0.5) == 1


def test_matches_agree_with_pycocotools(tmp_path):
    path = tmp_path / "gt.json"
    path.write_text(json.dumps(_doc()))
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(path))
        ev = COCOeval(gt, gt.loadRes([d for d in DETS if d["category_id"] == 2]), "bbox")
        ev.params.iouThrs = np.array([0.5])
        ev.params.areaRng, ev.params.areaRngLbl = [[0, 1e10]], ["all"]
        ev.params.catIds = [2]
        ev.evaluate()
    matched = sum(int(((e["dtMatches"][0] > 0) & (e["dtIgnore"][0] == 0)).sum()) for e in ev.evalImgs if e is not None)
    ignored = sum(int(e["dtIgnore"][0].sum()) for e in ev.evalImgs if e is not None)
    pr = pr_curves(_doc(), DETS, 2)
    i5, j = pr["ious"].index(0.5), pr["confidences"].index(0.01)
    ours_tp = round(pr["recall"][i5][j] * pr["num_gt"])
    assert ours_tp == matched == 2
    assert ignored == 1  # pycocotools also ignores the detection inside the crowd region


def test_ap_by_size_bins_counts_each_bin_on_its_own(tmp_path):
    from berrydet.evaluate import SIZE_BINS, coco_metrics

    images = [{"id": i, "file_name": f"{i}.jpg", "width": 100, "height": 100} for i in (1, 2)]
    anns = [  # areas: 36 (side 6: small), 100 (side 10: medium), 400 (side 20: large)
        {"id": 1, "image_id": 1, "category_id": 2, "bbox": [10, 10, 20, 20], "area": 400, "iscrowd": 0},
        {"id": 2, "image_id": 1, "category_id": 2, "bbox": [60, 60, 10, 10], "area": 100, "iscrowd": 0},
        {"id": 3, "image_id": 2, "category_id": 2, "bbox": [5, 5, 6, 6], "area": 36, "iscrowd": 0},
        {"id": 4, "image_id": 2, "category_id": 1, "bbox": [50, 50, 20, 20], "area": 400, "iscrowd": 0},
    ]
    doc = {"images": images, "annotations": anns, "categories": [{"id": 1, "name": "unripe"}, {"id": 2, "name": "ripe"}]}
    path = tmp_path / "gt.json"
    path.write_text(json.dumps(doc))
    found = [{"image_id": 1, "category_id": 2, "bbox": [10, 10, 20, 20], "score": 0.9},   # the large ripe box
             {"image_id": 2, "category_id": 1, "bbox": [50, 50, 20, 20], "score": 0.8}]   # the large unripe box
    m = coco_metrics(path, found)
    assert [b for b, _, _ in SIZE_BINS] == list(m["by_size"]) == ["small", "medium", "large"]
    ripe = m["per_class"]["ripe"]["by_size"]
    assert {b: v["boxes"] for b, v in ripe.items()} == {"small": 1, "medium": 1, "large": 1}
    assert ripe["large"]["AP50"] == pytest.approx(1.0) and ripe["small"]["AP50"] == 0.0 and ripe["medium"]["AP50"] == 0.0
    assert m["by_size"]["large"]["boxes"] == 2 and m["by_size"]["large"]["AP50"] == pytest.approx(1.0)
    # the overall figures are COCO's own (its default bins give the same "all")
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(path))
        ev = COCOeval(gt, gt.loadRes(found), "bbox")
        ev.evaluate(), ev.accumulate(), ev.summarize()
    assert m["AP"] == pytest.approx(ev.stats[0]) and m["AP50"] == pytest.approx(ev.stats[1])
