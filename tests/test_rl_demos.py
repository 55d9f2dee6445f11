"""berryrl's planner demonstrations and learning from them (DDPGfD + a Q-filtered BC term)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from berryrl import demos as D
from berryrl.ddpg import Agent, preset, train
from berryrl.replay import Replay
from berryrl.env import EVAL_PLANT_BASE, ViewpointEnv
from berryrl.errors import RLError
from berryrl.planners import reward_map, search_path, shortest_first_reward


def _env(**kw):
    return ViewpointEnv("truth", image_size=24, render_size=48, observe_confidence=True, **{"max_steps": 15, **kw})


@pytest.fixture(scope="module")
def planned():
    return D.collect_demonstrations(_env, 6, seed=3, max_steps=4)


def test_demonstration_plants_are_training_plants_and_reproducible():
    p = D.demonstration_plants(5, 50)
    assert p == D.demonstration_plants(5, 50) and p != D.demonstration_plants(6, 50)
    assert all(0 <= i < EVAL_PLANT_BASE for i in p)


def test_a_demonstration_walks_the_planners_line_then_stays(planned):
    assert planned, "no demonstration found on 6 plants"
    env = _env()
    for d in planned:
        k, th, ph, _ = shortest_first_reward(env, d.plant_id, 4, D.PLAN_GRID, d.seed)
        assert d.first_reward == k  # the reward where the planner found it, stepped for real
        acts = np.array([s[0] for s in d.steps])
        _, info = env.reset(seed=d.seed, options={"plant_id": d.plant_id})
        line = np.array([th - info["theta"], ph - info["phi"]]) / (k * env.config.action_bound)
        assert np.allclose(acts[0], line, atol=1e-6)  # k equal steps from j0 land on the planner's pose
        assert np.allclose(acts[:k], acts[0])  # one straight line
        assert np.all(acts[k:] == 0) and len(d.steps) == k + D.STAY_STEPS
        assert all(s[1] == env.config.r_detect for s in d.steps[k - 1:])  # the rewarded view, kept
        assert d.start["image"].dtype == np.uint8
    env.close()


def test_save_load_round_trip_and_bad_files(planned, tmp_path):
    D.save(tmp_path / "d.npz", planned, {"plants": 6})
    back = D.load(tmp_path / "d.npz", {"plants": 6})
    assert [b.plant_id for b in back] == [d.plant_id for d in planned]
    for a, b in zip(planned, back):
        assert np.array_equal(a.start["image"], b.start["image"])
        for sa, sb in zip(a.steps, b.steps):
            assert np.array_equal(sa[0], sb[0]) and sa[1] == sb[1] and sa[3:] == sb[3:]
            assert np.array_equal(sa[2]["image"], sb[2]["image"]) and np.allclose(sa[2]["joints"], sb[2]["joints"])
    with pytest.raises(RLError, match="other settings"):
        D.load(tmp_path / "d.npz", {"plants": 7})
    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(RLError, match="not a demonstrations file"):
        D.load(tmp_path / "bad.npz")
    assert not list(tmp_path.glob("*.part*"))


def test_bc_term_pulls_the_actor_to_the_demonstrated_actions():
    rng = np.random.default_rng(0)
    n = 16
    b = {"image": rng.integers(0, 256, (n, 16, 16, 3), dtype=np.uint8), "joints": rng.standard_normal((n, 3)).astype(np.float32),
         "action": np.tile(np.float32([0.8, -0.6]), (n, 1)), "ret": np.ones(n, np.float32),
         "discount": np.zeros(n, np.float32),
         "next_image": rng.integers(0, 256, (n, 16, 16, 3), dtype=np.uint8),
         "next_joints": rng.standard_normal((n, 3)).astype(np.float32), "demo": np.ones(n, bool)}
    gap = {}
    for w in (0.0, 1.0):
        agent = Agent(preset("modern", bc_weight=w, demo_share=0.5, augment=False, lr_actor=1e-3), (16, 16, 3), 3, seed=0)
        for _ in range(60):
            agent.update(b)
        img, _, t = agent._tensors(b)
        with torch.no_grad():
            gap[w] = float((agent.actor(img, t["joints"]) - t["action"]).abs().mean())
    assert gap[1.0] < 0.5 * gap[0.0]


def test_training_draws_its_share_of_each_batch_from_the_demonstrations(planned, tmp_path, monkeypatch):
    seen = []
    real = Replay.sample

    def spy(self, batch, *a, **k):
        seen.append((self.capacity, batch))
        return real(self, batch, *a, **k)

    monkeypatch.setattr(Replay, "sample", spy)
    cfg = preset("modern", warmup=10, buffer=200, batch=8, demo_share=0.25, bc_weight=0.4)
    s = train(_env, cfg, 20, tmp_path / "r", parallel=False, progress=False, validate_episodes=0, demos=planned)
    n_demo = sum(len(d.steps) for d in planned)
    assert s["demonstration_transitions"] == n_demo and s["updates"] == 10
    assert set(seen) == {(20, 6), (n_demo, 2)}  # 6 own + 2 demonstration transitions per batch
    with pytest.raises(RLError, match="no demonstrations"):
        train(_env, cfg, 20, tmp_path / "r2", parallel=False, progress=False, validate_episodes=0)
    with pytest.raises(RLError, match="demo_share"):
        preset("modern", demo_share=1.0)


def test_bench_imitate_reads_a_run_folders_demonstrations(planned, tmp_path, capsys):
    from research import imitate as mod

    env_opts = {"env.image_size": 24, "env.render_size": 48, "env.observe_confidence": True, "env.max_steps": 15}
    D.save(tmp_path / "demos.npz", planned, {"plants": 6, **env_opts})
    mod.main([str(tmp_path / "demos.npz"), "--updates", "3", "--holdout", "2", "--episodes", "1"])
    out = capsys.readouterr().out
    assert f"{len(planned)} demonstrations" in out and "cos(cloned, planner)" in out
    assert "cloned actor on 1 validation plants" in out
    (tmp_path / "bad.npz").write_text("x")
    with pytest.raises(SystemExit) as e:
        mod.main([str(tmp_path / "bad.npz")])
    assert e.value.code == 2


# -- the "path" planner: one search path for every plant, from the plants' reward maps -------------

def test_reward_map_is_what_one_step_there_earns():
    env = _env()
    for plant in (3, 8):
        mask, j_min = reward_map(env, plant, 2, seed=1)
        assert j_min == -2 and mask.shape == (5, 5)  # phi0 = 0.1 = 2 action bounds above phi_min
        for i in (-1, 0, 1):
            for j in (-1, 0, 1):  # one step of (i, j) lands exactly there
                env.reset(seed=1, options={"plant_id": plant})
                _, r, *_ = env.step(np.array([i, j], np.float32))
                assert (r == env.config.r_detect) == mask[i + 2, j - j_min], (plant, i, j)
    env.close()


def _path_cost(maps, j_min, path, miss):
    r = (maps.shape[1] - 1) // 2
    t = np.where(maps[:, r, -j_min], 1.0, np.inf)
    for k, (i, j) in enumerate(path[1:], 1):
        t[np.isinf(t) & maps[:, i + r, j - j_min]] = k
    return float(np.where(np.isinf(t), miss, t).sum())


def test_search_path_is_the_best_path_on_small_maps():
    rng = np.random.default_rng(0)
    maps = rng.random((40, 5, 4)) < 0.08  # radius 2, j_min -1
    maps[:12, 4, 3] = True  # many plants rewarded at the far corner (2, 2)
    p = search_path(maps, -1, steps=3, width=64, miss_cost=10.0)
    assert p[0] == (0, 0) and len(p) == 4 and len(set(p)) == 4
    assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 for a, b in zip(p, p[1:]))  # king moves
    assert all(abs(i) <= 2 and -1 <= j <= 2 for i, j in p)
    best = min(_path_cost(maps, -1, q, 10.0) for q in _all_paths(3, 2, -1))  # brute force, 8^3 paths
    assert _path_cost(maps, -1, p, 10.0) == best
    assert (1, 1) in p and (2, 2) in p  # it goes for the many


def _all_paths(steps, r, j_min):
    paths = [[(0, 0)]]
    for _ in range(steps):
        paths = [q + [(q[-1][0] + a, q[-1][1] + b)] for q in paths for a in (-1, 0, 1) for b in (-1, 0, 1)
                 if (a, b) != (0, 0) and abs(q[-1][0] + a) <= r and j_min <= q[-1][1] + b <= r
                 and (q[-1][0] + a, q[-1][1] + b) not in q]
    return paths


@pytest.mark.slow
def test_a_path_demonstration_follows_the_path_and_stands_on_rewards():
    env = _env()
    path = [(0, 0), (1, 1), (2, 2), (2, 3), (1, 4)]
    seen = 0
    for plant in range(6):
        mask, j_min = reward_map(env, plant, 4, seed=2)
        d = D.path_demonstration(env, plant, 2, path)
        acts = [tuple(s[0]) for s in d.steps]
        pose, k, rewarded = (0, 0), 0, False
        for a, s in zip(acts, d.steps):  # replay it on the map: stand on a rewarded view, else the next move
            if mask[pose[0] + 4, pose[1] - j_min]:
                assert a == (0, 0)
            else:
                assert a == (path[k + 1][0] - path[k][0], path[k + 1][1] - path[k][1])
                k += 1
                pose = path[k]
            assert (s[1] > 0) == mask[pose[0] + 4, pose[1] - j_min]
            rewarded |= s[1] > 0
        if rewarded:
            seen += 1
            assert len(d.steps) == d.first_reward + D.STAY_STEPS
        else:
            assert k == len(path) - 1  # the whole path walked
    assert seen
    env.close()


def test_bench_path_teacher_follows_the_kept_path(planned, tmp_path, capsys):
    from berrydata.camera import Workspace
    from research import path_teacher as mod

    path = [(0, 0), (1, 1), (1, 2)]
    pol = mod.PathPolicy(path, (-0.785398, 0.1), 0.05, 0.6, Workspace())
    at = lambda i, j, c: {"theta": -0.785398 + 0.05 * i, "phi": 0.1 + 0.05 * j, "confidence": c}  # noqa: E731
    assert np.array_equal(pol.act({}, at(0, 0, 0.0)), [1, 1]) and np.array_equal(pol.act({}, at(1, 1, 0.2)), [0, 1])
    assert np.array_equal(pol.act({}, at(1, 1, 0.6)), [0, 0])  # a rewarded view: stand
    assert np.all(np.abs(pol.act({}, at(1, 2, 0.0))) <= 1)  # past the end: random in bounds
    env_opts = {"env.image_size": 24, "env.render_size": 48, "env.observe_confidence": True, "env.max_steps": 15,
                "env.oracle": "truth"}
    D.save(tmp_path / "demos.npz", planned, {"plants": 6, **env_opts}, search=path)
    mod.main([str(tmp_path / "demos.npz"), "--episodes", "2", "--workers", "1"])
    out = capsys.readouterr().out
    assert "search path of 2 moves" in out and "path teacher on 2 evaluation plants" in out
    D.save(tmp_path / "nearest.npz", planned, {"plants": 6, **env_opts})
    with pytest.raises(SystemExit) as e:
        mod.main([str(tmp_path / "nearest.npz")])
    assert e.value.code == 2
