"""``berryrl reproduce --scale smoke``: every stage for real at toy sizes, resumable, and a report whose
every row is read from the files the stages wrote."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from berryrl.cli import main
from berryrl.errors import RLError
from berryrl.reproduce import SCALES, STAGES, cost_seeds, plan, reproduce, simd, write_report

pytestmark = pytest.mark.slow  # the smoke scale: about 24 subprocesses, two minutes


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "paper"
    r = run("reproduce", "--out", out, "--scale", "smoke")
    assert r.exit_code == 0, r.output
    return out


def test_every_stage_ran_and_is_marked(smoke):
    for stage in STAGES:
        mark = json.loads((smoke / "stages" / f"{stage}.json").read_text())
        assert mark["stage"] == stage
    assert json.loads((smoke / "dataset" / "dataset.json").read_text())["complete"] is True
    assert (smoke / "detector" / "best.pt").exists() and (smoke / "detector" / "eval" / "pr_curve.png").exists()
    for spec in SCALES["smoke"].agents:
        for seed in spec.seeds:
            assert (smoke / "agents" / f"{spec.name}-s{seed}" / "best.pt").exists()
    for name in ("pr_curve_ripe.png", "avg_return.png", "timesteps_to_reward.png", "trajectories_agent.png"):
        assert (smoke / "figures" / name).stat().st_size > 1000
    for stage in STAGES[:-1]:  # the vector instructions each stage's numbers were computed with
        assert json.loads((smoke / "stages" / f"{stage}.json").read_text())["simd"] == simd.level()


def test_report_rows_come_from_the_files(smoke):
    text = (smoke / "REPORT.md").read_text()
    data = json.loads((smoke / "report.json").read_text())
    # every file a row names exists, and its command is the one that wrote that folder
    cmds = [c for st in STAGES[:-1] for c in plan(SCALES["smoke"])[st]]
    for m in re.finditer(r"`([\w./-]+/(results|metrics)\.json)` \(\[(\d+)\]", text):
        path, _, k = m.groups()
        assert (smoke / path).exists(), path
        c = cmds[int(k) - 1]
        assert c[c.index("--out") + 1] == path.rsplit("/", 1)[0]
    assert len(data["paper_rows"]) >= 10 and all(row[2] and row[3] for row in data["paper_rows"])
    # the detector's figures are metrics.json's
    m = json.loads((smoke / "detector" / "eval" / "metrics.json").read_text())
    assert data["detector"]["AP50"] == m["AP50"]
    assert data["detector"]["operating_point"] == m["operating_point"]
    # the evaluation table is the evaluations' results.json, row for row
    base = {r["policy"]: r for r in json.loads((smoke / "eval/baselines-detector/results.json").read_text())["policies"]}
    ours = {r["policy"]: r for r in json.loads((smoke / "eval/ours-s0-detector/results.json").read_text())["policies"]}
    rows = {r["policy"]: r for r in data["evaluation"]}
    assert rows["downward"]["mean_return"] == base["downward"]["mean_return"]
    assert rows["agent"]["mean_return"] == ours["agent"]["mean_return"]
    # the cost table's four cells per policy and seed the two recipes share, each from its own evaluation:
    # agent and hybrid for the first seed, the agent for the second
    assert cost_seeds(SCALES["smoke"]) == (0, 1)
    cells = {(c["policy"], c["trained"], c["evaluated"], c["seed"]): c for c in data["cost"]}
    assert len(cells) == 12 and len({c["folder"] for c in data["cost"]}) == 8
    assert {k[0] for k in cells if k[3] == 1} == {"agent"}
    returns = {}
    for seed in (0, 1):
        for trained, stem in (("truth", "ours-truth"), ("detector", "ours")):
            for oracle in ("truth", "detector"):
                ev = json.loads((smoke / f"eval/{stem}-s{seed}-{oracle}/results.json").read_text())["policies"][0]
                assert cells[("agent", trained, oracle, seed)]["mean_return"] == ev["mean_return"]
                returns[trained, oracle, seed] = ev["mean_return"]
    assert all(c["views"] > 0 for c in data["cost"])
    # the truth-trained agent's loss: by seed, and pooled over the seeds
    for row in data["truth_agent_return_lost_by_seed"]:
        t, d = returns["truth", "truth", row["seed"]], returns["truth", "detector", row["seed"]]
        assert row["lost"] == pytest.approx(1 - d / t) if t > 0 else math.isnan(row["lost"])
    tt, td = sum(returns["truth", "truth", s] for s in (0, 1)), sum(returns["truth", "detector", s] for s in (0, 1))
    if tt > 0:
        assert data["truth_agent_return_lost_with_detector"] == pytest.approx(1 - td / tt)
    assert [s["seed"] for s in data["seeds"]] == [0, 1, 2]
    # the paper's agent over the scale's two seeds: each seed's row is its own evaluation, the mean in the table
    assert [s["seed"] for s in data["paper_seeds"]] == [0, 1]
    for row in data["paper_seeds"]:
        ev = {r["policy"]: r for r in json.loads((smoke / row["folder"] / "results.json").read_text())["policies"]}
        assert row["agent_return"] == ev["agent"]["mean_return"]
    vs_best = next(r for r in data["paper_rows"] if r[0].startswith("the paper's agent vs the best baseline"))
    assert "over seeds 0, 1" in vs_best[2] and "eval/paper-s1-detector/results.json" in vs_best[3]
    for section in ("The paper's figures beside ours", "What the detector's errors cost the agent", "Seeds of our agent",
                    "Seeds of the paper's agent", "Every command"):
        assert f"## {section}" in text


def test_the_report_pools_every_seed_found_with_intervals_and_refuses_mixed_configurations(smoke, tmp_path):
    from berryrl.protocol import TEST_PLANT_BASE

    data = json.loads((smoke / "report.json").read_text())
    rows = {r["row"]: r for r in data["pooled"]["stats"]["rows"]}
    sc = SCALES["smoke"]
    for spec in sc.agents:  # every seed of every agent, as the agent and as the hybrid
        for pol in ("agent", "hybrid"):
            assert rows[f"{spec.name} {pol}"]["runs"] == len(spec.seeds)
            assert sorted(rows[f"{spec.name} {pol}"]["seeds"]) == list(spec.seeds)
    # every evaluation ran on the final-test plants, with the protocol's checkpoint
    ev = json.loads((smoke / "eval/ours-s1-detector/results.json").read_text())["meta"]
    assert ev["plants"] == "test" and ev["plant_ids"][0] == TEST_PLANT_BASE and ev["agent"].endswith(sc.checkpoint_file())
    # the pooled mean is the mean over the seeds' evaluations
    means = [json.loads((smoke / f"eval/ours-s{s}-detector/results.json").read_text())["policies"][0]["mean_return"]
             for s in sc.agents[1].seeds]
    assert rows["ours agent"]["return"]["mean"] == pytest.approx(sum(means) / len(means))
    lo, hi = rows["ours agent"]["return"]["mean_ci95"]
    assert lo <= rows["ours agent"]["return"]["mean"] <= hi
    assert {c["row"] for c in data["pooled"]["stats"]["comparisons"]} == set(rows) - {
        "random", "random_in_bounds", "downward", "frozen_detector", "proportional_detector"}
    assert data["pooled"]["cost"]["runs"] == len(cost_seeds(sc))
    text = (smoke / "REPORT.md").read_text()
    assert "## Every seed pooled: intervals from rliable" in text and (smoke / "stats" / "profile_return.png").exists()
    # one more seed trained with other settings, in the folder: refused, not pooled, not chosen between
    out = tmp_path / "copy"
    shutil.copytree(smoke, out)
    shutil.copytree(out / "eval/ours-s2-detector", out / "eval/ours-s7-detector")
    res = out / "eval/ours-s7-detector/results.json"
    meta = json.loads(res.read_text())
    meta["meta"]["agent_run"]["train"]["steps"] += 1
    res.write_text(json.dumps(meta))

    with pytest.raises(RLError, match="pools different configurations.*train.steps"):
        write_report(out, sc)


def test_rerun_skips_finished_stages_and_redoes_a_killed_one(smoke, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(smoke, out)
    # the evaluations stage killed in its last command: the others marked done, the last one half written
    mark = json.loads((out / "stages" / "evaluations.json").read_text())
    (out / "stages" / "evaluations.json").unlink()
    (out / "stages" / "evaluations.partial.json").write_text(json.dumps({"done": mark["commands"][:-1], "minutes": 1.0}))
    last = mark["commands"][-1].split("--out ")[1].split()[0]
    (out / last / "results.json").unlink()
    r = run("reproduce", "--out", out, "--scale", "smoke")
    assert r.exit_code == 0, r.output
    mark = json.loads((out / "stages" / "evaluations.json").read_text())
    assert len(mark["ran_now"]) == 1 and mark["ran_now"][0].endswith(f"--out {last}")
    assert mark["minutes"] > 1.0 and not (out / "stages" / "evaluations.partial.json").exists()
    assert (out / last / "results.json").exists()
    assert "dataset:" not in r.output and "agents:" not in r.output  # finished stages skipped
    assert "# scale smoke: 7 agent trainings, each for its steps" in r.output  # its cost, before the commands
    # another scale in the same folder, or a folder that is not a reproduce run: one line, exit 2
    r = run("reproduce", "--out", out, "--scale", "cpu")
    assert r.exit_code == 2 and "--scale smoke" in r.output and len(r.output.strip().splitlines()) == 1
    other = tmp_path / "other"
    other.mkdir()
    (other / "x.txt").write_text("mine")
    r = run("reproduce", "--out", other)
    assert r.exit_code == 2 and "not empty" in r.output and (other / "x.txt").read_text() == "mine"


def test_each_agent_is_evaluated_right_after_its_training():
    cmds = plan(SCALES["cpu"])["agents"]
    trains = [i for i, c in enumerate(cmds) if c[1] == "train"]
    for i, j in zip(trains, trains[1:] + [len(cmds)]):
        run = cmds[i][cmds[i].index("--out") + 1]
        evals = cmds[i + 1:j]
        assert evals and all(c[1] == "eval" and c[c.index("--agent") + 1].startswith(run + "/") for c in evals)
    assert [c[-1] for c in plan(SCALES["cpu"])["evaluations"]] == ["eval/baselines-detector"]


def _small_files(src, dst):
    """A run folder as carried to another machine: without its checkpoints and the dataset's images and COCO files."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("*.pt", "images", "annotations"))


