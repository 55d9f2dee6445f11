"""The evaluation protocol (berryrl.protocol) and the statistics over seeds and plants (berryrl.rlstats):
the plant sets, the refusals, the bootstrap against rliable's own, pooling and its refusals, and
``berryrl stats`` and ``berryrl eval --plants test`` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from berryrl.cli import main
from berryrl.episode import Episode
from berryrl.errors import RLError


# ---------------------------------------------------------------------------------------------------
# the protocol
# ---------------------------------------------------------------------------------------------------
def test_the_plant_sets_are_disjoint_and_the_test_plants_are_new():
    from berryrl import protocol as P

    spans = sorted([(0, P.TRAIN_PLANT_END, "train")] + [(s.base, s.base + s.capacity, s.name)
                                                        for s in P.PLANT_SETS.values()])
    for (a0, a1, _), (b0, b1, _) in zip(spans, spans[1:]):
        assert a1 <= b0  # disjoint, in order
    assert spans[-1][1] <= 1 << 31
    # the evaluation and validation plants every earlier record used are where they were
    assert P.EVAL_PLANT_BASE == 1 << 30 and P.VALID_PLANT_BASE == (1 << 30) + (1 << 29)
    assert P.plant_set_of(P.TEST_PLANT_BASE + 5) == "test" and P.plant_set_of(12) == "train"
    assert P.plant_set_of(P.VALID_PLANT_BASE + 99) == "validation"
    assert list(P.plant_range("test", 3, 2)) == [P.TEST_PLANT_BASE + 2, P.TEST_PLANT_BASE + 3, P.TEST_PLANT_BASE + 4]
    with pytest.raises(RLError, match="into the test plants"):  # a range overlapping the next set's ids
        P.plant_range("evaluation", 100, P.PLANT_SETS["evaluation"].capacity - 50)
    with pytest.raises(RLError, match="into the validation plants"):
        P.plant_range("test", 10, P.PLANT_SETS["test"].capacity - 1)
    # the final-test plants evaluate the rule's checkpoint only: another one is a choice
    rule_file = P.CHECKPOINT_FILES[P.CHECKPOINT_RULE]
    other = next(f for k, f in P.CHECKPOINT_FILES.items() if k != P.CHECKPOINT_RULE)
    P.check_final_test("test", f"runs/x/{rule_file}")
    P.check_final_test("validation", f"runs/x/{other}")
    for bad in (f"runs/x/{other}", "runs/x/checkpoints/agent-5000.pt"):
        with pytest.raises(RLError, match="checkpoint rule"):
            P.check_final_test("test", bad)
    assert P.checkpoint_kind("r/best.pt") == "best" and P.checkpoint_kind("r/checkpoints/agent.pt") == "agent.pt"


def test_checkpoint_rule_names_a_file_of_the_run(tmp_path):
    from berryrl import protocol as P

    (tmp_path / "agent.pt").write_bytes(b"x")
    assert P.checkpoint_of(tmp_path, "last") == tmp_path / "agent.pt"
    with pytest.raises(RLError, match="no best.pt"):
        P.checkpoint_of(tmp_path, "best")
    assert P.CHECKPOINT_RULE in P.CHECKPOINT_FILES


def test_profile_colours_are_distinct_for_every_row():
    from matplotlib.colors import to_rgba

    from berryrl.rlstats import profile_colors

    assert profile_colors(3) == ["C0", "C1", "C2"]  # ten rows or fewer: the plots as before
    for n in (10, 11, 20, 27):  # the cpu report has 11 rows; C10 would repeat C0
        cols = [to_rgba(c) for c in profile_colors(n)]
        assert len(cols) == n and len(set(cols)) == n, n


# ---------------------------------------------------------------------------------------------------
# the statistics against rliable's
# ---------------------------------------------------------------------------------------------------
def test_probability_of_improvement_is_rliables():
    from rliable import metrics

    from berryrl.rlstats import probability_of_improvement

    rng = np.random.default_rng(0)
    x, y = rng.integers(0, 6, (5, 40)).astype(float), rng.integers(0, 6, (3, 40)).astype(float)  # ties included
    assert probability_of_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
    assert probability_of_improvement(x, x) == pytest.approx(0.5)
    assert probability_of_improvement(x + 10, y) == 1.0


def test_iqm_is_rliables_and_the_bootstrap_interval_matches_rliables():
    from rliable import library as rly
    from rliable import metrics

    from berryrl.rlstats import bootstrap, iqm

    rng = np.random.default_rng(1)
    s = rng.normal(0, 1, (5, 60)) + rng.normal(0, 2, (1, 60))  # plants differ more than seeds
    assert iqm(s) == pytest.approx(float(metrics.aggregate_iqm(s)))
    point, (lo, hi) = bootstrap([s], np.mean, reps=4000, seed=0)
    state = np.random.get_state()
    np.random.seed(0)
    pts, cis = rly.get_interval_estimates({"a": s}, lambda x: np.array([metrics.aggregate_mean(x)]),
                                          task_bootstrap=True, reps=4000)
    np.random.set_state(state)
    assert point == pytest.approx(float(pts["a"][0]))
    width = cis["a"][1, 0] - cis["a"][0, 0]
    assert abs(lo - cis["a"][0, 0]) < 0.1 * width and abs(hi - cis["a"][1, 0]) < 0.1 * width
    # the same seed, the same interval; no draw from numpy's global generator
    before = np.random.get_state()[1].copy()
    assert bootstrap([s], np.mean, reps=500, seed=3) == bootstrap([s], np.mean, reps=500, seed=3)
    assert (np.random.get_state()[1] == before).all()


# ---------------------------------------------------------------------------------------------------
# rows pooled from evaluation folders
# ---------------------------------------------------------------------------------------------------
def _run_dir(root, name, seed, **train):
    run = root / name
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"preset": "berry", "ddpg": {"gamma": 0.95}, "env": {"image_size": 64},
                                                 "train": {"seed": seed, "out": str(run), "steps": 100, **train}}))
    return run


def _eval_dir(root, name, agent, returns, firsts, policy="agent", seed=0, plants=None, **meta_fields):
    from berryrl.report import write_results

    plants = plants or [(1 << 30) + (1 << 28) + k for k in range(len(returns))]
    eps = [Episode(policy, k, p, float(r), 20, int(f), False, []) for k, (p, r, f) in enumerate(zip(plants, returns, firsts))]
    meta = {"agent": str(agent / "best.pt") if agent else None, "oracle": "truth", "plants": "test", "seed": seed,
            "env": {"max_steps": 100}, "agent_checkpoint": "best", **meta_fields}
    if agent:
        meta["agent_run"] = json.loads((agent / "config.json").read_text())
    write_results(root / name, eps, [{"policy": policy}], meta)
    return root / name


def _baselines(root, n, rng):
    from berryrl.report import write_results
    from berryrl.stats import BASELINES

    plants = [(1 << 30) + (1 << 28) + k for k in range(n)]
    eps = []
    for i, b in enumerate(BASELINES):
        eps += [Episode(b, k, p, float(rng.normal(i, 1)), 20, int(rng.integers(-1, 20)), False, []) for k, p in enumerate(plants)]
    write_results(root / "base", eps, [{"policy": b} for b in BASELINES],
                  {"agent": None, "oracle": "truth", "plants": "test", "seed": 0, "env": {"max_steps": 100}})
    return root / "base"


def test_stats_pools_every_seed_and_compares_with_intervals(tmp_path):
    rng = np.random.default_rng(0)
    n = 40
    base = _baselines(tmp_path, n, rng)
    plant_effect = rng.normal(0, 3, n)
    for seed in range(5):  # a clearly better agent: return 20 above the best baseline, reward at step 3
        run = _run_dir(tmp_path / "runs", f"ours-s{seed}", seed)
        _eval_dir(tmp_path / "eval", f"ours-s{seed}", run, 25 + plant_effect + rng.normal(0, 1, n), [3] * n)
    r = CliRunner().invoke(main, ["stats", "--baselines", str(base), "--row", f"ours={tmp_path}/eval/ours-s*",
                                  "--reps", "300", "--out", str(tmp_path / "st")], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    got = json.loads((tmp_path / "st" / "stats.json").read_text())
    ours = next(x for x in got["rows"] if x["row"] == "ours")
    assert ours["runs"] == 5 and ours["seeds"] == [0, 1, 2, 3, 4] and ours["plants"] == n
    lo, hi = ours["return"]["mean_ci95"]
    assert lo < ours["return"]["mean"] < hi
    assert ours["steps"]["mean"] == 3.0
    best = [c for c in got["comparisons"] if c["best_baseline"]]
    assert len(best) == 1 and best[0]["versus"] == "proportional_detector"  # the highest mean return here
    c = best[0]
    assert c["return"]["probability_of_improvement"] > 0.99 and c["return"]["difference_ci95"][0] > 0
    assert c["steps"]["mean_difference"] < 0  # faster
    for f in ("stats.csv", "improvement.csv", "profile_return.png", "profile_steps.png"):
        assert (tmp_path / "st" / f).stat().st_size > 0
    assert "P(improvement)" in r.output and "95 % stratified bootstrap" in r.output
    # a baseline that never rewards counts max_steps + 1 steps on every plant
    from berryrl.rlstats import load_baselines

    rows = load_baselines(base)
    assert rows[0].scores["steps"].max() <= 101 and rows[0].runs == 1


def test_stats_refuses_mixing_configurations_or_plants(tmp_path):
    rng = np.random.default_rng(0)
    a = _eval_dir(tmp_path / "eval", "a", _run_dir(tmp_path / "runs", "a", 0), rng.normal(0, 1, 4), [2] * 4)
    b = _eval_dir(tmp_path / "eval", "b", _run_dir(tmp_path / "runs", "b", 1, steps=200), rng.normal(0, 1, 4), [2] * 4)
    c = _eval_dir(tmp_path / "eval", "c", _run_dir(tmp_path / "runs", "c", 2), rng.normal(0, 1, 4), [2] * 4,
                  plants=[(1 << 30) + k for k in range(4)])
    d = _eval_dir(tmp_path / "eval", "d", _run_dir(tmp_path / "runs", "d", 3), rng.normal(0, 1, 4), [2] * 4)
    for rows, msg in (([f"x={a},{b}"], "pools different configurations.*train.steps"),
                      ([f"x={a},{c}"], "did not run the same episodes"),
                      ([f"x={a}", f"x={d}"], "row names must differ"),
                      (["x"], "NAME=FOLDER"),
                      ([f"x={tmp_path}/nothing*"], "no folder matches")):
        r = CliRunner().invoke(main, ["stats", *[a for row in rows for a in ("--row", row)], "--out", str(tmp_path / "o")])
        assert r.exit_code == 2, r.output
        assert len(r.output.strip().splitlines()) == 1 and __import__("re").search(msg, r.output), r.output
    assert not (tmp_path / "o").exists()  # nothing written
    # the same configuration over seeds (a rerun of a seed too: a new training) pools, by seed
    e = _eval_dir(tmp_path / "eval", "e", _run_dir(tmp_path / "runs", "e", 3), rng.normal(0, 1, 4), [2] * 4)
    from berryrl.rlstats import expand, load_row

    row = load_row("x", [str(d), str(a), str(e)])
    assert row.runs == 3 and row.seeds == [0, 3, 3]
    assert row.scores["return"].shape == (3, 4)
    # the same checkpoint evaluated twice is one run: refused, and one folder named twice counts once
    again = _eval_dir(tmp_path / "eval", "again", tmp_path / "runs" / "d", rng.normal(0, 1, 4), [2] * 4)
    with pytest.raises(RLError, match="the same checkpoint of the same run"):
        load_row("x", [str(d), str(again)])
    # two records' trainings of one command have run folders of the same name: their checkpoints' digests
    # tell them apart (two runs), and the same digest is the same checkpoint again (refused)
    run = _run_dir(tmp_path / "runs", "f", 0)
    f1, f2, f3 = (_eval_dir(tmp_path / "eval", n, run, rng.normal(0, 1, 4), [2] * 4, agent_sha256=h)
                  for n, h in (("f1", "1" * 64), ("f2", "2" * 64), ("f3", "1" * 64)))
    assert load_row("x", [str(f1), str(f2)]).runs == 2
    with pytest.raises(RLError, match="the same checkpoint of the same run"):
        load_row("x", [str(f1), str(f3)])
    assert expand([str(tmp_path / "eval" / "a*"), str(tmp_path / "eval" / "a") + "/"]) == [
        str(tmp_path / "eval" / "a"), str(tmp_path / "eval" / "again")]


def test_eval_on_the_test_plants_names_them(tmp_path):
    from berryrl.protocol import TEST_PLANT_BASE

    out = tmp_path / "ev"
    r = CliRunner().invoke(main, ["eval", "--oracle", "truth", "--episodes", "2", "--plants", "test", "--first-plant", "3",
                                  "--policies", "downward", "--render-size", "48", "--max-steps", "4", "--workers", "1",
                                  "--trajectories", "0", "--quiet", "--out", str(out)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    meta = json.loads((out / "results.json").read_text())["meta"]
    assert meta["plants"] == "test" and meta["plant_ids"] == [TEST_PLANT_BASE + 3, TEST_PLANT_BASE + 4]
    ids = [int(line.split(",")[2]) for line in (out / "episodes.csv").read_text().splitlines()[1:]]
    assert ids == [TEST_PLANT_BASE + 3, TEST_PLANT_BASE + 4]
    r = CliRunner().invoke(main, ["eval", "--oracle", "truth", "--episodes", "5", "--plants", "evaluation",
                                  "--first-plant", str((1 << 28) - 2), "--out", str(tmp_path / "bad")])
    assert r.exit_code == 2 and "into the test plants" in r.output and not (tmp_path / "bad").exists()
    # a final-test evaluation asked for another checkpoint than the rule's: refused before anything runs
    from berryrl.protocol import CHECKPOINT_FILES, CHECKPOINT_RULE

    other = next(f for k, f in CHECKPOINT_FILES.items() if k != CHECKPOINT_RULE)
    r = CliRunner().invoke(main, ["eval", "--oracle", "truth", "--agent", str(tmp_path / "run" / other), "--plants",
                                  "test", "--out", str(tmp_path / "bad")])
    assert r.exit_code == 2 and "checkpoint rule" in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()
