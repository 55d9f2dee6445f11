"""berryrl's environment: checkers, determinism, rewards, termination and truncation, oracles."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import berryrl  # noqa: F401  (registers berryrl/Viewpoint-v0)
from berrydata.annotate import AnnotateConfig, annotate_view
from berrydata.camera import Workspace
from berryrl.env import EVAL_PLANT_BASE, TruthOracle, Verdict, ViewpointEnv, rollout
from berryrl.errors import RLError

SMALL = dict(image_size=32, render_size=64, max_steps=12)


class ScriptedOracle:
    """An Oracle that answers a fixed sequence of confidences (to test the reward rule alone)."""

    render_size = None

    def __init__(self, confidences):
        self.confidences = list(confidences)
        self.calls = 0

    def __call__(self, render, camera, scene):
        c = self.confidences[self.calls % len(self.confidences)]
        self.calls += 1
        return Verdict(c, np.array([[0.4, 0.4, 0.6, 0.6]], np.float32), np.array([c], np.float32))


def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    for extra in ({}, {"observe_confidence": True, "observe_boxes": 3}):
        env = gym.make("berryrl/Viewpoint-v0", oracle="truth", **SMALL, **extra)
        check_env(env.unwrapped, skip_render_check=False)
        env.close()


@pytest.mark.parametrize("opts", [dict(image_size=48),
                                  dict(image_size=48, frame_stack=2, previous_pose=True, observe_confidence=True,
                                       observe_boxes=2)])
def test_stable_baselines3_env_checker(opts):
    from stable_baselines3.common.env_checker import check_env

    import warnings

    env = ViewpointEnv("truth", render_size=64, max_steps=12, **opts)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning of the checker fails the test
        check_env(env, warn=True)
    env.close()


def test_make_spaces_and_render():
    env = gym.make("berryrl/Viewpoint-v0", oracle="truth", render_mode="rgb_array", **SMALL)
    obs, info = env.reset(seed=1)
    assert obs["image"].shape == (32, 32, 3) and obs["image"].dtype == np.uint8
    assert np.allclose(obs["joints"], [math.sin(-math.pi / 4), math.cos(-math.pi / 4), 0.1], atol=1e-6)
    assert (info["theta"], info["phi"]) == pytest.approx((-math.pi / 4, 0.1))
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8
    assert env.action_space.shape == (2,)
    env.close()


def test_same_seed_same_episode():
    def roll(seed):
        env = ViewpointEnv("truth", **SMALL)
        obs, info = env.reset(seed=seed)
        out = [(obs["image"].copy(), info["plant_id"])]
        rng = np.random.default_rng(0)
        for _ in range(6):
            obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
            out.append((obs["image"].copy(), r, term, info["confidence"], info["theta"], info["phi"]))
            if term:
                break
        env.close()
        return out

    a, b, c = roll(5), roll(5), roll(6)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.array_equal(x[0], y[0]) and x[1:] == y[1:]
    assert a[0][1] != c[0][1]  # another seed, another plant
    assert a[0][1] < EVAL_PLANT_BASE


def test_invalid_move_terminates_and_camera_stays():
    env = ViewpointEnv("truth", **SMALL)
    env.reset(seed=0)
    _, r, term, trunc, info = env.step([0.0, -1.0])  # phi 0.1 -> 0.05
    assert not term and info["phi"] == pytest.approx(0.05)
    _, r, term, trunc, info = env.step([0.0, -1.0])  # -> 0.0, the edge of J, still inside
    assert not term and info["phi"] == pytest.approx(0.0, abs=1e-12)
    theta = info["theta"]
    obs, r, term, trunc, info = env.step([0.5, -1.0])  # -> -0.05: out of J
    assert r == -1.0 and term and not trunc and info["invalid"]
    assert info["theta"] == theta and info["phi"] == pytest.approx(0.0, abs=1e-12)
    env.close()


def test_theta_wraps_on_full_circle_and_bounds_otherwise():
    env = ViewpointEnv("truth", start=(math.pi - 0.01, 0.5), **SMALL)
    env.reset(seed=0)
    _, _, term, _, info = env.step([1.0, 0.0])
    assert not term and info["theta"] == pytest.approx(-math.pi + 0.04)
    env.close()
    env = ViewpointEnv("truth", workspace=Workspace(theta_min=-1.0, theta_max=0.0), start=(-0.02, 0.5), **SMALL)
    env.reset(seed=0)
    _, r, term, _, _ = env.step([1.0, 0.0])
    assert term and r == -1.0
    env.close()


def test_truncation_after_max_steps_never_termination():
    env = ViewpointEnv("truth", image_size=32, render_size=48, max_steps=5, start=(0.0, 0.6))
    env.reset(seed=2)
    for t in range(1, 6):
        _, _, term, trunc, info = env.step([0.2, 0.0])
        assert not term and trunc == (t == 5) and info["step"] == t
    env.close()


def test_reward_is_the_oracles_verdict():
    oracle = ScriptedOracle([0.0, 0.7, 0.59, 0.6, 1.0, 0.1])
    env = ViewpointEnv(oracle, **SMALL, r_detect=2.0, r_exist=-0.25)
    env.reset(seed=0)
    rewards = [env.step([0.1, 0.5])[1] for _ in range(5)]
    assert rewards == [2.0, -0.25, 2.0, 2.0, -0.25]  # confidences 0.7, 0.59, 0.6, 1.0, 0.1 against 0.6
    env.close()


def test_rollout_until_first_reward_stops_there_with_the_same_first_reward():
    confidences = [0.0, 0.1, 0.2, 0.9, 0.1, 0.8]  # the reset's frame, then steps 1, 2, 3 (the first reward), ...
    runs = []
    for short in (False, True):
        env = ViewpointEnv(ScriptedOracle(confidences), **SMALL)
        runs.append(rollout(env, lambda obs, info: np.array([0.1, 0.5], np.float32), 0, 5, short))
        env.close()
    full, short = runs
    assert full.first_reward == short.first_reward == 3
    assert full.length == SMALL["max_steps"] and short.length == 3 and not short.terminated
    assert short.ret == pytest.approx(-0.1 - 0.1 + 1.0) and short.trajectory == full.trajectory[:4]


def test_truth_oracle_agrees_with_berrydata_annotation():
    env = ViewpointEnv("truth", image_size=64, render_size=160, max_steps=20, start=(0.3, 0.8))
    env.reset(seed=4)
    u = env.unwrapped
    seen = 0
    for k in range(6):
        env.step([0.6, 0.1])
        cam = u.camera_config.at(u.theta, u.phi)
        r = u.scene.render(cam, np.random.default_rng(k), u._lighting)
        verdict = u.oracle(r, cam, u.scene)
        anns = annotate_view(u.plant, cam, r.rgb, r.berry_mask, u.scene.berry_meshes, AnnotateConfig())
        ripe = [a.visible_fraction for a in anns if a.category_id == 2 and a.visible_pixels >= u.oracle.min_pixels]
        assert verdict.confidence == pytest.approx(max(ripe, default=0.0))
        assert len(verdict.scores) == len(ripe)
        seen += len(ripe)
    assert seen > 0  # the pose sequence does see ripe berries
    env.close()


def test_detector_oracle_reward(tmp_path):
    import torch

    from berrydet import Detector
    from berrydet.checkpoint import save_checkpoint
    from berrydet.model import YOLO

    torch.manual_seed(0)
    p = tmp_path / "det.pt"
    save_checkpoint(p, YOLO("yolov2-tiny", 2, width=0.25).eval(), 64, ["unripe", "ripe"], [1, 2])
    from berryrl.env import DetectorOracle

    env = ViewpointEnv(DetectorOracle(str(p), conf_thresh=0.0), image_size=32, max_steps=6, p_thresh=0.0005)
    assert env.camera_config.image_size == 64  # rendered at the detector's input size
    env.reset(seed=0)
    det = Detector.load(p)
    for _ in range(3):
        _, r, _, _, info = env.step([0.3, 0.5])
        conf = float(det.max_confidence(env._last_rgb)[0])
        assert info["confidence"] == pytest.approx(conf, rel=1e-4, abs=1e-6)
        assert r == (1.0 if conf >= 0.0005 else -0.1)
    env.close()


def test_eval_split_plants_are_unseen_and_in_order():
    env = ViewpointEnv("truth", split="eval", **SMALL)
    ids = []
    for s in (None, None, None):
        ids.append(env.reset(seed=s)[1]["plant_id"])
    assert ids == [EVAL_PLANT_BASE, EVAL_PLANT_BASE + 1, EVAL_PLANT_BASE + 2]
    assert env.reset(options={"plant_id": 7})[1]["plant_id"] == 7
    env.close()


def test_frame_stack_and_previous_pose():
    env = ViewpointEnv("truth", frame_stack=3, previous_pose=True, **SMALL)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (32, 32, 9) and obs["joints"].shape == (6,)
    assert np.array_equal(obs["image"][..., :3], obs["image"][..., 6:])  # padded with the first frame
    first = obs["image"][..., 6:].copy()
    obs, *_ = env.step([1.0, 1.0])
    assert np.array_equal(obs["image"][..., 3:6], first)
    assert np.allclose(obs["joints"][3:], [math.sin(-math.pi / 4), math.cos(-math.pi / 4), 0.1], atol=1e-6)
    env.close()


def test_observe_confidence_is_the_oracles_verdict_on_the_current_frame():
    env = ViewpointEnv("truth", observe_confidence=True, previous_pose=True, **SMALL)
    assert env.observation_space["joints"].shape == (7,)
    obs, info = env.reset(seed=3, options={"plant_id": 1})
    seen = [(obs["joints"][-1], info["confidence"])]
    for a in ([0.0, 1.0],) * 12 + ([0.0, -1.0],) * 30:  # down, then up and out of J (the camera stays)
        obs, r, term, trunc, info = env.step(a)
        seen.append((obs["joints"][-1], info["confidence"]))
        assert env.observation_space.contains(obs)
        if term:
            assert info["invalid"] and obs["joints"][-1] == pytest.approx(seen[-2][0])
            break
    assert term
    assert all(j == pytest.approx(c, abs=1e-6) for j, c in seen)
    assert max(c for _, c in seen) > 0  # a ripe berry was in view at some pose: the test can see a difference
    env.close()


@pytest.mark.parametrize("bad", [dict(image_size=3), dict(frame_stack=0), dict(split="test"), dict(start=(0.0, 1.5)),
                                 dict(observe_boxes=-1),
                                 dict(nonsense=1)])
def test_bad_options_are_one_line_errors(bad):
    with pytest.raises(RLError) as e:
        ViewpointEnv("truth", **bad)
    assert "\n" not in str(e.value)


def test_truth_oracle_counts_only_visible_ripe():
    o = TruthOracle(min_pixels=10 ** 9)
    env = ViewpointEnv(o, **SMALL, start=(0.0, 0.8))
    _, info = env.reset(seed=0)
    assert info["confidence"] == 0.0 and len(info["ripe_scores"]) == 0
    env.close()


def test_visible_ripe_is_the_same_count_whatever_the_oracle():
    # info["visible_ripe"] is ground truth: an oracle other than the truth one (here a scripted one, as a
    # detector would be) must report the same count, small berries excluded alike, pose for pose
    counts = []
    for oracle in ("truth", ScriptedOracle([0.0])):
        env = ViewpointEnv(oracle, **SMALL, start=(0.0, 0.8))
        _, info = env.reset(seed=3)
        seen = [info["visible_ripe"]]
        for a in ([1, 0], [0, -1], [-1, 1], [0.5, 0.5]):
            _, _, _, _, info = env.step(np.array(a, np.float32))
            seen.append(info["visible_ripe"])
        counts.append(seen)
        env.close()
    assert counts[0] == counts[1]
    assert sum(counts[0]) > 0, "the poses should see at least one ripe berry"


def test_probe_answers_as_a_step_there_would_and_leaves_the_episode_alone():
    env = ViewpointEnv("truth", **SMALL)
    a = np.array([0.6, 1.0], np.float32)
    env.reset(seed=5, options={"plant_id": 7})
    without = [env.step(a) for _ in range(2)]
    env.reset(seed=5, options={"plant_id": 7})
    th, ph = env.theta + 0.6 * 0.05, env.phi + 0.05
    rng_state = env.np_random.bit_generator.state
    probed = env.probe(th, ph)
    assert (env.theta, env.phi, env.t) == (-math.pi / 4, 0.1, 0)
    assert env.np_random.bit_generator.state == rng_state  # the episode's pixel noise stream is untouched
    assert probed.confidence == pytest.approx(without[0][4]["confidence"])
    for (obs0, r0, *_, info0) in without:  # the episode goes on exactly as without the probe, pixel for pixel
        obs, r, _, _, info = env.step(a)
        np.testing.assert_array_equal(obs["image"], obs0["image"])
        assert r == r0 and info["confidence"] == pytest.approx(info0["confidence"])
    with pytest.raises(RLError, match="outside the workspace"):
        env.probe(0.0, 1.5)
    env.close()


def test_shortest_first_reward_is_reachable_and_nothing_nearer_rewards():
    from berryrl.planners import shortest_first_reward

    env = ViewpointEnv("truth", image_size=32, render_size=64, split="eval")
    b = env.config.action_bound
    k, th, ph, probes = shortest_first_reward(env, EVAL_PLANT_BASE, max_steps=8, grid=1)
    assert k >= 2, "the test wants a plant whose start view is not rewarded"
    th0, ph0 = env.config.start
    assert max(abs(th - th0), abs(ph - ph0)) <= k * b + 1e-9
    # a straight line of k equal steps ends on a rewarded pose at step k ...
    env.reset(seed=0, options={"plant_id": EVAL_PLANT_BASE})
    a = np.array([(th - th0) / (k * b), (ph - ph0) / (k * b)], np.float32)
    rewards = [env.step(a)[1] for _ in range(k)]
    assert rewards[-1] == env.config.r_detect
    # ... and no grid pose in the nearer rings is rewarded (an off-grid pose on the way may be)
    for i in range(-(k - 1), k):
        for j in range(-(k - 1), k):
            if env.workspace.contains(th0 + i * b, ph0 + j * b):
                assert env.probe(th0 + i * b, ph0 + j * b).confidence < env.config.p_thresh
    assert probes >= 1
    env.close()


def test_observe_boxes_are_the_oracles_best_boxes_on_the_current_frame():
    oracle = ScriptedOracle([0.3, 0.7])
    env = ViewpointEnv(oracle, observe_confidence=True, observe_boxes=2, **SMALL)
    assert env.observation_space["joints"].shape == (3 + 1 + 10,)
    obs, info = env.reset(seed=0)
    for _ in range(2):
        j = obs["joints"]
        assert j[3] == pytest.approx(info["confidence"])
        # the scripted oracle answers one box, centred (0.5, 0.5), 0.2 wide and high; the second slot is empty
        np.testing.assert_allclose(j[4:9], [0.5, 0.5, 0.2, 0.2, info["confidence"]], atol=1e-6)
        assert not j[9:].any()
        assert env.observation_space.contains(obs)
        obs, _, _, _, info = env.step(np.zeros(2, np.float32))
    env.close()


def test_box_features_take_the_best_first():
    from berryrl.env import box_features

    v = Verdict(1.2, np.array([[0.0, 0.0, 0.2, 0.4], [0.5, 0.5, 1.3, 1.0], [0.1, 0.1, 0.2, 0.2]], np.float32),
                np.array([0.3, 1.2, 0.6], np.float32))
    f = box_features(v, 4).reshape(4, 5)
    np.testing.assert_allclose(f[0], [0.75, 0.75, 0.5, 0.5, 1.0], atol=1e-6)  # clipped to the image and to 1
    np.testing.assert_allclose(f[1], [0.15, 0.15, 0.1, 0.1, 0.6], atol=1e-6)
    np.testing.assert_allclose(f[2], [0.1, 0.2, 0.2, 0.4, 0.3], atol=1e-6)
    assert not f[3].any()


def test_shortest_first_reward_does_not_jump_the_gap_of_a_partial_theta_range():
    from berryrl.planners import shortest_first_reward

    th0 = -math.pi / 4
    # theta in [th0 - 0.01, th0 - 0.19 + 2 pi]: a 0.18 rad gap just below the start. th0 - 0.2 lies in J
    # (beyond the gap) but the straight line to it crosses the gap: the planner must not count it
    ws = Workspace(theta_min=th0 - 0.01, theta_max=th0 - 0.01 + 2 * math.pi - 0.18)
    assert ws.contains(th0 - 0.2, 0.1) and not ws.contains(th0 - 0.1, 0.1)
    env = ViewpointEnv(ScriptedOracle([0.0]), **SMALL, workspace=ws)
    k, _, _, probes = shortest_first_reward(env, 3, max_steps=4, grid=1)
    assert k == -1
    # theta offsets 0..4 steps (none below: the gap), phi offsets -2..4 steps (phi >= 0): 5 x 7 poses
    assert probes == 5 * 7
    env.close()
