"""berryrl's DDPG: replay, updates, presets, checkpoints and a tiny learning task with real renders."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from berryrl.checkpoint import CheckpointError, load_agent, save_agent
from berryrl.actors import GaussianNoise, OUNoise
from berryrl.ddpg import Agent, DDPGConfig, preset, train
from berryrl.networks import random_shift
from berryrl.replay import Replay
from berryrl.env import ViewpointEnv
from berryrl.errors import RLError


def _obs(rng, size=8, k=1, j=3):
    return {"image": rng.integers(0, 256, (size, size, 3 * k), dtype=np.uint8),
            "joints": rng.standard_normal(j).astype(np.float32)}


def test_replay_stores_each_uint8_frame_once():
    rng = np.random.default_rng(0)
    rp = Replay(100, (8, 8, 3), 3)
    assert rp.frames.dtype == np.uint8
    o = _obs(rng)
    rp.start_episode(o)
    for t in range(10):
        rp.add(np.zeros(2), -0.1, _obs(rng), False, t == 9)
    assert rp.n == 10 and rp.n_frames == 11  # 10 transitions, 11 frames: shared between neighbours
    assert np.array_equal(rp.frames[0], o["image"])
    frame = 8 * 8 * 3
    assert frame < rp.bytes_per_transition < 1.4 * frame + 64


def test_replay_n_step_returns_and_episode_ends():
    rp = Replay(50, (4, 4, 3), 3)
    rng = np.random.default_rng(0)
    # episode 1: rewards 1, 2, 3 then terminated; episode 2: rewards 10, 20 then truncated
    rp.start_episode(_obs(rng, 4))
    for r, term in ((1, False), (2, False), (3, True)):
        rp.add(np.zeros(2), r, _obs(rng, 4), term, False)
    rp.start_episode(_obs(rng, 4))
    for r, trunc in ((10, False), (20, True)):
        rp.add(np.zeros(2), r, _obs(rng, 4), False, trunc)
    g = 0.5
    rp.rng = np.random.default_rng(1)
    b = rp.sample(400, n_step=3, gamma=g)
    expect = {  # (return, discount) by the first reward of the sampled transition
        1: (1 + g * 2 + g * g * 3, 0.0), 2: (2 + g * 3, 0.0), 3: (3, 0.0),
        10: (10 + g * 20, g * g), 20: (20, g),
    }
    seen = set()
    for ret, disc in zip(b["ret"], b["discount"]):
        match = [k for k, (er, ed) in expect.items() if np.isclose(ret, er) and np.isclose(disc, ed)]
        assert match, (ret, disc)
        seen.add(match[0])
    assert seen == set(expect)
    b1 = rp.sample(64, n_step=1, gamma=g)
    assert set(np.round(b1["ret"]).astype(int)) == {1, 2, 3, 10, 20}
    assert np.all(b1["discount"][np.isin(b1["ret"], [3])] == 0) and np.all(b1["discount"][b1["ret"] == 20] == g)


def test_replay_rebuilds_frame_stacks_like_the_environment():
    env = ViewpointEnv("truth", image_size=16, render_size=32, max_steps=6, frame_stack=3)
    rp = Replay(20, (16, 16, 3), 3, frame_stack=3)
    obs, _ = env.reset(seed=0)
    seen = [obs]
    rp.start_episode(obs)
    for _ in range(6):
        nxt, r, term, trunc, _ = env.step([0.5, 0.5])
        rp.add(np.array([0.5, 0.5]), r, nxt, term, trunc)
        seen.append(nxt)
        if term or trunc:
            break
    for i in range(len(seen) - 1):
        assert np.array_equal(rp._stack(np.array([rp.obs_id[i]]))[0], seen[i]["image"])
        assert np.array_equal(rp._stack(np.array([rp.next_id[i]]))[0], seen[i + 1]["image"])
    env.close()


def test_replay_overwrites_oldest_and_samples_only_valid():
    rng = np.random.default_rng(0)
    rp = Replay(10, (4, 4, 3), 3)
    for ep in range(8):
        rp.start_episode(_obs(rng, 4))
        for t in range(3):
            rp.add(np.zeros(2), float(ep), _obs(rng, 4), False, t == 2)
    assert rp.size == 10
    b = rp.sample(64)
    assert b["ret"].min() >= 4.0  # only the 10 newest transitions (episodes 4.67 .. 7)


def _batch(agent_shape=(16, 16, 3), n=16, seed=0):
    rng = np.random.default_rng(seed)
    s = agent_shape
    return {"image": rng.integers(0, 256, (n, *s), dtype=np.uint8), "joints": rng.standard_normal((n, 3)).astype(np.float32),
            "action": rng.uniform(-1, 1, (n, 2)).astype(np.float32), "ret": rng.standard_normal(n).astype(np.float32),
            "discount": np.full(n, 0.99, np.float32),
            "next_image": rng.integers(0, 256, (n, *s), dtype=np.uint8),
            "next_joints": rng.standard_normal((n, 3)).astype(np.float32)}


@pytest.mark.parametrize("name", ["paper", "modern"])
def test_updates_lower_the_td_error_on_a_fixed_batch(name):
    cfg = preset(name, tau=0.001)
    agent = Agent(cfg, (16, 16, 3), 3, seed=0)
    b = _batch()
    before = agent.td_error(b)
    for _ in range(60):
        agent.update(b)
    after = agent.td_error(b)
    assert after < 0.5 * before


def test_paper_networks_and_initialisation():
    agent = Agent(preset("paper"), (256, 256, 3), 3)
    convs = [m for m in agent.actor.enc.net if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 5 and all(c.out_channels == 32 and c.kernel_size == (3, 3) and c.stride == (2, 2) for c in convs)
    assert agent.actor.enc.out_dim == 32 * 8 * 8
    assert agent.actor.fc1.out_features == 200 and agent.actor.fc2.out_features == 200
    head = agent.critic.heads[0]
    assert head[0].in_features == 32 * 8 * 8 + 3 + 2  # the action at the first FC layer
    assert agent.actor.out.weight.abs().max() <= 3e-4 and head[-1].weight.abs().max() <= 3e-4
    assert agent.actor.enc is not agent.critic.enc
    assert agent.critic_opt.param_groups[0]["weight_decay"] == 1e-2
    m = Agent(preset("modern"), (64, 64, 3), 3)
    assert len(m.critic.heads) == 2 and m.actor.enc is m.critic.enc
    assert all(p.data_ptr() != q.data_ptr() for p in m.actor.head_parameters() for q in m.critic.enc.parameters())


def test_nhwc_networks_learn_as_nchw_ones_and_share_checkpoints():
    """On a CPU the agent's convolutions run NHWC (channels_last): the same updates as in NCHW, to rounding,
    and a checkpoint of either loads into the other."""
    cfg = preset("berry")
    nhwc, nchw = Agent(cfg, (32, 32, 3), 3, seed=4), Agent(cfg, (32, 32, 3), 3, seed=4)
    conv = next(m for m in nhwc.critic.enc.net if isinstance(m, torch.nn.Conv2d))
    assert conv.weight.is_contiguous(memory_format=torch.channels_last) and nhwc.memory_format == torch.channels_last
    nchw.memory_format = torch.contiguous_format
    for net in (nchw.critic, nchw.critic_target, nchw.actor, nchw.actor_target):
        net.to(memory_format=torch.contiguous_format)
    for i in range(5):
        b = _batch((32, 32, 3), seed=20 + i)
        a, c = nhwc.update(b), nchw.update(b)
        assert a["critic_loss"] == pytest.approx(c["critic_loss"], rel=1e-4, abs=1e-6)
    for (k, p), q in zip(nhwc.critic.state_dict().items(), nchw.critic.state_dict().values()):
        assert torch.allclose(p, q, atol=1e-5), k
    nchw.load_state_dict(nhwc.state_dict())
    obs = {"image": np.full((32, 32, 3), 90, np.uint8), "joints": np.zeros(3, np.float32)}
    assert np.allclose(nchw.act(obs), nhwc.act(obs), atol=1e-6)


def test_noise_processes():
    ou = OUNoise(DDPGConfig(), np.random.default_rng(0))
    xs = np.array([ou(0) for _ in range(5000)])
    assert 0.3 < xs.std() < 0.5  # sigma / sqrt(1 - (1 - theta)^2) = 0.2 / 0.527 = 0.38 at dt = 1
    assert np.corrcoef(xs[:-1, 0], xs[1:, 0])[0, 1] > 0.7
    g = GaussianNoise(preset("modern"), np.random.default_rng(0))
    assert g.sigma(0) == 0.5 and g.sigma(10 ** 6) == pytest.approx(0.1) and 0.1 < g.sigma(10_000) < 0.5


def test_random_shift_keeps_shape_and_content_nearby():
    x = torch.arange(2 * 3 * 16 * 16, dtype=torch.float32).reshape(2, 3, 16, 16)
    y = random_shift(x, 2, torch.Generator().manual_seed(0))
    assert y.shape == x.shape
    for i in range(2):  # each output is a 16 x 16 window of the padded image: its centre is near the input's
        assert (y[i, :, 4:12, 4:12] - x[i, :, 4:12, 4:12]).abs().max() <= 2 * 16 + 2
    assert torch.equal(random_shift(x, 0), x)


def test_checkpoint_round_trip_and_bad_files(tmp_path):
    agent = Agent(preset("modern"), (32, 32, 3), 3, seed=3)
    agent.update(_batch((32, 32, 3)))
    p = tmp_path / "agent.pt"
    save_agent(p, agent, {"image_size": 32}, {"steps": 5, "episodes": 1})
    back, c = load_agent(p)
    obs = {"image": np.full((32, 32, 3), 120, np.uint8), "joints": np.zeros(3, np.float32)}
    assert np.allclose(back.act(obs), agent.act(obs)) and back.updates == 1 and c["env"] == {"image_size": 32}
    b = _batch((32, 32, 3), seed=9)
    assert back.td_error(b) == pytest.approx(agent.td_error(b), rel=1e-5)
    (tmp_path / "junk.pt").write_bytes(b"junk")
    torch.save({"format": "something-else"}, tmp_path / "foreign.pt")
    (tmp_path / "cut.pt").write_bytes(p.read_bytes()[:200])
    for name in ("junk.pt", "foreign.pt", "cut.pt", "missing.pt"):
        with pytest.raises(CheckpointError) as e:
            load_agent(tmp_path / name)
        assert "\n" not in str(e.value)


def test_bad_config_is_one_line_error():
    with pytest.raises(RLError):
        preset("paper", batch=0)
    with pytest.raises(RLError):
        preset("fancy")
    with pytest.raises(RLError):
        preset("paper", nonsense=1)


def _tiny_env(split="train"):
    return ViewpointEnv("truth", image_size=32, render_size=64, max_steps=15, split=split)


@pytest.mark.slow
def test_serial_training_is_deterministic_and_resumes(tmp_path):
    cfg = preset("paper", warmup=20, buffer=500)
    a = train(_tiny_env, cfg, 60, tmp_path / "a", seed=1, parallel=False, progress=False, checkpoint_every=30)
    b = train(_tiny_env, cfg, 60, tmp_path / "b", seed=1, parallel=False, progress=False, checkpoint_every=30)
    ra = (tmp_path / "a" / "progress.csv").read_text().splitlines()
    rb = (tmp_path / "b" / "progress.csv").read_text().splitlines()
    strip = lambda rows: [r.split(",")[:6] for r in rows]  # noqa: E731 - without wall time
    assert strip(ra) == strip(rb) and a["updates"] == b["updates"] == 40
    ka, _ = load_agent(tmp_path / "a" / "agent.pt")
    kb, _ = load_agent(tmp_path / "b" / "agent.pt")
    for pa, pb in zip(ka.actor.parameters(), kb.actor.parameters()):
        assert torch.equal(pa, pb)
    c = train(_tiny_env, cfg, 90, tmp_path / "a", seed=1, parallel=False, progress=False, resume=True)
    assert c["steps"] == 90
    _, ck = load_agent(tmp_path / "a" / "agent.pt")
    assert ck["extra"]["steps"] == 90 and (tmp_path / "a" / "returns.png").exists()


def test_a_time_budget_is_spent_once_across_a_resume(tmp_path):
    """Each checkpoint records the wall time its run has spent; a resumed run's --max-minutes counts it,
    so a run stopped and resumed is not given its budget twice; time spent before train (planning)
    counts too."""
    cfg = preset("paper", warmup=10, buffer=200, batch=8)
    kw = dict(seed=1, parallel=False, progress=False, checkpoint_every=20, validate_episodes=0)
    train(_tiny_env, cfg, 40, tmp_path / "a", **kw)
    _, ck = load_agent(tmp_path / "a" / "agent.pt")
    spent = ck["extra"]["budget_used_s"]
    assert ck["extra"]["steps"] == 40 and spent > 0
    before = (tmp_path / "a" / "agent.pt").read_bytes()
    # a budget its checkpoint has already spent: nothing more is run or written
    r = train(_tiny_env, cfg, 80, tmp_path / "a", resume=True, max_minutes=0.5 * spent / 60, **kw)
    assert r["steps"] == 40 and (tmp_path / "a" / "agent.pt").read_bytes() == before
    # a budget with time left: it goes on, and its checkpoints count the earlier run's time
    r = train(_tiny_env, cfg, 60, tmp_path / "a", resume=True, max_minutes=60.0, **kw)
    _, ck = load_agent(tmp_path / "a" / "agent.pt")
    assert r["steps"] == ck["extra"]["steps"] == 60 and ck["extra"]["budget_used_s"] > spent
    rows = (tmp_path / "a" / "progress.csv").read_text().splitlines()
    wall = rows[0].split(",").index("wall")
    assert float(rows[-1].split(",")[wall]) > spent  # the log's clock goes on from the earlier run's
    # time spent before train counts against the budget: a spent budget runs no step
    r = train(_tiny_env, cfg, 40, tmp_path / "b", max_minutes=1.0, budget_used_s=60.0, **kw)
    assert r["steps"] == 0


class _Factory:
    """A real environment factory that counts its calls and keeps the environments it built."""

    def __init__(self, max_steps):
        self.max_steps, self.calls, self.envs = max_steps, 0, []

    def __call__(self):
        self.calls += 1
        env = ViewpointEnv("truth", image_size=32, render_size=64, max_steps=self.max_steps)
        self.envs.append(env)
        return env


def test_validation_runs_in_its_own_environment(tmp_path):
    """Short training episodes, validation in the evaluation's episode length (berryrl train --max-steps)."""
    import csv

    cfg = preset("paper", warmup=10, buffer=200)
    make_val = _Factory(max_steps=15)
    train(lambda: ViewpointEnv("truth", image_size=32, render_size=64, max_steps=5), cfg, 30, tmp_path / "v",
          seed=0, parallel=False, progress=False, checkpoint_every=15, validate_episodes=1,
          make_validation_env=make_val)
    rows = list(csv.DictReader(open(tmp_path / "v" / "progress.csv")))
    assert rows and all(int(r["length"]) <= 5 for r in rows)
    assert make_val.calls == 1  # built once, reused at every checkpoint
    val = list(csv.DictReader(open(tmp_path / "v" / "validation.csv")))
    assert [int(v["step"]) for v in val] == [15, 30]
    assert make_val.envs[0].unwrapped.config.max_steps == 15 and make_val.envs[0].unwrapped.t >= 1