def test_a_run_moves_to_another_machine_with_its_small_files(smoke, tmp_path):
    out = tmp_path / "moved"
    _small_files(smoke, out)
    # the run moved after the agents stage's last training, before that agent's evaluation
    cmds = json.loads((out / "stages" / "agents.json").read_text())["commands"]
    k = max(i for i, c in enumerate(cmds) if c.startswith("berryrl train "))
    agent = cmds[k].split("--out ")[1].split()[0]
    for c in cmds[k + 1:]:
        shutil.rmtree(out / c.split("--out ")[1].split()[0])
    (out / "stages" / "agents.json").unlink()
    (out / "stages" / "agents.partial.json").write_text(json.dumps({"done": cmds[:k + 1], "minutes": 1.0}))
    (out / agent / "progress.csv").write_text("the earlier training's\n")
    rewritten = ("stages", "logs", "figures", "stats")  # the markers, the logs and the report's files
    kept = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name not in (
        "REPORT.md", "report.json") and p.relative_to(out).parts[0] not in rewritten}
    r = run("reproduce", "--out", out, "--scale", "smoke")
    assert r.exit_code == 0, r.output
    assert "made again in remake/dataset" in r.output and "made again in remake/detector" in r.output
    # the dataset and the detector made again, the same bytes; the folder's own files as they were
    made = [p.relative_to(smoke) for d in ("images", "annotations") for p in (smoke / "dataset" / d).rglob("*") if p.is_file()]
    assert made and all((out / f).read_bytes() == (smoke / f).read_bytes() for f in made)
    assert (out / "detector" / "best.pt").read_bytes() == (smoke / "detector" / "best.pt").read_bytes()
    assert not (out / "remake").exists()
    for f, data in kept.items():
        if f.parts[0] != "agents" or f.parts[1] != Path(agent).name:
            assert (out / f).read_bytes() == data, f
    # the agent that had no checkpoint for its evaluation: trained again, the earlier training kept aside
    assert (out / "agents" / "lost" / f"{Path(agent).name}.1" / "progress.csv").read_text() == "the earlier training's\n"
    assert (out / agent / "best.pt").exists()
    for c in cmds[k + 1:]:
        assert (out / c.split("--out ")[1].split()[0] / "results.json").exists()
    assert json.loads((out / "stages" / "agents.json").read_text())["ran_now"] == cmds[k:]
    assert json.loads((out / "stages" / "detector.json").read_text())["products"] == \
        json.loads((smoke / "stages" / "detector.json").read_text())["products"]


