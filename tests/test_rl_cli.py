"""berryrl's CLI and evaluation, end to end at tiny sizes."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from berryrl.cli import main
from berryrl.episode import Episode
from berryrl.stats import fixation, mean_ci95, paired_first_reward, summarize

TINY = ["--image-size", "24", "--render-size", "48", "--max-steps", "8"]


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("rl") / "run"
    r = run("train", "--oracle", "truth", *TINY, "--preset", "paper", "--steps", 40, "--warmup", 16, "--serial",
            "--gamma", 0.9, "--out", out, "--quiet", "--checkpoint-every", 20, "--validate-episodes", 1,
            "--keep-checkpoints")
    assert r.exit_code == 0, r.output
    return out


def test_train_writes_a_run_folder(trained):
    for f in ("agent.pt", "best.pt", "validation.csv", "progress.csv", "returns.png", "config.json"):
        assert (trained / f).exists()
    val = list(csv.DictReader(open(trained / "validation.csv")))
    assert [int(v["step"]) for v in val] == [20, 40]
    kept = sorted(p.name for p in (trained / "checkpoints").iterdir())
    assert kept == ["agent-0000020.pt", "agent-0000040.pt"]
    from berryrl.checkpoint import load_agent

    (last, c_last), (final, c_final) = load_agent(trained / "checkpoints" / kept[-1]), load_agent(trained / "agent.pt")
    assert c_last["extra"]["steps"] == c_final["extra"]["steps"] == 40
    assert all(torch.equal(a, b) for a, b in zip(last.actor.state_dict().values(), final.actor.state_dict().values()))
    rows = list(csv.DictReader(open(trained / "progress.csv")))
    assert rows and int(rows[-1]["step"]) <= 40
    cfg = json.loads((trained / "config.json").read_text())
    assert cfg["ddpg"]["preset"] == "paper" and cfg["env"]["image_size"] == 24 and cfg["ddpg"]["gamma"] == 0.9


def test_train_resume_continues(trained, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(trained, out)
    args = ["train", "--oracle", "truth", *TINY, "--preset", "paper", "--steps", 50, "--warmup", 16, "--serial",
            "--out", out, "--quiet", "--resume"]
    r = run(*args)  # without the run's --gamma 0.9: another configuration, refused, naming the difference
    assert r.exit_code == 2 and "gamma" in r.output and "Traceback" not in r.output
    r = run(*args, "--gamma", 0.9, "--observe-boxes", 1)  # another observation: refused, not a shape error
    assert r.exit_code == 2 and "observe_boxes: 0 there, 1 here" in r.output and "Traceback" not in r.output
    r = run(*args, "--gamma", 0.9)
    assert r.exit_code == 0, r.output
    assert json.loads(r.output[r.output.index("{"):])["steps"] == 50


def test_a_run_from_before_the_presets_resumes_with_its_preset_named(trained, tmp_path):
    """An agent.pt written before the presets existed (berryrl train then defaulted to the preset paper, its
    environment dict had no renderer or oracle size) is refused without --preset paper, naming the preset,
    and resumes with it; an evaluation takes it as it is."""
    import shutil

    from berryrl.checkpoint import load_agent

    out = tmp_path / "old"
    shutil.copytree(trained, out)
    _, c = load_agent(out / "agent.pt")
    c["env"] = {k: v for k, v in c["env"].items() if k not in ("renderer", "oracle_size")}
    torch.save(c, out / "agent.pt")
    args = ["train", "--oracle", "truth", *TINY, "--steps", 50, "--warmup", 16, "--serial", "--gamma", 0.9,
            "--out", out, "--quiet", "--resume"]
    r = run(*args)  # the default preset is berry now
    assert r.exit_code == 2 and "preset: 'paper' there, 'berry' here" in r.output and "\n" not in r.output.strip()
    r = run(*args, "--preset", "paper")
    assert r.exit_code == 0, r.output
    r = run("eval", "--agent", out / "agent.pt", "--oracle", "truth", "--episodes", 1, "--workers", 1, "--quiet",
            "--trajectories", 0, "--max-steps", 4, "--policies", "agent", "--out", tmp_path / "ev")
    assert r.exit_code == 0, r.output


@pytest.mark.slow
def test_eval_every_policy_on_the_same_plants(trained, tmp_path):
    out = tmp_path / "ev"
    r = run("eval", "--agent", trained / "agent.pt", "--oracle", "truth", "--episodes", 3, "--out", out, "--workers", 1,
            "--quiet", "--trajectories", 2, "--max-steps", 8)
    assert r.exit_code == 0, r.output
    for f in ("results.csv", "results.json", "episodes.csv", "trajectories.json", "avg_return.png",
              "timesteps_to_reward.png", "trajectories_agent.png", "trajectories_hybrid.png"):
        assert (out / f).exists(), f
    res = json.loads((out / "results.json").read_text())
    names = [p["policy"] for p in res["policies"]]
    assert names == ["random", "random_in_bounds", "downward", "frozen_detector", "proportional_detector", "agent",
                     "hybrid"]
    eps = list(csv.DictReader(open(out / "episodes.csv")))
    plants = {n: [e["plant_id"] for e in eps if e["policy"] == n] for n in names}
    assert all(p == plants["random"] for p in plants.values()) and len(plants["random"]) == 3
    assert int(plants["random"][0]) >= 1 << 30  # unseen plants
    assert res["meta"]["env"]["image_size"] == 24  # the agent's observation settings
    h = res["meta"]["headline"]
    assert {"agent_beats_every_baseline_on_steps", "hybrid_beats_every_baseline_on_return"} <= set(h)
    # the same seeds give the same result, and a second worker does not change it
    r2 = run("eval", "--agent", trained / "agent.pt", "--oracle", "truth", "--episodes", 3, "--out", tmp_path / "ev2",
             "--workers", 2, "--quiet", "--trajectories", 0, "--policies", "downward,agent", "--max-steps", 8)
    assert r2.exit_code == 0, r2.output
    eps2 = list(csv.DictReader(open(tmp_path / "ev2" / "episodes.csv")))
    assert eps2 == [e for e in eps if e["policy"] in ("downward", "agent")]


def test_eval_runs_the_papers_episode_whatever_the_training_length(trained, tmp_path):
    """The fixture trained on 8-step episodes; eval runs 100 steps unless told otherwise."""
    out = tmp_path / "ev100"
    r = run("eval", "--agent", trained / "agent.pt", "--oracle", "truth", "--episodes", 1, "--out", out,
            "--workers", 1, "--quiet", "--trajectories", 0, "--policies", "downward")
    assert r.exit_code == 0, r.output
    (ep,) = list(csv.DictReader(open(out / "episodes.csv")))
    assert int(ep["length"]) == 100  # π3 descends to φ* and stays in J: a whole episode
    res = json.loads((out / "results.json").read_text())
    assert res["meta"]["env"]["max_steps"] == 100 and res["meta"]["env"]["image_size"] == 24
    r = run("eval", "--oracle", "truth", "--episodes", 1, "--out", tmp_path / "e0", "--max-steps", 0)
    assert r.exit_code == 2 and "--max-steps" in r.output


def test_eval_on_the_validation_plants_is_train_s_validation(trained, tmp_path):
    from berryrl.checkpoint import load_agent
    from berryrl.ddpg import validate
    from berryrl.env import VALID_PLANT_BASE, ViewpointEnv

    args = ["--oracle", "truth", "--episodes", 2, "--workers", 1, "--quiet", "--trajectories", 0, "--max-steps", 8]
    out = tmp_path / "val"
    r = run("eval", "--agent", trained / "agent.pt", *args, "--plants", "validation", "--policies", "agent",
            "--out", out)
    assert r.exit_code == 0, r.output
    eps = list(csv.DictReader(open(out / "episodes.csv")))
    assert [int(e["plant_id"]) for e in eps] == [VALID_PLANT_BASE, VALID_PLANT_BASE + 1]
    agent, c = load_agent(trained / "agent.pt")
    env = ViewpointEnv("truth", **{**{k: v for k, v in c["env"].items() if k != "oracle"}, "max_steps": 8})
    v = validate(env, agent, 2)  # the episodes berryrl train validates on, with the same seeds
    env.close()
    assert np.mean([float(e["return"]) for e in eps]) == pytest.approx(v["mean_return"], abs=1e-3)
    assert json.loads((out / "results.json").read_text())["meta"]["plants"] == "validation"
    r = run("eval", *args, "--render-size", 48, "--policies", "downward", "--out", tmp_path / "ev")
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["compare", str(out), str(tmp_path / "ev")])  # other plants: refused
    assert r.exit_code == 2 and "differ in plants)" in r.output and "Traceback" not in r.output, r.output
    r = run("eval", *args, "--render-size", 48, "--plants", "validation", "--policies", "downward", "--out",
            tmp_path / "vd")
    assert r.exit_code == 0, r.output
    r = run("compare", out, tmp_path / "vd")
    assert r.exit_code == 0 and "| downward |" in r.output, r.output


@pytest.mark.parametrize("args, msg", [
    (["train", "--steps", 10, "--out", "X"], "oracle"),
    (["train", "--detector", "nope.pt", "--steps", 10, "--out", "X"], "does not exist"),
    (["train", "--oracle", "truth", "--steps", 0, "--out", "X"], "--steps"),
    (["train", "--oracle", "truth", "--steps", 5, "--image-size", 4, "--out", "X"], "--image-size"),
    (["train", "--oracle", "truth", "--steps", 5, "--gamma", 1.5, "--out", "X"], "--gamma"),
    (["train", "--oracle", "truth", "--steps", 5, "--bc-weight", 1, "--out", "X"], "need --demos"),
    (["train", "--oracle", "truth", "--steps", 5, "--demos", -1, "--out", "X"], "--demos"),
    (["train", "--oracle", "truth", "--steps", 5, "--demo-planner", "path", "--out", "X"], "need --demos"),
    (["train", "--oracle", "truth", "--steps", 5, "--demos", 2, "--demo-miss-cost", 5, "--out", "X"],
     "--demo-planner path"),
    (["train", "--oracle", "truth", "--steps", 5, "--demos", 2, "--demo-planner", "path", "--demo-miss-cost", 0,
      "--out", "X"], "--demo-miss-cost"),
    (["eval", "--oracle", "truth", "--episodes", 1, "--out", "E", "--policies", "dance"], "unknown policy"),
    (["eval", "--oracle", "truth", "--agent", "missing.pt", "--episodes", 1, "--out", "E"], "does not exist"),
])
def test_bad_input_is_one_line_and_status_2(args, msg, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(main, [str(a) for a in args])
    assert r.exit_code == 2, r.output
    line = r.output.strip()
    assert msg in line and "\n" not in line and "Traceback" not in line


@pytest.mark.slow
def test_train_with_demonstrations_plans_once_and_resumes(tmp_path):
    out = tmp_path / "demo-run"
    args = ["train", "--oracle", "truth", *TINY, "--preset", "modern", "--warmup", 8, "--batch", 8, "--serial", "--quiet",
            "--demos", 3, "--validate-episodes", 0, "--out", out]
    r = run(*args, "--steps", 16)
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output[r.output.index("{"):])
    assert summary["demonstration_transitions"] > 0 and summary["updates"] == 8
    cfg = json.loads((out / "config.json").read_text())["ddpg"]
    assert cfg["demo_share"] == 0.25 and cfg["bc_weight"] == 0.4
    stamp = (out / "demos.npz").stat().st_mtime_ns
    r = run(*args, "--steps", 24, "--resume")
    assert r.exit_code == 0, r.output
    assert (out / "demos.npz").stat().st_mtime_ns == stamp  # read back, not planned again
    r = CliRunner().invoke(main, [str(a) for a in args[:-4] + ["--demos", 4, "--validate-episodes", 0, "--out", out,
                                                                "--steps", 30, "--resume"]])
    assert r.exit_code == 2 and "other settings" in r.output


@pytest.mark.slow
def test_train_with_path_demonstrations_keeps_the_search_path(tmp_path):
    from berryrl import demos as D
    from berryrl.planners import PATH_STEPS

    out = tmp_path / "path-run"
    args = ["train", "--oracle", "truth", *TINY, "--preset", "modern", "--warmup", 8, "--batch", 8, "--serial", "--quiet",
            "--demos", 2, "--demo-planner", "path", "--validate-episodes", 0, "--out", out]
    r = run(*args, "--steps", 12)
    assert r.exit_code == 0, r.output
    path = D.saved_search_path(out / "demos.npz")
    assert path[0] == (0, 0) and len(path) == PATH_STEPS + 1
    assert json.loads(r.output[r.output.index("{"):])["demonstration_transitions"] > 0
    r = CliRunner().invoke(main, [str(a) for a in args[:-8] + ["--demos", 2, "--validate-episodes", 0, "--out", out,
                                                                "--steps", 20, "--resume"]])
    assert r.exit_code == 2 and "other settings" in r.output  # the nearest planner's file is another file
    r = CliRunner().invoke(main, [str(a) for a in args + ["--demo-miss-cost", 5, "--steps", 20, "--resume"]])
    assert r.exit_code == 2 and "other settings" in r.output  # so is a path planned with another miss cost
    assert D._meta(2, 0, {}, "path", 5.0)["miss_cost"] == 5.0


def test_train_refuses_a_non_empty_run_folder(trained):
    r = CliRunner().invoke(main, ["train", "--oracle", "truth", *TINY, "--steps", "5", "--out", str(trained)])
    assert r.exit_code == 2 and "--resume" in r.output
    assert (trained / "agent.pt").exists()  # nothing already written is lost


def _ep(traj, policy="p", k=0):
    """An episode of (theta, phi, reward) poses, rewarded where the reward is R_detect = 1."""
    traj = [(th, ph, r, r == 1.0) for th, ph, r in traj]
    return Episode(policy, k, k, sum(r for _, _, r, _ in traj), len(traj) - 1, -1, False, traj)


def test_paired_first_reward_measures_both_on_the_plants_both_reward():
    firsts = {"a": [1, 3, -1, 5, 2, -1], "b": [1, 4, 2, -1, 5, -1]}
    res = [Episode(p, k, 100 + k, 0.0, 10, f, False) for p, fs in firsts.items() for k, f in enumerate(fs)]
    r = paired_first_reward(res, "a", "b")
    assert r["plants"] == 6 and r["plants_both_reward"] == 3  # plants 100, 101, 104
    assert r["a_mean_steps"] == pytest.approx(2.0) and r["b_mean_steps"] == pytest.approx(10 / 3)
    assert r["mean_difference"] == pytest.approx(-4 / 3) and r["difference_ci95"] > 0
    assert (r["a_faster"], r["b_faster"], r["ties"]) == (2, 0, 1)
    assert (r["only_a_rewards"], r["only_b_rewards"]) == (1, 1)
    rows = {row["policy"]: row for row in summarize(res)}  # the unpaired metric: each on its own plants
    assert rows["a"]["mean_steps_to_reward"] == pytest.approx(11 / 4) and rows["b"]["mean_steps_to_reward"] == 3.0


def test_compare_merges_eval_folders_that_ran_the_same_episodes(trained, tmp_path):
    args = ["--oracle", "truth", "--episodes", 2, "--workers", 1, "--quiet", "--trajectories", 0, "--max-steps", 12]
    r = run("eval", "--agent", trained / "agent.pt", *args, "--policies", "agent", "--out", tmp_path / "a")
    assert r.exit_code == 0, r.output
    r = run("eval", *args, "--render-size", 48, "--policies", "frozen_detector,downward", "--out", tmp_path / "b")
    assert r.exit_code == 0, r.output
    r = run("compare", tmp_path / "a", tmp_path / "b", "--out", tmp_path / "cmp.json")
    assert r.exit_code == 0, r.output
    assert "| frozen_detector |" in r.output and "| downward |" in r.output
    got = json.loads((tmp_path / "cmp.json").read_text())
    assert [c["b"] for c in got["comparisons"]] == ["downward", "frozen_detector"]  # in the evaluation's order
    assert all(c["plants"] == 2 for c in got["comparisons"])
    r = run("eval", *args, "--render-size", 64, "--policies", "downward", "--out", tmp_path / "c")
    assert r.exit_code == 0, r.output
    for bad, msg in [([tmp_path / "a", tmp_path / "c"], "render_size"), ([tmp_path / "a", "--policy", "hybrid"], "hybrid"),
                     ([tmp_path / "a", tmp_path / "b", "--against", "agent"], "agent"),
                     ([tmp_path / "nothing"], "not a berryrl eval folder")]:
        r = CliRunner().invoke(main, ["compare", *map(str, bad)])
        assert r.exit_code == 2 and msg in r.output and "Traceback" not in r.output, r.output


def test_fixation_rule():
    still = [(0.3, 0.8, 1.0)] * 60 + [(0.3 + 0.01 * i, 0.8, 1.0) for i in range(5)]
    assert fixation(_ep(still)) == "high"
    dim = [(0.3, 0.8, -0.1)] * 70
    assert fixation(_ep(dim)) == "low"
    walk = [(0.05 * i, 0.8, 1.0) for i in range(70)]
    assert fixation(_ep(walk)) == "none"
    assert fixation(_ep([(0.0, 0.5, 1.0)] * 40)) is None  # 39 steps: not a long episode


def test_summary_statistics():
    eps = [Episode("a", k, k, float(k), 10, k if k else -1, False, [(0, 0, 0, False)] * 11) for k in range(5)]
    row = summarize(eps)[0]
    m, ci = mean_ci95([0, 1, 2, 3, 4])
    assert row["mean_return"] == 2.0 and row["return_ci95"] == pytest.approx(ci)
    assert ci == pytest.approx(2.776 * math.sqrt(2.5) / math.sqrt(5), rel=1e-3)
    assert row["mean_steps_to_reward"] == 2.5 and row["episodes_without_reward"] == 1
    assert row["share_without_reward"] == 0.2 and np.isnan(mean_ci95([])[0])


def test_bench_first_moves_reports_each_checkpoint(trained, capsys):
    from research import first_moves as fm

    from berryrl.checkpoint import load_agent
    from berryrl.env import VALID_PLANT_BASE, ViewpointEnv, evaluation_options

    r = fm.first_moves(str(trained / "agent.pt"), 3)
    agent, c = load_agent(trained / "agent.pt")  # recomputed here: the start views the truth oracle rewards
    env = ViewpointEnv("truth", **evaluation_options({k: v for k, v in c["env"].items() if k != "oracle"}))
    starts = [env.reset(seed=k, options={"plant_id": VALID_PLANT_BASE + k}) for k in range(3)]
    env.close()
    hit = [o for o, info in starts if info["detected"]]
    assert r["steps"] == 40 and r["rewarded_starts"] == len(hit)
    assert np.allclose(r["stay_max_abs"], [np.abs(agent.act(o)).max() for o in hit])
    assert fm.main([str(trained / "agent.pt"), "--episodes", "2"]) == 0
    assert str(trained / "agent.pt") in capsys.readouterr().out
    assert fm.main([str(trained / "missing.pt")]) == 2


@pytest.mark.slow
def test_bench_select_snapshot_steps_rule_stops_episodes_at_the_first_reward(trained, tmp_path, capsys):
    from pathlib import Path

    from berryrl.env import VALID_PLANT_BASE, ViewpointEnv, evaluation_options
    from berryrl.evaluate import make_policies, run_episode
    from research import select_snapshot as mod

    snaps = sorted(str(p) for p in (trained / "checkpoints").iterdir())
    cache = tmp_path / "cache.json"
    mod.main([*snaps, "--rule", "steps", "--episodes", "2", "--workers", "1", "--cache", str(cache)])
    out = capsys.readouterr().out
    assert "chosen (steps)" in out and "frozen_detector" in out
    got = {(json.loads(k)["policy"], json.loads(k).get("snapshot")): v for k, v in json.loads(cache.read_text()).items()}
    assert all(json.loads(k)["until_first_reward"] for k in json.loads(cache.read_text()))
    assert len(got) == 5 + len(snaps)
    for snap in snaps[-1:]:  # the same mean steps to first reward as full evaluation episodes give
        env = ViewpointEnv("truth", **evaluation_options({k: v for k, v in torch.load(
            snap, map_location="cpu", weights_only=False)["env"].items() if k != "oracle"}))
        agent = next(p for p in make_policies(env, snap) if p.name == "agent")
        first = [run_episode(env, agent, k, 0, VALID_PLANT_BASE).first_reward for k in range(2)]
        env.close()
        hit = [f for f in first if f > 0]
        steps, share = got[("agent", str(Path(snap).resolve()))][2:]
        assert share == pytest.approx(1 - len(hit) / 2)
        assert (np.isnan(steps) and not hit) or steps == pytest.approx(np.mean(hit))


def test_headline_skips_a_baseline_never_rewarded():
    from berryrl.stats import headline

    firsts = {"random": [-1, -1, -1], "downward": [4, 6, -1], "frozen_detector": [2, -1, -1], "agent": [3, 3, 3],
              "hybrid": [2, 2, 2]}
    res = [Episode(p, k, 100 + k, float(10 - max(f, 0)), 10, f, False) for p, fs in firsts.items()
           for k, f in enumerate(fs)]
    h = headline(summarize(res), res)
    assert h["best_baseline_steps"] == {"policy": "frozen_detector", "steps": 2.0}  # random, never rewarded, skipped
    assert h["agent_beats_every_baseline_on_steps"] is False
    assert h["agent_vs_fastest_baseline_on_plants_both_reward"]["plants_both_reward"] == 1
    res = [r for r in res if r.policy != "frozen_detector"]
    h = headline(summarize(res), res)
    assert h["best_baseline_steps"]["policy"] == "downward" and h["agent_beats_every_baseline_on_steps"] is True
    res = [r for r in res if r.policy != "agent"] + [Episode("agent", k, 100 + k, -1.0, 10, -1, False)
                                                     for k in range(3)]
    assert headline(summarize(res))["agent_beats_every_baseline_on_steps"] is False  # never rewarded: beats none


@pytest.mark.slow
def test_bench_first_reward_bound_is_the_planners_and_resumes(tmp_path):
    import subprocess
    import sys

    from berryrl.env import EVAL_PLANT_BASE, ViewpointEnv
    from berryrl.planners import shortest_first_reward

    def bench(*args):  # as a user runs it: python -m, its pool pickles the module's own functions
        return subprocess.run([sys.executable, "-m", "research.first_reward_bound", *map(str, args)],
                              capture_output=True, text=True)

    out = tmp_path / "bound.csv"
    args = ["--image-size", 32, "--render-size", 48, "--episodes", 2, "--max-steps", 3, "--workers", 1, "--out", out]
    r = bench(*args)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(out)))
    assert [int(row["episode"]) for row in rows] == [0, 1]
    env = ViewpointEnv("truth", image_size=32, render_size=48)
    for k, row in enumerate(rows):  # the planner's own answer, plant by plant
        assert int(row["steps"]) == shortest_first_reward(env, EVAL_PLANT_BASE + k, 3, 2, k)[0]
    env.close()
    eps = tmp_path / "episodes.csv"  # an eval's episodes.csv: policy "p" rewarded on plant 0 at step 5 only
    eps.write_text("policy,episode,plant_id,return,length,first_reward,terminated,fixation\n"
                   f"p,0,{EVAL_PLANT_BASE},1.0,100,5,False,\np,1,{EVAL_PLANT_BASE + 1},-10.0,100,-1,False,\n")
    r = bench(*args, "--compare", eps)
    assert r.returncode == 0, r.stderr
    assert "plant   0:" not in r.stdout  # read back from --out, not planned again
    s0 = int(rows[0]["steps"])
    assert f"5.00 steps on the 1 plants it rewards; the planner {(s0 if s0 > 0 else 4):5.2f}" in r.stdout, r.stdout
    r = bench("--episodes", 0)
    assert r.returncode == 2 and r.stderr.strip().startswith("error:") and "Traceback" not in r.stderr


def test_compare_knows_a_detector_oracle_by_its_content_not_its_path(tmp_path, monkeypatch):
    from berryrl.errors import RLError
    from berryrl.report import VIEW_COLUMNS, merge_evals, file_sha256

    (tmp_path / "runs" / "repro" / "detector").mkdir(parents=True)
    det = tmp_path / "runs" / "repro" / "detector" / "best.pt"
    det.write_bytes(b"a detector")
    (tmp_path / "other.pt").write_bytes(b"another detector")

    def folder(name, meta, policy):
        f = tmp_path / "runs" / name
        f.mkdir(parents=True)
        (f / "results.json").write_text(json.dumps({"meta": {"seed": 0, "episodes": 1, "env": {}, **meta}}))
        with open(f / "episodes.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["policy", "episode", "plant_id", "return", "length", "first_reward", "terminated", *VIEW_COLUMNS])
            w.writerow([policy, 0, 7, 1.0, 5, 2, False, 0, 0, 0, 0])
        return f

    # written by berryrl eval now: the digest is in the meta, whatever the path says
    a = folder("a", {"oracle": "somewhere/else.pt", "oracle_sha256": file_sha256(det)}, "agent")
    # written before the digest was recorded: paths relative to where each evaluation ran
    b = folder("repro/eval/base", {"oracle": "detector/best.pt"}, "downward")
    monkeypatch.chdir(tmp_path)
    c = folder("c", {"oracle": "repro/detector/best.pt"}, "random")
    assert {e.policy for e in merge_evals([a, b, c])} == {"agent", "downward", "random"}
    d = folder("d", {"oracle": "other.pt"}, "random_in_bounds")
    with pytest.raises(RLError, match="oracle"):
        merge_evals([a, d])
    with pytest.raises(RLError, match="oracle"):
        merge_evals([a, folder("t", {"oracle": "truth"}, "random")])
