"""The viewpoint-optimisation environment: a camera on the hemisphere over a strawberry plant.

Registered as ``berryrl/Viewpoint-v0``::

    env = gym.make("berryrl/Viewpoint-v0", oracle="truth")              # no detector needed
    env = gym.make("berryrl/Viewpoint-v0", oracle="runs/det/best.pt")   # the paper's reward oracle

=================  ============================================================================
Observation        ``Dict(image=Box(0, 255, (S, S, 3k), uint8), joints=Box((3 + ...,), float32))``:
                   the last k frames (``frame_stack``, newest last; 1 = the paper) resized to S
                   (``image_size``, 256 as the original) and the pose as (sin θ, cos θ, φ), without
                   the ±π wrap, followed by the previous pose when ``previous_pose``, followed by the
                   oracle's ripe confidence on the current frame when ``observe_confidence`` (what π4
                   and π5 act on; the paper's agent saw only the image and the pose), followed by
                   its ``observe_boxes`` best ripe boxes as (cx, cy, w, h, score) (what π5 steers by).
Action             ``Box(-1, 1, (2,), float32)``: (Δθ, Δφ) in units of ``action_bound`` = 0.05 rad.
Reward             R_invalid = -1 for a move out of J (the camera stays); else R_detect = +1 when the
                   oracle's maximum ripe confidence is >= P_thresh = 0.6, else R_exist = -0.1.
Start state        j0 = (θ = -π/4, φ = 0.1) over a new plant from berrydata's generator; lighting
                   sampled once per episode from the scene config, pixel noise per frame.
Termination        a move out of the workspace J (berrydata's ``Workspace``).
Truncation         after ``max_steps`` = 100 steps (never reported as termination).
Info               theta, phi (rad), confidence, detected (bool), rewarded (bool: this step earned
                   R_detect, the one rule of a first reward, see ``berryrl.episode``), ripe_boxes (K, 4) xyxy in [0, 1]
                   image units and ripe_scores (K,) from the oracle, visible_ripe (ground truth: ripe
                   berries with visible_fraction >= 0.5 and >= 4 visible pixels), truth_confidence and
                   truth_detected (the truth oracle's confidence on the same frame and whether it
                   reaches P_thresh: what a detector oracle should have said), invalid (bool), plant_id, step.
=================  ============================================================================

Plants: episode plants come from ``berrydata.seeds.plant_rng(plant_seed, plant_id)``. Training
plants (``split="train"``) draw ``plant_id`` in ``[0, TRAIN_PLANT_END)`` from the environment's
generator; evaluation plants (``split="eval"``) are ``EVAL_PLANT_BASE + k``, k = 0, 1, ... in order
(or ``reset(options={"plant_id": ...})``: how validation and final-test plants are run), so no
evaluated plant is ever trained on and every policy can be run on the very same plants. The plant
sets and what each is for: ``berryrl.protocol``.

Oracles (``oracle=``, ``berryrl.oracles``): ``"truth"`` (``TruthOracle``: confidence = the largest visible fraction of a
ripe berry, exact, from the segmentation; fast, for ablations and tests), a berrydet checkpoint path
or ``berrydet.Detector`` (``DetectorOracle``: the paper's scheme, the frame rendered at the
detector's input size), or any object with the ``Oracle`` protocol.

Memory: pybullet never frees the visual shapes of removed bodies (~9 MB a plant, see berrydata.collect),
so a process that runs thousands of episodes grows; long runs recycle their rendering processes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from berrydata.annotate import berry_visibility
from berrydata.camera import CameraConfig, Workspace
from berrydata.options import check_settings, setting
from berrydata.seeds import plant_rng
from berrydata.plant import PlantConfig, generate_plant
from berrydata.scene import RENDERERS, Lighting, Scene, SceneConfig

from .episode import Episode
from .errors import RLError
from .protocol import EVAL_PLANT_BASE, TEST_PLANT_BASE, TRAIN_PLANT_END, VALID_PLANT_BASE
from .oracles import (MIN_PICK_PIXELS, RIPE, DetectorOracle, Oracle, TruthOracle, Verdict, box_features,
                      empty_verdict, make_oracle)

__all__ = ["EnvConfig", "PAPER_EPISODE_STEPS", "evaluation_options", "option_dict", "ViewpointEnv", "Verdict", "Oracle",
           "TruthOracle", "DetectorOracle", "make_oracle", "step_many", "rollouts",
           "EVAL_PLANT_BASE", "TEST_PLANT_BASE", "VALID_PLANT_BASE", "RIPE", "box_features", "rollout", "encode_joints", "wrap_angle"]

PAPER_EPISODE_STEPS = 100  # the paper's episode; evaluation runs it whatever length an agent was trained on


def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def encode_joints(theta: float, phi: float) -> np.ndarray:
    """(sin θ, cos θ, φ) float32: continuous across θ = ±π."""
    return np.array([math.sin(theta), math.cos(theta), phi], np.float32)


@dataclass(frozen=True)
class EnvConfig:
    """The environment's numbers; defaults from the paper and its original implementation. The fields
    with a help text are ``berryrl train``'s options (``berrydata.options``); ``berryrl.config``'s
    presets set some of them."""

    image_size: int = setting(256, "Observation side, px (the original resized its frames to 256).",
                              min=16, max=1024)
    render_size: int | None = setting(None, "Rendered side, px.", min=16, max=2048,
                                      shown="the detector's input size; with --oracle truth the image size")
    max_steps: int = setting(PAPER_EPISODE_STEPS, "Training episode length (truncated, bootstrapped); validation "
                             "and `berryrl eval` run the paper's 100 steps whatever it is.", min=1)
    action_bound: float = 0.05  # rad per step and joint, the paper's
    start: tuple[float, float] = (-math.pi / 4, 0.1)  # j0 (theta, phi) rad, the paper's
    r_invalid: float = -1.0
    r_detect: float = 1.0
    r_exist: float = -0.1
    p_thresh: float = 0.6  # the paper's detection threshold on the ripe confidence
    frame_stack: int = setting(1, "Frames in the observation (the paper: 1).", min=1, max=16)
    previous_pose: bool = setting(False, "Add the previous pose to the joints (the paper: no).")
    observe_confidence: bool = setting(False, "Add the oracle's ripe confidence on the current frame to the "
                                       "joints (what π4/π5 see; the paper: no).")
    observe_boxes: int = setting(0, "Add the oracle's K best ripe boxes (cx, cy, w, h, score) to the joints "
                                 "(what π5 steers by; the paper: 0).", min=0, max=8)
    renderer: str | None = setting(None, "berrydata's renderer: gl (OpenGL, headless EGL), tiny (pybullet "
                                   "TinyRenderer) or auto (gl where a context can be made).", choices=RENDERERS,
                                   shown="the scene's, auto")
    oracle_size: int | None = setting(None, "Run the detector oracle at this input side, px, a multiple of 32 "
                                      "(the frame is rendered at it).", min=32,
                                      shown="the detector's training size")
    split: str = "train"  # "train": random training plants; "eval": evaluation plants in order
    plant_seed: int = 0  # the plant generator's seed (plants are plant_rng(plant_seed, plant_id))
    camera: CameraConfig = field(default_factory=CameraConfig)
    workspace: Workspace = field(default_factory=Workspace)
    plant: PlantConfig = field(default_factory=PlantConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)

    def __post_init__(self):
        def bad(name, what):
            raise RLError(f"env.{name} must be {what}, got {getattr(self, name)!r}")

        for name in ("image_size", "render_size", "max_steps", "frame_stack", "observe_boxes", "oracle_size"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int) and not isinstance(v, bool)):
                bad(name, "an integer")
        check_settings(self, RLError, prefix="env.")
        if not (0 < self.action_bound <= 1):
            bad("action_bound", "in (0, 1] rad")
        if self.split not in ("train", "eval"):
            bad("split", "'train' or 'eval'")
        if not (0 <= self.p_thresh <= 1):
            bad("p_thresh", "in [0, 1]")
        if not self.workspace.contains(*self.start):
            bad("start", "a pose inside the workspace J")


def step_many(envs: list, actions) -> list[tuple]:
    """``env.step(action)`` for several environments, with one oracle call for all the frames whose
    oracles are alike (the same ``key``: one batched detector pass instead of one a frame). Returns
    each environment's (obs, reward, terminated, truncated, info)."""
    looks = [env._move(a) for env, a in zip(envs, actions)]
    results: list = [env._left_workspace if look is None else None for env, look in zip(envs, looks)]
    groups: dict = {}
    for i, (env, look) in enumerate(zip(envs, looks)):
        if look is not None:
            groups.setdefault(getattr(env.oracle, "key", ("own", i)), []).append(i)
    for idx in groups.values():
        oracle = envs[idx[0]].oracle
        items = [(*looks[i], envs[i].scene) for i in idx]
        verdicts = oracle.batch(items) if hasattr(oracle, "batch") else [oracle(*it) for it in items]
        for i, v in zip(idx, verdicts):
            results[i] = envs[i]._finish(*looks[i], v)
    return results


