"""The command line: recipes, overrides, and one-line errors with exit status 2 that write nothing."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from berrydata.cli import main
from berrydata.recipe import Recipe, load_recipe

ROOT = Path(__file__).resolve().parent.parent


def test_demo_recipe_file_spells_out_the_embedded_default():
    assert load_recipe(ROOT / "datasets" / "demo.toml") == Recipe()
    assert Recipe().dataset.num_images == 200
    # every key of every table is there (a key whose default is "absent" as a comment)
    text = (ROOT / "datasets" / "demo.toml").read_text()
    for section, fields in Recipe().to_dict().items():
        assert f"[{section}]" in text
        for name in fields:
            assert f"\n{name} = " in text or f"\n# {name} = " in text, f"{section}.{name}"


def test_paper_recipe_reproduces_the_papers_setup():
    r = load_recipe(ROOT / "datasets" / "paper.toml")
    assert r.dataset.num_images >= 7000
    assert r.annotate.filter == "hue"
    fr = dict(r.dataset.splits)
    assert fr["train"] + fr["val"] == pytest.approx(0.8) and fr["test"] == pytest.approx(0.2)


BAD = [
    ("[plant]\nleaf_stemz = [40, 5]\n", "unknown key 'leaf_stemz' in [plant]"),
    ("[dataset]\nnum_plants = 0\n", "dataset.num_plants"),
    ("[dataset]\nnum_plants = 'many'\n", "dataset.num_plants"),
    ("[camera]\nfov_deg = 500\n", "camera.fov_deg"),
    ("[annotate]\nfilter = 'magic'\n", "annotate.filter"),
    ("[workspace]\nphi_max = 3.0\n", "workspace.phi_min and phi_max"),
    ("[lighting]\nsun = 1\n", "unknown recipe table [lighting]"),
    ("[dataset\nname = 'x'\n", "not valid TOML"),
    ("[dataset]\nsplits = { train = 0.5, test = 0.2 }\n", "sum to 1"),
    ("[scene]\nambient = [0.9, 0.1]\n", "scene.ambient"),
    ("[scene]\nrenderer = 'egl'\n", "scene.renderer"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_bad_recipe_is_one_line_exit_2_and_writes_nothing(tmp_path, text, message):
    recipe = tmp_path / "bad.toml"
    recipe.write_text(text)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["collect", "--recipe", str(recipe), "--out", str(out), "--quiet"])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]
    assert not out.exists()


def test_bad_flag_and_missing_recipe(tmp_path):
    out = tmp_path / "out"
    for args, message in ((["--plants", "-3"], "dataset.num_plants"),
                          (["--recipe", str(tmp_path / "nope.toml")], "recipe file not found"),
                          (["--image-size", "2"], "camera.image_size")):
        res = CliRunner().invoke(main, ["collect", "--out", str(out), "--quiet", *args])
        assert res.exit_code == 2 and message in res.output
        assert not out.exists()


def test_foreign_out_folder_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    res = CliRunner().invoke(main, ["collect", "--out", str(out), "--plants", "1", "--views", "1", "--quiet"])
    assert res.exit_code == 2 and "not a berrydata dataset" in res.output
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]


@pytest.mark.slow
def test_collect_end_to_end_in_a_subprocess(tmp_path):
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "berrydata.cli", "collect", "--out", str(out), "--plants", "2", "--views", "2",
           "--image-size", "128", "--seed", "4", "--workers", "2"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "wrote" in res.stdout and "views/s" in res.stdout
    m = json.loads((out / "dataset.json").read_text())
    assert m["complete"] is True and m["num_images"] == 4
    assert m["recipe"]["dataset"]["seed"] == 4 and m["recipe"]["camera"]["image_size"] == 128
    # a complete dataset is not replaced without --overwrite
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "--overwrite" in res.stderr
    res = subprocess.run(cmd + ["--overwrite"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0


def test_unwritable_out_is_one_line(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    res = CliRunner().invoke(main, ["collect", "--out", str(blocker / "ds"), "--plants", "1", "--views", "1", "--quiet"])
    assert res.exit_code == 2 and res.output.startswith("error: ") and len(res.output.strip().splitlines()) == 1
    assert blocker.read_text() == "x"


def test_help_lists_commands():
    res = CliRunner().invoke(main, ["--help"])
    assert res.exit_code == 0
    for command in ("collect", "merge", "stats", "show", "validate", "export", "calibrate-hue"):
        assert command in res.output
    res = CliRunner().invoke(main, ["collect", "--help"])
    assert "--recipe" in res.output and "--workers" in res.output
