"""A validation shared with worker processes (berryrl.validation) gives the numbers of its shares run one
after another in this process, and a training that validates through it logs them."""

from __future__ import annotations

import csv
import functools

import pytest
import torch

from berryrl import ddpg
from berryrl.agent import Agent
from berryrl.checkpoint import load_agent
from berryrl.env import VALID_PLANT_BASE, ViewpointEnv
from berryrl.validation import ValidationPool, shares_of, validate_shares

SMALL = dict(image_size=24, render_size=48, max_steps=8)


def test_plants_are_dealt_in_turn_into_shares():
    assert shares_of(5, 2) == [[0, 2, 4], [1, 3]]
    assert shares_of(3, 1) == [[0, 1, 2]]
    assert shares_of(2, 3) == [[0], [1], []]


def _episodes(eps):
    return [(e.plant_id, e.ret, e.length, e.first_reward, e.terminated) for e in eps]


@pytest.mark.slow
def test_a_pools_validation_is_its_shares_run_one_after_another_here():
    mk = functools.partial(ViewpointEnv, "truth", **SMALL)
    probe = mk()
    shape, joints = probe.observation_space["image"].shape, probe.observation_space["joints"].shape[0]
    probe.close()
    agent = Agent(ddpg.preset("berry"), shape, joints, "cpu", seed=3)
    n = 5
    seeds, plants = [7 + k for k in range(n)], [VALID_PLANT_BASE + k for k in range(n)]
    here = [[mk(), mk()], [mk(), mk()]]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the pool's worker runs
    try:
        alone = validate_shares(here, agent, seeds, plants)
        with ValidationPool(mk, agent, processes=1, envs=2, threads=1) as pool:
            pooled = validate_shares(here[:1], agent, seeds, plants, pool)
            with torch.no_grad():  # the worker is sent the actor as it is at each job: now it always
                agent.actor.out.weight.zero_()  # takes one action, (tanh 3, tanh 3)
                agent.actor.out.bias.fill_(3.0)
            flipped = validate_shares(here[:1], agent, seeds, plants, pool)
            flipped_alone = validate_shares(here, agent, seeds, plants)
    finally:
        torch.set_num_threads(threads)
        for envs in here:
            for e in envs:
                e.close()
    assert [e.plant_id for e in pooled] == plants  # in plant order, whichever process ran them
    assert _episodes(pooled) == _episodes(alone)
    assert _episodes(flipped) == _episodes(flipped_alone)
    assert _episodes(flipped) != _episodes(pooled)


def test_a_worker_that_cannot_build_its_environments_fails_in_one_line():
    agent = Agent(ddpg.preset("berry"), (24, 24, 9), 3, "cpu")
    bad = functools.partial(ViewpointEnv, "truth", no_such_option=1)
    with ValidationPool(bad, agent, processes=1, envs=1) as pool:
        pool.submit(agent, [[0]], [[VALID_PLANT_BASE]])
        with pytest.raises(RuntimeError, match="validation process 0 failed: .*no_such_option"):
            pool.collect()


@pytest.mark.slow
def test_a_training_logs_the_validation_of_its_shares(tmp_path):
    mk = functools.partial(ViewpointEnv, "truth", **SMALL)
    cfg = ddpg.preset("berry", warmup=16, batch=8)
    s = ddpg.train(mk, cfg, 40, tmp_path / "r", seed=2, parallel=False, checkpoint_every=40, validate_episodes=3,
                   validation_workers=1, progress=False)
    assert s["steps"] == 40
    rows = list(csv.DictReader(open(tmp_path / "r" / "validation.csv")))
    assert [int(r["step"]) for r in rows] == [40]
    agent, _ = load_agent(tmp_path / "r" / "agent.pt")  # the state the one validation ran
    here = [[mk(), mk()], [mk()]]
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, threads // 2))
    try:
        eps = validate_shares(here, agent, [2, 3, 4], [VALID_PLANT_BASE + k for k in range(3)])
    finally:
        torch.set_num_threads(threads)
        for envs in here:
            for e in envs:
                e.close()
    mean = sum(e.ret for e in eps) / 3
    assert float(rows[0]["mean_return"]) == pytest.approx(mean, abs=1e-3)
    assert (tmp_path / "r" / "best.pt").exists()