def option_dict(cfg: EnvConfig) -> dict:
    """The command-line fields of ``cfg`` (those with a help text) as a dict: what a run's config.json and
    its checkpoints record of the environment, and what ``ViewpointEnv(**...)`` takes back."""
    return {f.name: getattr(cfg, f.name) for f in fields(EnvConfig) if f.metadata.get("cli")}


def evaluation_options(options: dict, max_steps: int = PAPER_EPISODE_STEPS) -> dict:
    """An agent's environment options as evaluated: its observation and reward, the evaluation's
    episode length (training episodes may be shorter: ``berryrl train --max-steps``)."""
    return {**options, "max_steps": max_steps}


def rollout(env, act, seed: int | None, plant_id: int, until_first_reward: bool = False,
            trajectory: bool = True) -> Episode:
    """Run ``act(obs, info) -> action`` for one episode on plant ``plant_id``, reset with ``seed``.

    ``until_first_reward`` stops the episode at its first rewarded step (neither terminated nor
    truncated): ``first_reward`` is the same as the full episode's, ``ret`` and ``length`` are only the
    prefix's. ``trajectory`` False keeps no trajectory."""
    obs, info = env.reset(seed=seed, options={"plant_id": plant_id})
    ep = Episode(trajectory=[] if trajectory else None).start(info)
    while True:
        obs, r, term, trunc, info = env.step(act(obs, info))
        ep.step(r, term, info)
        if term or trunc or (until_first_reward and ep.first_reward > 0):
            return ep


