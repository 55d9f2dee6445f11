"""bench/sb3_peers.py: stable-baselines3's TD3 and SAC trained on berryrl/Viewpoint-v0 (real steps, tiny
sizes), evaluated as berryrl eval evaluates an agent, and pooled by berryrl stats like berryrl's runs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


def _bench():
    spec = importlib.util.spec_from_file_location("sb3_peers", ROOT / "bench" / "sb3_peers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_a_peer_trains_evaluates_and_pools_by_seed(algo, tmp_path, monkeypatch):
    import tempfile

    from berryrl.cli import main

    sys_tmp = tmp_path / "system-tmp"  # the library's default logger would make a folder here every run
    sys_tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(sys_tmp))
    from berryrl.protocol import VALID_PLANT_BASE

    b = _bench()
    tiny = ["--oracle", "truth", "--render-size", "48"]
    seeds = (0, 1) if algo == "td3" else (0,)  # two seeds pool into one row
    for seed in seeds:
        b.main(["train", "--algo", algo, *tiny, "--image-size", "48", "--max-steps", "6", "--steps", "24",
                "--warmup", "8", "--buffer", "64", "--seed", str(seed), "--out", str(tmp_path / f"run-s{seed}")])
        s = json.loads((tmp_path / f"run-s{seed}" / "summary.json").read_text())
        assert s["steps"] == 24 and s["episodes"] >= 3
        assert (tmp_path / f"run-s{seed}" / "model.zip").stat().st_size > 0
        assert not list(sys_tmp.glob("SB3-*")), "stable-baselines3's default logger wrote outside --out"
        b.main(["eval", str(tmp_path / f"run-s{seed}"), *tiny, "--plants", "validation", "--episodes", "2",
                "--max-steps", "5", "--workers", "1", "--out", str(tmp_path / f"ev-s{seed}")])
        meta = json.loads((tmp_path / f"ev-s{seed}" / "results.json").read_text())["meta"]
        assert meta["plant_ids"] == [VALID_PLANT_BASE, VALID_PLANT_BASE + 1]
        assert meta["agent_run"]["preset"] == f"sb3-{algo}" and meta["agent_run"]["train"]["seed"] == seed
    r = CliRunner().invoke(main, ["stats", "--row", f"{algo}={tmp_path}/ev-s*", "--reps", "100",
                                  "--out", str(tmp_path / "st")], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    row = json.loads((tmp_path / "st" / "stats.json").read_text())["rows"][0]
    assert row["runs"] == len(seeds) and row["seeds"] == list(seeds)