@pytest.mark.slow
def test_parallel_actor_and_learner_keep_the_update_ratio(tmp_path):
    cfg = preset("modern", warmup=40, buffer=1000, batch=8, updates_per_step=0.5, max_lag=8)
    s = train(_tiny_env, cfg, 160, tmp_path / "p", seed=0, parallel=True, progress=False, episodes_per_process=4)
    assert s["steps"] == 160 and s["updates"] == int((160 - 40) * 0.5)
    rows = (tmp_path / "p" / "progress.csv").read_text().splitlines()
    assert len(rows) > 2


@pytest.mark.slow
def test_agent_learns_a_tiny_task_with_the_truth_oracle(tmp_path):
    """On 32 px frames of 15-step episodes, 1000 steps of DDPG beat the random policy on unseen plants."""
    from berryrl.evaluate import run_episode
    from berryrl.policies import AgentPolicy, RandomPolicy

    cfg = preset("modern", warmup=200, buffer=5000, batch=16)
    train(_tiny_env, cfg, 1000, tmp_path / "t", seed=0, parallel=False, progress=False)
    agent, _ = load_agent(tmp_path / "t" / "agent.pt")
    env = _tiny_env("eval")
    res = {p.name: [run_episode(env, p, k, 0) for k in range(8)] for p in (RandomPolicy(), AgentPolicy(agent))}
    env.close()
    rand = np.mean([r.ret for r in res["random"]])
    learned = np.mean([r.ret for r in res["agent"]])
    assert learned > rand + 1.0
    assert np.mean([r.terminated for r in res["agent"]]) <= 0.25


def test_pre_tanh_penalty_brings_a_saturated_actor_back():
    b = _batch()
    pres = {}
    for w in (0.0, 1e-3):
        agent = Agent(preset("modern", pre_tanh_l2=w), (16, 16, 3), 3, seed=0)
        with torch.no_grad():
            agent.actor.out.bias.fill_(10.0)  # pinned at the corner (+1, +1): tanh' ~ 8e-9
        for _ in range(40):
            agent.update(b)
        img, _, t = agent._tensors(b)
        with torch.no_grad():
            pres[w] = float(agent.actor.pre_activation(img, t["joints"]).mean())
    assert pres[0.0] > 9.95  # Q's gradient cannot reach it: it stays saturated
    assert pres[1e-3] < pres[0.0] - 0.05  # the penalty pulls it back (Adam: ~lr a step and weight)