def test_a_moved_run_whose_files_come_out_other_stops_in_one_line(smoke, tmp_path):
    out = tmp_path / "other"
    shutil.copytree(smoke, out, ignore=shutil.ignore_patterns("best.pt", "last.pt"))  # the dataset came along
    mark_path = out / "stages" / "detector.json"
    mark = json.loads(mark_path.read_text())
    assert set(mark["products"]) == {"detector/best.pt"}
    mark["products"]["detector/best.pt"] = "0" * 64  # as if trained on another machine type
    mark_path.write_text(json.dumps(mark))
    (out / "stages" / "evaluations.json").unlink()
    shutil.rmtree(out / "eval" / "baselines-detector")  # a command still to run that needs the detector
    before = sorted(p.relative_to(out) for p in (out / "detector").rglob("*"))
    r = run("reproduce", "--out", out, "--scale", "smoke")
    errors = [line for line in r.output.splitlines() if line.startswith("error:")]  # beside the progress lines
    assert r.exit_code == 2 and len(errors) == 1 and "Traceback" not in r.output, r.output
    assert "other bytes: detector/best.pt" in errors[0] and "remake" in errors[0]
    assert sorted(p.relative_to(out) for p in (out / "detector").rglob("*")) == before  # nothing moved in
    assert (out / "remake" / "detector" / "detector" / "best.pt").exists()  # what was made, kept to look at