def rollouts(envs: list, act_many, seeds, plant_ids, trajectory: bool = False) -> list[Episode]:
    """``rollout`` on each plant of ``plant_ids`` (episode k reset with ``seeds[k]``), the environments
    ``envs`` stepped together: ``act_many(observations) -> (N, 2)`` acts for every running episode at
    once and ``step_many`` gives their frames to the oracle in one call; an environment whose episode
    ends takes the next plant. Returns the episodes in plant order, each the episode ``rollout`` runs on
    its own (with one environment, step for step; with several, up to the last bits of a batched
    network's arithmetic)."""
    out: list = [None] * len(plant_ids)
    todo = list(range(len(plant_ids)))[::-1]
    running: dict = {}  # environment index -> [episode index, Episode, observation]

    def start(j: int) -> None:
        k = todo.pop()
        obs, info = envs[j].reset(seed=seeds[k], options={"plant_id": int(plant_ids[k])})
        running[j] = [k, Episode(trajectory=[] if trajectory else None).start(info), obs]

    for j in range(min(len(envs), len(plant_ids))):
        start(j)
    while running:
        js = sorted(running)
        actions = act_many([running[j][2] for j in js])
        for j, (obs, r, term, trunc, info) in zip(js, step_many([envs[j] for j in js], list(actions))):
            k, ep, _ = running[j]
            ep.step(r, term, info)
            if term or trunc:
                out[k] = ep
                del running[j]
                if todo:
                    start(j)
            else:
                running[j][2] = obs
    return out


