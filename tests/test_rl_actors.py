"""Several actors feeding one learner, the batched oracle, the oracle's input size and device, and the
oracle's verdicts against the truth on visited views."""

from __future__ import annotations

import functools
import hashlib
import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from berryrl import ddpg
from berryrl.cli import main
from berryrl.env import DetectorOracle, ViewpointEnv, rollout, step_many
from berryrl.replay import Replay

SMALL = dict(image_size=24, render_size=48, max_steps=8)


def _obs(rng, s=4, j=3):
    return {"image": rng.integers(0, 255, (s, s, 3), dtype=np.uint8), "joints": rng.standard_normal(j).astype(np.float32)}


def test_replay_interleaved_streams_give_each_stream_its_own_n_step_returns():
    """Two streams of episodes written interleaved give the same n-step returns as each written alone."""
    rng = np.random.default_rng(0)
    rewards = {0: [1.0, 2.0, 3.0, 4.0], 1: [10.0, 20.0, 30.0]}
    mixed = Replay(20, (4, 4, 3), 3, seed=0)
    for s in (0, 1):
        mixed.start_episode(_obs(rng), stream=s)
    order = [0, 1, 0, 1, 0, 1, 0]
    seen = {0: 0, 1: 0}
    for s in order:
        k = seen[s]
        last = k == len(rewards[s]) - 1
        mixed.add(np.zeros(2), rewards[s][k], _obs(rng), False, last, stream=s)
        seen[s] += 1
    # every transition's 3-step return stays inside its own stream's episode
    expect = {}
    for s, rs in rewards.items():
        for k in range(len(rs)):
            expect[rs[k]] = sum(rs[k + m] * 0.5 ** m for m in range(min(3, len(rs) - k)))
    b = mixed.sample(64, n_step=3, gamma=0.5)
    first = {float(v) for v in b["ret"]}
    for r in first:
        assert any(r == pytest.approx(e) for e in expect.values()), r
    assert len(first) == 7  # all seven transitions drawn, each with its own return
    with pytest.raises(RuntimeError, match="stream=2"):
        mixed.add(np.zeros(2), 0.0, _obs(rng), False, False, stream=2)


def test_step_many_is_step_for_each_environment():
    a, b = ViewpointEnv("truth", **SMALL), ViewpointEnv("truth", **SMALL)
    c, d = ViewpointEnv("truth", **SMALL), ViewpointEnv("truth", **SMALL)
    for e, s in ((a, 0), (b, 1), (c, 0), (d, 1)):
        e.reset(seed=s)
    for act in ([0.5, 0.5], [1.0, -1.0], [-0.3, 0.9]):
        together = step_many([a, b], [act, act])
        alone = [c.step(act), d.step(act)]
        for (o1, r1, t1, u1, i1), (o2, r2, t2, u2, i2) in zip(together, alone):
            assert np.array_equal(o1["image"], o2["image"]) and np.array_equal(o1["joints"], o2["joints"])
            assert (r1, t1, u1, i1["confidence"]) == (r2, t2, u2, i2["confidence"])
    for e in (a, b, c, d):
        e.close()



def test_rollouts_together_are_each_plants_own_rollout():
    """Environments stepped together (validation's way) run each plant's episode as one environment
    alone does, whatever environment it lands in; short and long episodes mixed."""
    from berryrl.env import rollouts

    def act_many(observations):  # a deterministic policy of the pose and the frame
        j = np.stack([o["joints"] for o in observations])
        m = np.array([o["image"].mean() for o in observations])
        return np.stack([0.7 * np.sin(m / 3 + 7 * j[:, 0]), 0.5 * np.cos(m / 5 + 5 * j[:, 1])], 1)

    plants, seeds = [11, 12, 13, 14, 15], [3, 4, 5, 6, 7]
    alone = ViewpointEnv("truth", **SMALL)
    want = [rollout(alone, lambda obs, info: act_many([obs])[0], s, p, trajectory=True) for s, p in zip(seeds, plants)]
    alone.close()
    envs = [ViewpointEnv("truth", **SMALL) for _ in range(2)]
    got = rollouts(envs, act_many, seeds, plants, trajectory=True)
    for e in envs:
        e.close()
    assert [g.plant_id for g in got] == plants
    assert [(g.ret, g.length, g.first_reward, g.terminated, g.trajectory) for g in got] == \
        [(w.ret, w.length, w.first_reward, w.terminated, w.trajectory) for w in want]
    assert len({w.length for w in want}) > 1  # episodes of several lengths