def _lowest():
    """This machine's SIMD level held at its lowest (numpy's baseline, torch's DEFAULT kernels), or skip."""
    here = simd.level()
    if here["torch_cpu"] not in ("AVX2", "AVX512"):
        pytest.skip(f"torch's kernels here are {here['torch_cpu']}: no lower level to hold")
    return {**here, "numpy_targets": [], "opencv_targets": [], "torch_cpu": "DEFAULT", "bf16": False}


def test_a_stage_made_at_a_lower_simd_level_is_made_again_at_it(smoke, tmp_path):
    low = _lowest()
    out = tmp_path / "low"
    shutil.copytree(smoke, out, ignore=shutil.ignore_patterns("best.pt", "last.pt"))
    mark_path = out / "stages" / "detector.json"
    mark = json.loads(mark_path.read_text())
    mark["simd"] = low  # as if trained on a CPU without AVX2
    mark["products"]["detector/best.pt"] = "0" * 64  # whose bytes these are not
    mark_path.write_text(json.dumps(mark))
    (out / "stages" / "evaluations.json").unlink()
    shutil.rmtree(out / "eval" / "baselines-detector")
    r = run("reproduce", "--out", out, "--scale", "smoke")
    errors = [line for line in r.output.splitlines() if line.startswith("error:")]
    assert r.exit_code == 2 and len(errors) == 1, r.output
    assert f"made at {simd.describe(low)}, here {simd.describe(simd.level())}" in errors[0]
    log = (out / "logs" / "evaluations.log").read_text()
    assert "held there here (" in log and "ATEN_CPU_CAPABILITY='default'" in log
    # the detector was trained again at that level, not at this machine's (torch's kernels round otherwise)
    assert (out / "remake" / "detector" / "detector" / "best.pt").read_bytes() != (smoke / "detector" / "best.pt").read_bytes()