class ViewpointEnv(gym.Env):
    """See the module docstring for the table of observation, action, reward and episode ends."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, oracle: Any = "truth", config: EnvConfig | None = None, render_mode: str | None = None,
                 device=None, **overrides):
        config = config or EnvConfig()
        names = {f.name for f in fields(EnvConfig)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise RLError(f"unknown environment option(s): {', '.join(unknown)}")
        overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
        cfg = replace(config, **overrides)
        if cfg.renderer is not None:  # "auto", "gl" or "tiny": berrydata's scene.renderer
            cfg = replace(cfg, scene=replace(cfg.scene, renderer=cfg.renderer))
        self.config = cfg
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise RLError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.oracle = make_oracle(oracle, device=device, input_size=cfg.oracle_size)
        size = cfg.render_size or self.oracle.render_size or cfg.image_size
        self.camera_config = replace(cfg.camera, image_size=int(size))
        self.workspace = cfg.workspace
        s, k = cfg.image_size, cfg.frame_stack
        ws = cfg.workspace
        lo = np.array([-1, -1, ws.phi_min], np.float32)
        hi = np.array([1, 1, ws.phi_max], np.float32)
        if cfg.previous_pose:
            lo, hi = np.concatenate([lo, lo]), np.concatenate([hi, hi])
        if cfg.observe_confidence:
            lo, hi = np.append(lo, np.float32(0)), np.append(hi, np.float32(1))
        if cfg.observe_boxes:
            lo = np.concatenate([lo, np.zeros(5 * cfg.observe_boxes, np.float32)])
            hi = np.concatenate([hi, np.ones(5 * cfg.observe_boxes, np.float32)])
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (s, s, 3 * k), np.uint8),
            "joints": spaces.Box(lo, hi, dtype=np.float32),
        })
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._scene: Scene | None = None
        self._eval_next = 0
        self.plant = None
        self.theta = self.phi = 0.0
        self._frames: list[np.ndarray] = []
        self._last_rgb = None
        self._last_verdict = empty_verdict()
        self._last_truth = 0.0
        self._left_workspace = None

    # -- helpers -------------------------------------------------------------------------------
    @property
    def scene(self) -> Scene:
        if self._scene is None:
            self._scene = Scene(self._scene_config(), leaflet_size=self.config.plant.leaflet_size)
        return self._scene

    def _scene_config(self) -> SceneConfig:
        """The scene config; with the oracle on CUDA device N and no gl_device chosen, gl renders on
        the EGL device of CUDA device N where the driver has one (NVIDIA's EGL_CUDA_DEVICE_NV)."""
        sc = self.config.scene
        dev = str(getattr(getattr(self.oracle, "detector", None), "device", "") or "")
        if sc.renderer == "tiny" or sc.gl_device != -1 or not dev.startswith("cuda"):
            return sc
        index = int(dev.split(":")[1]) if ":" in dev else 0
        from berrydata.errors import RendererError
        from berrydata.render_gl import egl_devices

        try:
            if any(d["cuda_device"] == index for d in egl_devices()):
                return replace(sc, gl_device=index)
        except RendererError:  # no EGL library: the scene falls back (auto) or says so (gl)
            pass
        return sc

    def _render(self):
        """Render the current pose: (render, camera)."""
        cam = self.camera_config.at(self.theta, self.phi)
        return self.scene.render(cam, self.np_random, self._lighting), cam

    def _judge(self, r, cam, verdict: Verdict):
        """Given the oracle's verdict on render ``r``: (frame at image_size, verdict, visible_ripe), and
        the truth oracle's confidence on the same render (the reward the truth would have given)."""
        if isinstance(self.oracle, TruthOracle):
            n_vis = int((verdict.scores >= 0.5).sum())
            truth_conf = verdict.confidence
        else:
            vis = [v for v in berry_visibility(self.plant, cam, r.berry_mask, self.scene.berry_meshes, RIPE)
                   if v.visible_pixels >= MIN_PICK_PIXELS]
            n_vis = sum(1 for v in vis if v.visible_fraction >= 0.5)
            truth_conf = max((v.visible_fraction for v in vis), default=0.0)
        frame = r.rgb
        s = self.config.image_size
        if frame.shape[0] != s:
            frame = cv2.resize(frame, (s, s), interpolation=cv2.INTER_AREA)
        self._last_rgb, self._last_verdict, self._last_nvis = r.rgb, verdict, n_vis
        self._last_truth = float(truth_conf)
        return frame, verdict, n_vis

    def _look(self):
        """Render the current pose, ask the oracle; returns (frame at image_size, verdict, visible_ripe)."""
        r, cam = self._render()
        return self._judge(r, cam, self.oracle(r, cam, self.scene))

    def _obs(self):
        k = self.config.frame_stack
        frames = self._frames[-k:]
        frames = [frames[0]] * (k - len(frames)) + frames
        j = encode_joints(self.theta, self.phi)
        if self.config.previous_pose:
            j = np.concatenate([j, encode_joints(*self._prev)])
        if self.config.observe_confidence:
            j = np.append(j, np.float32(min(max(self._last_verdict.confidence, 0.0), 1.0)))
        if self.config.observe_boxes:
            j = np.concatenate([j, box_features(self._last_verdict, self.config.observe_boxes)])
        return {"image": np.concatenate(frames, axis=2) if k > 1 else frames[0].copy(), "joints": j}

    def _info(self, verdict: Verdict, n_vis: int, invalid: bool = False) -> dict:
        return {
            "theta": self.theta, "phi": self.phi, "confidence": verdict.confidence,
            "detected": verdict.confidence >= self.config.p_thresh,
            "rewarded": (not invalid) and self.t > 0 and verdict.confidence >= self.config.p_thresh,
            "ripe_boxes": verdict.boxes, "ripe_scores": verdict.scores, "visible_ripe": n_vis,
            "truth_confidence": self._last_truth, "truth_detected": self._last_truth >= self.config.p_thresh,
            "invalid": invalid, "plant_id": self.plant_id, "step": self.t,
        }

    # -- gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._eval_next = 0
        options = options or {}
        cfg = self.config
        if "plant_id" in options:
            self.plant_id = int(options["plant_id"])
        elif cfg.split == "eval":
            self.plant_id = EVAL_PLANT_BASE + self._eval_next
            self._eval_next += 1
        else:
            self.plant_id = int(self.np_random.integers(0, TRAIN_PLANT_END))
        self.plant = generate_plant(cfg.plant, plant_rng(cfg.plant_seed, self.plant_id), self.plant_id)
        self.scene.set_plant(self.plant)
        self._lighting = Lighting.sample(cfg.scene, self.np_random)
        self.theta, self.phi = float(cfg.start[0]), float(cfg.start[1])
        self._prev = (self.theta, self.phi)
        self.t = 0
        frame, verdict, n_vis = self._look()
        self._frames = [frame]
        return self._obs(), self._info(verdict, n_vis)

    def step(self, action):
        look = self._move(action)
        if look is None:
            return self._left_workspace
        r, cam = look
        return self._finish(r, cam, self.oracle(r, cam, self.scene))

    def _move(self, action):
        """The first half of ``step``: move and render. Returns (render, camera) for the oracle, then
        ``_finish``; or None for a move out of J, whose result is then in ``_left_workspace``."""
        if self.plant is None:
            raise RuntimeError("call reset() before step()")
        cfg = self.config
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0) * cfg.action_bound
        theta, phi = self.theta + float(a[0]), self.phi + float(a[1])
        if self.workspace.full_circle:
            theta = wrap_angle(theta)
        self.t += 1
        if not self.workspace.contains(theta, phi):
            # the camera stays where it was and the episode ends
            self._prev = (self.theta, self.phi)
            self._frames.append(self._frames[-1])
            v = self._last_verdict
            self._left_workspace = (self._obs(), cfg.r_invalid, True, False, self._info(v, self._last_nvis, invalid=True))
            return None
        self._prev = (self.theta, self.phi)
        self.theta, self.phi = theta, phi
        return self._render()

    def _finish(self, r, cam, verdict: Verdict):
        """The second half of ``step``, given the oracle's verdict on the render."""
        cfg = self.config
        frame, verdict, n_vis = self._judge(r, cam, verdict)
        self._frames.append(frame)
        self._frames = self._frames[-cfg.frame_stack:]
        reward = cfg.r_detect if verdict.confidence >= cfg.p_thresh else cfg.r_exist
        return self._obs(), reward, False, self.t >= cfg.max_steps, self._info(verdict, n_vis)

    def probe(self, theta: float, phi: float) -> Verdict:
        """The oracle's verdict at pose (theta, phi) rad in J on the current plant, without moving the
        camera or touching the episode. It renders with the episode's lighting and its own pixel-noise
        generator: the truth oracle answers exactly as a step there would, a detector sees other
        noise. For analysis: reward maps, the shortest way to a first reward."""
        if self.plant is None:
            raise RuntimeError("call reset() before probe()")
        if not self.workspace.contains(theta, phi):
            raise RLError(f"pose (theta={theta:.4f}, phi={phi:.4f}) lies outside the workspace J")
        cam = self.camera_config.at(wrap_angle(theta) if self.workspace.full_circle else theta, phi)
        r = self.scene.render(cam, np.random.default_rng(0), self._lighting)
        return self.oracle(r, cam, self.scene)

    def render(self):
        if self.render_mode != "rgb_array" or self._last_rgb is None:
            return None
        img = self._last_rgb.copy()
        h, w = img.shape[:2]
        for b, s in zip(self._last_verdict.boxes, self._last_verdict.scores):
            x0, y0, x1, y1 = (b * np.array([w, h, w, h])).astype(int)
            col = (255, 255, 0) if s >= self.config.p_thresh else (255, 255, 255)
            cv2.rectangle(img, (x0, y0), (x1, y1), col, 1)
        return img

    def close(self):
        if self._scene is not None:
            self._scene.close()
            self._scene = None