@pytest.fixture(scope="module")
def detector_ckpt(tmp_path_factory):
    from berrydet.checkpoint import save_checkpoint
    from berrydet.model import YOLO

    torch.manual_seed(0)
    p = tmp_path_factory.mktemp("det") / "det.pt"
    save_checkpoint(p, YOLO("yolov2-tiny", 2, width=0.25).eval(), 64, ["unripe", "ripe"], [1, 2])
    return p


def test_detector_oracle_batch_size_and_truth_in_info(detector_ckpt):
    oracle = DetectorOracle(str(detector_ckpt), conf_thresh=0.0)
    envs = [ViewpointEnv(oracle, image_size=24, max_steps=8, p_thresh=0.0005) for _ in range(2)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    results = step_many(envs, [[0.3, 0.5], [-0.5, 0.4]])
    for e, (_, r, _, _, info) in zip(envs, results):  # the batched verdict is the frame's own
        conf = float(oracle.detector.max_confidence(e._last_rgb)[0])
        assert info["confidence"] == pytest.approx(conf, rel=1e-4, abs=1e-6)
        assert 0.0 <= info["truth_confidence"] <= 1.0
        assert info["truth_detected"] == (info["truth_confidence"] >= 0.0005)
    small = ViewpointEnv(str(detector_ckpt), oracle_size=32, **{k: v for k, v in SMALL.items() if k != "render_size"})
    assert small.oracle.render_size == 32 and small.camera_config.image_size == 32  # rendered at the oracle's size
    small.close()
    from berrydet.errors import DetError

    with pytest.raises(DetError, match="multiple of 32"):
        ViewpointEnv(str(detector_ckpt), oracle_size=40)
    for e in envs:
        e.close()


def test_episode_counts_oracle_against_truth(detector_ckpt):
    """A detector oracle's verdicts on visited views against the truth's, counted per episode and summed
    by the evaluation; the truth oracle never disagrees with itself."""
    from berryrl.env import rollout
    from berryrl.stats import oracle_agreement

    env = ViewpointEnv(DetectorOracle(str(detector_ckpt), conf_thresh=0.0), image_size=24, max_steps=10,
                       p_thresh=0.001)
    ep = rollout(env, lambda o, i: np.array([0.2, 0.8]), 0, 5)
    assert sum(ep.views) == ep.length + 1 - int(ep.terminated)  # the start view and every move inside J
    t = ViewpointEnv("truth", **SMALL)
    et = rollout(t, lambda o, i: np.array([0.2, 0.8]), 0, 5)
    assert et.views[1] == et.views[2] == 0
    agg = oracle_agreement([ep, et])
    assert agg["views"] == sum(ep.views) + sum(et.views)
    assert agg["views_false_reward"] == ep.views[1]
    env.close(), t.close()


def _weights_hash(path) -> str:
    c = torch.load(path, map_location="cpu", weights_only=False)
    h = hashlib.sha256()
    for part in ("actor", "critic"):
        for k, v in sorted(c["state"][part].items()):
            h.update(v.numpy().tobytes())
    return h.hexdigest()


@pytest.mark.slow
def test_two_serial_actors_are_deterministic_and_exact(tmp_path):
    mk = functools.partial(ViewpointEnv, "truth", **SMALL)
    cfg = ddpg.preset("paper", warmup=16, batch=8)
    runs = []
    for name in ("a", "b"):
        s = ddpg.train(mk, cfg, 60, tmp_path / name, seed=1, parallel=False, actors=2, checkpoint_every=60,
                       validate_episodes=0, progress=False)
        runs.append((s, _weights_hash(tmp_path / name / "agent.pt")))
    (s1, h1), (s2, h2) = runs
    assert h1 == h2 and s1["episodes"] == s2["episodes"]
    assert s1["steps"] == 60 and s1["updates"] == 60 - 16  # one update per step after the warm-up
    one = ddpg.train(mk, cfg, 60, tmp_path / "one", seed=1, parallel=False, checkpoint_every=60,
                     validate_episodes=0, progress=False)
    assert one["steps"] == 60 and _weights_hash(tmp_path / "one" / "agent.pt") != h1  # other experience
    assert json.loads((tmp_path / "a" / "config.json").read_text())["actors"] == 2


@pytest.mark.slow
def test_two_actor_processes_feed_one_learner(tmp_path):
    mk = functools.partial(ViewpointEnv, "truth", **SMALL)
    cfg = ddpg.preset("paper", warmup=16, batch=8)
    s = ddpg.train(mk, cfg, 70, tmp_path / "p", seed=0, parallel=True, actors=2, checkpoint_every=70,
                   validate_episodes=0, progress=False, episodes_per_process=3)
    assert s["steps"] == 70 and s["updates"] == 70 - 16
    assert s["episodes"] >= 6  # both actors' episodes, through recycled processes (3 episodes each)
    with pytest.raises(Exception, match="actors must be an integer >= 1"):
        ddpg.train(mk, cfg, 10, tmp_path / "q", actors=0, progress=False)


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_cli_actors_and_oracle_options(tmp_path, detector_ckpt):
    tiny = ["--image-size", 24, "--max-steps", 8]
    r = run("train", "--oracle", "truth", *tiny, "--steps", 10, "--actors", 0, "--out", tmp_path / "x")
    assert r.exit_code == 2 and "--actors" in r.output and len(r.output.strip().splitlines()) == 1
    r = run("train", "--oracle", "truth", *tiny, "--steps", 10, "--oracle-size", 64, "--out", tmp_path / "x")
    assert r.exit_code == 2 and "detector oracle" in r.output
    r = run("train", "--detector", detector_ckpt, *tiny, "--steps", 10, "--oracle-size", 48, "--out", tmp_path / "x")
    assert r.exit_code == 2 and "multiple of 32" in r.output and not (tmp_path / "x").exists()
    from berrydet.checkpoint import save_checkpoint
    from berrydet.model import YOLO

    noripe = tmp_path / "noripe.pt"
    save_checkpoint(noripe, YOLO("yolov2-tiny", 2, width=0.25).eval(), 64, ["leaf", "flower"], [1, 2])
    r = run("train", "--detector", noripe, *tiny, "--steps", 10, "--out", tmp_path / "x")
    assert r.exit_code == 2 and "no class 'ripe'" in r.output
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    r = run("train", "--detector", corrupt, *tiny, "--steps", 10, "--out", tmp_path / "x")
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1
    # a detector-rewarded run at another oracle size, two serial actors, then resumed with other oracle settings
    out = tmp_path / "run"
    base = ["train", "--detector", detector_ckpt, *tiny, "--steps", 24, "--warmup", 8, "--batch", 4, "--serial",
            "--actors", 2, "--validate-episodes", 0, "--quiet", "--out", out]
    r = run(*base, "--oracle-size", 32, "--oracle-device", "cpu")
    assert r.exit_code == 0, r.output
    env = json.loads((out / "config.json").read_text())["env"]
    assert env["oracle_size"] == 32 and env["oracle"] == str(detector_ckpt)
    before = (out / "agent.pt").read_bytes()
    more = [30 if a == 24 else a for a in base]
    r = run(*more, "--resume")  # without --oracle-size 32: other oracle settings
    assert r.exit_code == 2 and "oracle_size" in r.output
    assert (out / "agent.pt").read_bytes() == before  # nothing of the run overwritten