def test_a_stage_begun_at_a_lower_simd_level_goes_on_at_it(tmp_path, monkeypatch):
    from berryrl.reproduce import stages

    low = _lowest()
    out = tmp_path / "begun"
    reproduce(out, "smoke", stages=[], progress=None)  # the folder made, no stage run
    partial = out / "stages" / "dataset.partial.json"  # as a machine without AVX2 leaves a cut collection
    partial.write_text(json.dumps({"stage": "dataset", "done": [], "minutes": 0.0, "simd": low}))
    calls, real_run = [], stages._run

    def spy(cmd, where, log, env):  # each command's environment, and the partial marker as it runs
        calls.append((env, json.loads(partial.read_text()) if partial.exists() else None))
        return real_run(cmd, where, log, env)

    monkeypatch.setattr(stages, "_run", spy)
    reproduce(out, "smoke", stages=["dataset"], progress=None)
    assert calls and all(env.get("ATEN_CPU_CAPABILITY") == "default" and env.get("OPENCV_CPU_DISABLE")
                         and set(env["NPY_DISABLE_CPU_FEATURES"].split()) >= set(simd.level()["numpy_targets"])
                         for env, _ in calls)  # the collection ran held at the level it began at
    assert "held there here (" in (out / "logs" / "dataset.log").read_text()
    assert json.loads((out / "stages" / "dataset.json").read_text())["simd"] == low and not partial.exists()
    calls.clear()
    fresh = tmp_path / "fresh"  # a stage begun here records this machine's level before its first command
    partial = fresh / "stages" / "dataset.partial.json"
    reproduce(fresh, "smoke", stages=["dataset"], progress=None)
    assert calls[0][1]["simd"] == simd.level() and "ATEN_CPU_CAPABILITY" not in calls[0][0]
    assert json.loads((fresh / "stages" / "dataset.json").read_text())["simd"] == simd.level()


@pytest.mark.parametrize("simd_of", ["other-versions", "malformed"])
def test_a_stage_begun_at_a_level_this_machine_cannot_go_on_at_is_refused(tmp_path, simd_of):
    out = tmp_path / "begun"
    reproduce(out, "smoke", stages=[], progress=None)
    partial = out / "stages" / "dataset.partial.json"  # a collection cut on a machine of other libraries
    (out / "dataset").mkdir()
    (out / "dataset" / "part.txt").write_text("what the cut collection wrote")
    begun = {**simd.level(), "torch": "0.0"} if simd_of == "other-versions" else "AVX2"
    partial.write_text(json.dumps({"stage": "dataset", "done": [], "minutes": 0.0, "simd": begun}))
    r = run("reproduce", "--out", out, "--scale", "smoke", "--stage", "dataset")
    errors = [line for line in r.output.splitlines() if line.startswith("error:")]
    assert r.exit_code == 2 and len(errors) == 1 and "Traceback" not in r.output, r.output
    assert ("cannot go on at it" in errors[0] and "torch 0.0" in errors[0]) if simd_of == "other-versions" else \
        "simd is not a SIMD level" in errors[0]
    assert (out / "dataset" / "part.txt").exists() and json.loads(partial.read_text())["simd"] == begun  # kept
    assert not (out / "stages" / "dataset.json").exists()


def test_a_held_environment_drops_npy_enable_and_keeps_bf16_off(tmp_path):
    import io
    import subprocess
    import sys

    from berryrl.reproduce import stages

    low = _lowest()
    env, got, why = stages._held(low, {**os.environ, "NPY_ENABLE_CPU_FEATURES": " ".join(simd.level()["numpy_targets"])},
                                 io.StringIO(), "dataset", tmp_path / "x.json")
    assert why is None and got == low and "NPY_ENABLE_CPU_FEATURES" not in env
    code = "import json; from berryrl.reproduce.simd import level; print(json.dumps(level()))"
    ran = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert json.loads(ran.stdout) == low  # numpy loads (both variables at once stop it), at that level
    here = simd.level()
    if not here["bf16"]:
        pytest.skip("this CPU has no native bf16 to keep off")
    extra, why = simd.env_for({**here, "bf16": False})  # made on an AVX-512 CPU without bf16: fp32 there
    assert why is None and extra == {"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_VNNI"}
    code = "from berrydet.device import native_bf16; print(native_bf16())"
    ran = subprocess.run([sys.executable, "-c", code], env={**os.environ, **extra}, capture_output=True, text=True,
                         check=True)
    assert ran.stdout.strip() == "False"  # --precision auto trains in fp32 there, as that CPU did


