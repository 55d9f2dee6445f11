"""Interrupted collections resume to the same dataset; shards merge into the single run's dataset."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from berrydata.coco import MANIFEST, annotation_path
from berrydata.collect import collect, merge
from berrydata.errors import DatasetError
from berrydata.output import PARTS

from .conftest import tiny_recipe

SPLITS = ("train", "val", "test")


def _toml(d: dict) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)
    # TOML has no null: a field whose default is "absent" (None) is left out
    return "\n".join(f"[{sec}]\n" + "\n".join(f"{k} = {val(v)}" for k, v in vals.items() if v is not None)
                     for sec, vals in d.items()) + "\n"


def _files(out):
    docs = {s: annotation_path(out, s).read_bytes() for s in SPLITS}
    images = {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted((out / "images").rglob("*.jpg"))}
    manifest = json.loads((out / MANIFEST).read_text())
    return docs, images, manifest


@pytest.mark.slow
def test_killed_collection_resumes_to_the_same_dataset(tmp_path, tiny_dataset):
    ref, _ = tiny_dataset
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(_toml(tiny_recipe().to_dict()))
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "berrydata.cli", "collect", "--recipe", str(recipe), "--out", str(out),
           "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if (out / PARTS).is_dir() and len(list((out / PARTS).glob("plant_*.json"))) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the collection finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # kill -9 of the whole job, workers included
    proc.wait()
    m = json.loads((out / MANIFEST).read_text())
    assert m["complete"] is False
    finished = {p.name for p in (out / PARTS).glob("plant_*.json")}
    assert 2 <= len(finished) < 5
    mtimes = {p.name: p.stat().st_mtime_ns for p in (out / PARTS).glob("plant_*.json")}
    # the same command again: finishes, re-rendering no finished plant
    images_before = {p: p.stat().st_mtime_ns for p in (out / "images").rglob("*.jpg")}
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    done = _files(out)
    assert done == _files(ref)
    assert not (out / PARTS).exists()
    # images of plants finished before the kill were not written again
    for p, t in images_before.items():
        plant = int(p.name[1:7])
        if f"plant_{plant:06d}.json" in mtimes:
            assert p.stat().st_mtime_ns == t


@pytest.mark.slow
def test_unfinished_collection_of_another_recipe_is_refused(tmp_path):
    out = tmp_path / "ds"
    r = tiny_recipe(**{"dataset.num_plants": 1, "dataset.num_views": 1, "dataset.splits": {"train": 1.0}})
    out.mkdir()
    (out / MANIFEST).write_text(json.dumps({"format": "berry-coco-1", "complete": False, "recipe": {}, "shard": None}))
    with pytest.raises(DatasetError, match="another recipe"):
        collect(r, out, workers=1)
    collect(r, out, workers=1, overwrite=True)
    assert json.loads((out / MANIFEST).read_text())["complete"] is True


@pytest.mark.slow
def test_shards_merge_into_the_single_run(tmp_path, tiny_dataset):
    ref, _ = tiny_dataset
    shards = []
    for i in range(2):
        d = tmp_path / f"shard{i}"
        m = collect(tiny_recipe(), d, workers=1, shard=(i, 2))
        assert m["shard"] == {"index": i, "count": 2}
        assert sorted(p for p, _, _ in m["plants"]) == [p for p in range(5) if p % 2 == i]
        shards.append(d)
    out = tmp_path / "merged"
    merge(out, shards[::-1])  # any order
    assert _files(out) == _files(ref)
    with pytest.raises(DatasetError, match="missing shard"):
        merge(tmp_path / "m2", shards[:1])
    with pytest.raises(DatasetError, match="more than once"):
        merge(tmp_path / "m3", [shards[0], shards[0], shards[1]])
    other = tmp_path / "other"
    collect(tiny_recipe(**{"dataset.seed": 5}), other, workers=1, shard=(1, 2))
    with pytest.raises(DatasetError, match="another recipe"):
        merge(tmp_path / "m4", [shards[0], other])
    with pytest.raises(DatasetError, match="not a shard"):
        merge(tmp_path / "m5", [ref])


@pytest.mark.slow
def test_ray_backend_on_a_local_two_cpu_instance(tmp_path, tiny_dataset):
    ray = pytest.importorskip("ray")
    ref, _ = tiny_dataset
    out = tmp_path / "ray"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        collect(tiny_recipe(), out, backend="ray")
    finally:
        ray.shutdown()
    assert _files(out) == _files(ref)


@pytest.mark.slow
def test_ray_backend_from_the_cli_starts_a_local_instance(tmp_path):
    pytest.importorskip("ray")
    from click.testing import CliRunner

    from berrydata.cli import main

    out = tmp_path / "ray-cli"
    res = CliRunner().invoke(main, ["collect", "--out", str(out), "--plants", "2", "--views", "1", "--image-size", "96",
                                    "--backend", "ray", "--workers", "2", "--quiet"])
    assert res.exit_code == 0, res.output
    assert json.loads((out / MANIFEST).read_text())["num_images"] == 2
