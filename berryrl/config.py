"""Settings without torch: DDPG's configuration and the agents' presets, and ``berryrl train``'s typed
configuration.

* ``DDPGConfig``: every hyperparameter of DDPG (``berryrl.ddpg`` names each departure from the paper).
* Presets, one name for an agent's settings: DDPG's numbers (``PRESETS``) and the observation they go
  with (``PRESET_ENV``: fields of ``berryrl.env.EnvConfig``). ``berry`` (the default) is the best
  measured; ``paper`` is the paper's DDPG and observation, exact; ``modern`` the modern DDPG with the
  paper's observation.
* ``TrainConfig``: ``berryrl train``'s options besides the environment's, the one source of their
  defaults, help and ranges (the command's options are generated from it and from ``EnvConfig``,
  ``berrydata.options``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from berrydata.options import check_settings, setting

from .errors import RLError
from .protocol import MIN_VALIDATION_PLANTS

__all__ = ["DDPGConfig", "PRESETS", "PRESET_ENV", "DEFAULT_PRESET", "preset", "TrainConfig", "DDPG_OVERRIDES"]


@dataclass(frozen=True)
class DDPGConfig:
    preset: str = "paper"
    lr_actor: float = 1e-4
    lr_critic: float = 1e-3
    critic_l2: float = 1e-2  # Lillicrap's L2 weight decay on the critic
    tau: float = 1e-3
    gamma: float = 0.99
    batch: int = 16
    buffer: int = 100_000  # transitions
    warmup: int = 10_000  # uniform random actions before learning starts
    updates_per_step: float = 1.0
    hidden: int = 200
    filters: int = 32
    convs: int = 5
    noise: str = "ou"  # "ou" or "gaussian"
    ou_theta: float = 0.15
    ou_sigma: float = 0.2
    ou_dt: float = 1.0
    noise_sigma: float = 0.2  # gaussian: start
    noise_sigma_end: float = 0.2  # gaussian: end of the linear decay
    noise_decay_steps: int = 1  # steps over which the gaussian sigma decays
    n_step: int = 1
    double_q: bool = False
    target_noise: float = 0.0  # std of the target-policy smoothing noise (0: off)
    target_noise_clip: float = 0.5
    augment: bool = False  # random shift
    shared_encoder: bool = False  # the actor reads the critic's (detached) conv features
    pre_tanh_l2: float = 0.0  # [pre-tanh-L2] weight of mean(pre-activation^2) in the actor's loss (0: off)
    demo_share: float = 0.0  # [demonstrations] share of each batch drawn from planner demonstrations (0: off)
    bc_weight: float = 0.0  # [behaviour-cloning] weight of the Q-filtered BC term on them, relative to mean |Q|
    max_lag: int = 32  # parallel: how many steps the actor may run ahead of the updates owed

    def __post_init__(self):
        for name in ("lr_actor", "lr_critic", "tau", "gamma"):
            v = getattr(self, name)
            if not (0 < v <= 1):
                raise RLError(f"ddpg.{name} must be in (0, 1], got {v!r}")
        for name in ("batch", "buffer", "hidden", "filters", "convs", "n_step", "noise_decay_steps", "max_lag"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise RLError(f"ddpg.{name} must be an integer >= 1, got {v!r}")
        if not (isinstance(self.warmup, int) and self.warmup >= 0):
            raise RLError(f"ddpg.warmup must be an integer >= 0, got {self.warmup!r}")
        if not self.updates_per_step > 0:
            raise RLError(f"ddpg.updates_per_step must be > 0, got {self.updates_per_step!r}")
        if not (isinstance(self.pre_tanh_l2, (int, float)) and self.pre_tanh_l2 >= 0):
            raise RLError(f"ddpg.pre_tanh_l2 must be >= 0, got {self.pre_tanh_l2!r}")
        if not (isinstance(self.demo_share, (int, float)) and 0 <= self.demo_share < 1):
            raise RLError(f"ddpg.demo_share must be in [0, 1), got {self.demo_share!r}")
        if not (isinstance(self.bc_weight, (int, float)) and self.bc_weight >= 0):
            raise RLError(f"ddpg.bc_weight must be >= 0, got {self.bc_weight!r}")
        if self.noise not in ("ou", "gaussian"):
            raise RLError(f"ddpg.noise must be 'ou' or 'gaussian', got {self.noise!r}")


_MODERN = dict(
    critic_l2=0.0, tau=0.01, batch=32, warmup=2_000,
    noise="gaussian", noise_sigma=0.5, noise_sigma_end=0.1, noise_decay_steps=20_000,  # [decaying-noise]
    n_step=3,  # [n-step]
    double_q=True, target_noise=0.2,  # [clipped-double-Q], [target-smoothing]
    augment=True,  # [random-shift]
    shared_encoder=True,  # [shared-encoder]
)

# The agents' presets: DDPG's numbers (PRESETS) and the observation they go with (PRESET_ENV, fields of
# berryrl.env.EnvConfig that differ from its defaults, which are the paper's).
PRESETS = {
    "paper": DDPGConfig(),  # the paper's DDPG, exact (the original's defects fixed, each named in berryrl.ddpg)
    "modern": DDPGConfig(preset="modern", **_MODERN),  # the modern departures, the paper's observation
    # the best measured: modern DDPG, a 64 px observation and the oracle's confidence in it
    # (docs/experiments/2026-12-17-reproduce-cpu-from-empty.md: 70.67 +- 3.79 sd over 3 seeds in 8 minutes
    # of training, against 69.40 for the best baseline and 69.36 +- 5.13 for the paper's observation in 25)
    # and the actor's pre-tanh L2 penalty at 0.001, against saturated actors: on validation plants 30-79,
    # five seeds each, 70.11 [62.64, 76.82] against 54.71 [48.43, 60.72] without it, no seed saturated
    # against one (docs/experiments/2026-12-22-pre-tanh-seeds.md)
    "berry": DDPGConfig(preset="berry", **_MODERN, pre_tanh_l2=0.001),
}
PRESET_ENV: dict[str, dict] = {
    "paper": {},
    "modern": {},
    "berry": {"image_size": 64, "observe_confidence": True},
}
DEFAULT_PRESET = "berry"


def preset(name: str, **overrides) -> DDPGConfig:
    """The DDPG configuration of preset ``name`` with ``overrides`` (None: the preset's)."""
    if name not in PRESETS:
        raise RLError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    known = {f.name for f in fields(DDPGConfig)}
    bad = sorted(set(overrides) - known)
    if bad:
        raise RLError(f"unknown DDPG option(s): {', '.join(bad)}")
    return replace(PRESETS[name], **{k: v for k, v in overrides.items() if v is not None})


# the DDPGConfig fields ``berryrl train`` can override one by one (None: the preset's)
DDPG_OVERRIDES = ("warmup", "buffer", "batch", "gamma", "pre_tanh_l2", "updates_per_step", "demo_share", "bc_weight")


@dataclass(frozen=True)
class TrainConfig:
    """``berryrl train``: what to train (the preset and its overrides, demonstrations) and how (steps,
    processes, checkpoints, devices). The environment's options are ``berryrl.env.EnvConfig``'s."""

    out: str = setting(cli=False)
    preset: str = setting(DEFAULT_PRESET, "The agent's named settings: berry (the best measured: modern DDPG, "
                          "64 px image and the oracle's confidence), paper (the paper's, exact) or modern (modern "
                          "DDPG, the paper's observation); flags override single fields.", choices=tuple(PRESETS))
    steps: int = setting(240_000, "Environment steps to train for (the paper's agent: about 240k).", min=1)
    seed: int = setting(0, "Seed of the networks, the noise and the training plants.")
    warmup: int | None = setting(None, "Random warm-up steps.", min=0, shown="the preset's")
    buffer: int | None = setting(None, "Replay capacity, transitions.", min=1, shown="the preset's")
    batch: int | None = setting(None, "Batch size.", min=1, shown="the preset's")
    gamma: float | None = setting(None, "Discount factor.", min=0, max=1, min_open=True, shown="the preset's, 0.99")
    pre_tanh_l2: float | None = setting(None, "Weight of the actor's pre-tanh L2 penalty (keeps it out of "
                                        "saturation).", min=0, shown="0, off")
    updates_per_step: float | None = setting(None, "Updates per environment step.", min=0, min_open=True,
                                             shown="1")
    demos: int = setting(0, "Plan demonstrations on this many training plants first (ways to a first reward, "
                         "see --demo-planner; cached in OUT/demos.npz) and learn from them too (DDPGfD); 0: off.",
                         min=0)
    demo_planner: str = setting("nearest", "nearest: each plant's own shortest way to a reward (omniscient); "
                                "path: one search path for every plant, the best on those plants' reward maps "
                                "(what a policy can follow from the pose and the confidence alone).",
                                choices=("nearest", "path"))
    demo_miss_cost: float | None = setting(None, "The path planner's cost of a plant its path never rewards, in "
                                           "steps: lower favours the plants rewarded near the start over "
                                           "reaching more of them.", min=0, min_open=True,
                                           shown="26, the path's 16 steps + 10")
    demo_share: float | None = setting(None, "Share of each batch drawn from the demonstrations.", min=0, max=1,
                                       min_open=True, max_open=True, shown="with --demos: 0.25")
    bc_weight: float | None = setting(None, "Weight of the Q-filtered behaviour-cloning term on them, relative "
                                      "to mean |Q|.", min=0, shown="with --demos: 0.4, TD3+BC's")
    serial: bool = setting(False, "One process, deterministic: the learner steps the --actors environments "
                           "itself, together, one batched oracle call for all (default: actor processes and "
                           "learner in parallel).")
    actors: int = setting(1, "Environments feeding the one learner, each in its own actor process (with "
                          "--serial: stepped together in this one); the update ratio stays exact. A bigger "
                          "machine: cores - 1.", min=1)
    max_minutes: float | None = setting(None, "Stop cleanly when the run has spent this much wall time (a "
                                              "resumed run counts what its checkpoint had spent).", min=0, shown="none")
    checkpoint_every: int = setting(5000, "Steps between checkpoints.", min=1)
    validate_episodes: int = setting(MIN_VALIDATION_PLANTS, "Validation plants run at each checkpoint; the best "
                                     "by mean return is kept as best.pt (0: off). The protocol chooses on at least "
                                     "30 (docs/berryrl.md).", min=0)
    validation_workers: int = setting(1, "Worker processes that share each validation with this one, the "
                                      "plants dealt in turn (0: all in this process). The number of shares "
                                      "sets a validation's batches, so its numbers to the last bits.", min=0)
    keep_checkpoints: bool = setting(False, "Also keep every checkpoint as checkpoints/agent-STEP.pt.")
    device: str | None = setting(None, "torch device of the learner.", shown="cuda when present, else cpu")
    oracle_device: str | None = setting(None, "torch device of the detector oracle in the actors.",
                                        shown="--device's")
    resume: bool = setting(False, cli=False)

    def __post_init__(self):
        check_settings(self, RLError)
        if not self.demos and (self.demo_share or self.bc_weight or self.demo_planner != "nearest"):
            raise RLError("--demo-planner, --demo-share and --bc-weight need --demos N")
        if self.demo_miss_cost is not None and self.demo_planner != "path":
            raise RLError("--demo-miss-cost needs --demo-planner path")

    def ddpg(self) -> DDPGConfig:
        """The DDPG configuration: the preset's, with the overrides given (with --demos, the
        demonstrations' share and weight default to ``berryrl.demos``'s)."""
        over = {k: getattr(self, k) for k in DDPG_OVERRIDES}
        if self.demos:
            from .demos import DEMO_BC_WEIGHT, DEMO_SHARE

            over["demo_share"] = DEMO_SHARE if over["demo_share"] is None else over["demo_share"]
            over["bc_weight"] = DEMO_BC_WEIGHT if over["bc_weight"] is None else over["bc_weight"]
        return preset(self.preset, **over)

    def env(self, given: dict | None = None, base=None):
        """The ``berryrl.env.EnvConfig`` this run trains in: ``base`` (default: EnvConfig's defaults, the
        paper's) with the preset's observation (``PRESET_ENV``), then the options in ``given`` that were
        given (not None)."""
        from berrydata.options import resolve

        from .env import EnvConfig

        start = replace(base or EnvConfig(), **PRESET_ENV[self.preset])
        return resolve(EnvConfig, given or {}, base=start)
