"""Determinism and the collect pipeline."""

import json

import pytest

from berrydata.coco import annotation_path
from berrydata.collect import assign_splits, collect
from berrydata.recipe import Recipe

from .conftest import tiny_recipe


def _docs(out):
    return {s: annotation_path(out, s).read_bytes() for s in ("train", "val", "test")}


@pytest.mark.slow
def test_same_seed_identical_annotations_any_workers(tmp_path, tiny_dataset):
    ref, _ = tiny_dataset  # collected with 2 workers
    again = tmp_path / "again"
    collect(tiny_recipe(), again, workers=1)
    assert _docs(again) == _docs(ref)
    # image bytes too
    a = sorted((ref / "images").rglob("*.jpg"))
    b = sorted((again / "images").rglob("*.jpg"))
    assert [p.relative_to(ref) for p in a] == [p.relative_to(again) for p in b]
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(a, b))


@pytest.mark.slow
def test_different_seed_gives_different_plants(tmp_path, tiny_dataset):
    ref, _ = tiny_dataset
    other = tmp_path / "other"
    collect(tiny_recipe(**{"dataset.seed": 1, "dataset.num_plants": 2, "dataset.splits": {"train": 1.0}}), other,
            workers=1)
    a = json.loads(annotation_path(ref, "train").read_text())["annotations"]
    b = json.loads(annotation_path(other, "train").read_text())["annotations"]
    assert {tuple(x["center_world"]) for x in a}.isdisjoint({tuple(x["center_world"]) for x in b})


def test_split_assignment_follows_fractions():
    r = Recipe().override(**{"dataset.num_plants": 100})
    s = assign_splits(r)
    assert (s.count("train"), s.count("val"), s.count("test")) == (70, 10, 20)
    assert s == assign_splits(r)
    assert s != assign_splits(r.override(**{"dataset.seed": 1}))


@pytest.mark.slow
def test_drop_rejected_and_visible_boxes(tmp_path):
    out = tmp_path / "drop"
    r = tiny_recipe(**{"dataset.num_plants": 1, "dataset.num_views": 2, "dataset.splits": {"train": 1.0},
                       "annotate.rejected": "drop", "annotate.bbox": "visible", "dataset.image_format": "png"})
    m = collect(r, out, workers=1)
    doc = json.loads(annotation_path(out, "train").read_text())
    assert all(a["iscrowd"] == 0 for a in doc["annotations"])
    for a in doc["annotations"]:
        assert a["bbox"] == a["bbox_visible"]
    assert all(i["file_name"].endswith(".png") for i in doc["images"])
    assert m["counts"]["train"]["ignored"] == 0
    hv = m["stats"]["hue_vs_visible"]
    assert 0 <= hv["precision"] <= 1 and 0 <= hv["recall"] <= 1


@pytest.mark.slow
def test_recycled_worker_processes_give_the_same_dataset(tmp_path, tiny_dataset, monkeypatch):
    """Rendering processes are replaced every PLANTS_PER_PROCESS plants (pybullet leaks): no hang, same bytes."""
    import berrydata.pool as pool_mod

    monkeypatch.setattr(pool_mod, "PLANTS_PER_PROCESS", 1)
    ref, _ = tiny_dataset
    out = tmp_path / "recycled"
    collect(tiny_recipe(), out, workers=2)
    assert _docs(out) == _docs(ref)