def test_simd_levels_held_in_a_subprocess_and_refused_above_this_machine():
    import subprocess
    import sys

    low = _lowest()
    extra, why = simd.env_for(low)
    assert why is None and extra["ATEN_CPU_CAPABILITY"] == "default" and extra["ONEDNN_MAX_CPU_ISA"] == "SSE41"
    code = "import json; from berryrl.reproduce.simd import level; print(json.dumps(level()))"
    got = subprocess.run([sys.executable, "-c", code], env={**os.environ, **extra}, capture_output=True, text=True,
                         check=True)
    assert json.loads(got.stdout) == low  # numpy and torch in the subprocess compute at that level
    here = simd.level()
    assert simd.env_for(here) == ({}, None) and simd.env_for(None) == ({}, None)
    assert "lacks" in simd.env_for({**here, "numpy_targets": [*here["numpy_targets"], "NOT_A_CPU"]})[1]
    above = {**low, "torch_cpu": "AVX512"}
    assert "kernels" in simd.env_for(above, {**here, "torch_cpu": "AVX2"})[1]
    assert "made it" in simd.env_for({**here, "torch": "0.0"})[1]
    assert "numpy build" in simd.env_for({**here, "numpy_targets": ["NOT_A_TARGET"]})[1]
    assert "baseline" in simd.env_for({**here, "numpy_baseline": ["X86_V4"]})[1]
    assert "OpenCV 0.0" in simd.env_for({**here, "opencv": "0.0"})[1]
    assert "bf16" in simd.env_for({**here, "bf16": True}, {**here, "bf16": False})[1]
    old = {k: here[k] for k in ("numpy", "numpy_targets", "torch", "torch_cpu")}  # a marker of before: no more fields
    assert simd.env_for(old) == ({}, None)
    for bad in ("AVX2", {**here, "numpy_targets": "X86_V3"}, {"numpy": "2"}):
        with pytest.raises(ValueError):
            simd.env_for(bad)


def test_dry_run_lists_every_stage():
    r = run("reproduce", "--out", "unused", "--scale", "cpu", "--dry-run")
    assert r.exit_code == 0
    for stage in STAGES[:-1]:
        assert f"# {stage}" in r.output
    # the cpu scale's oracle: the paper's tiny YOLOv2 at width 0.5 (the config yolov2), 6 epochs
    assert "berrydet train dataset --out detector --config yolov2 --width 0.5 --epochs 6" in r.output
    assert "--preset berry" in r.output and "--preset modern" in r.output


def test_a_scale_says_what_it_costs_before_it_runs(tmp_path):
    """The training budgets are a floor under a run's time: the cpu scale's 5 seeds x (25 + 25 + 25) minutes,
    printed with the measured time of a whole run before any command; a scale of steps says it has none."""
    cpu = SCALES["cpu"]
    assert cpu.trainings() == 15 and cpu.training_minutes() == 5 * (25 + 25 + 25)
    assert SCALES["smoke"].training_minutes() is None
    r = run("reproduce", "--out", "unused", "--scale", "cpu", "--dry-run")
    head = r.output.splitlines()[:2]
    assert head[0] == "# scale cpu: 15 agent trainings, 375 min of training budgets (--max-minutes) before any evaluation"
    assert head[1].startswith("# measured: about 7.5 h") and "docs/experiments/" in head[1]
    assert (Path(__file__).parents[1] / head[1].rsplit("(", 1)[1].rstrip(")")).exists()  # the record it names

    heard, other = [], tmp_path / "other"
    other.mkdir()
    (other / "x.txt").write_text("mine")
    with pytest.raises(RLError):  # a run states them once its folder is known to be its own, never before an error
        reproduce(other, "smoke", progress=heard.append)  # refused after the scale is known, at the folder check
    assert heard == []
