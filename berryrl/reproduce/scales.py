"""The scales of ``berryrl reproduce``: each a set of config instances (the detector's
``berrydet.config.TrainConfig``, each agent's ``berryrl.config.TrainConfig`` and environment fields),
from which the stages' command lines are written (``berrydata.options.to_argv``); and the run
folder's layout (``agent_dir``, ``eval_dir``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from berrydata.options import to_argv
from berrydet.config import TrainConfig as DetectorConfig

from ..config import TrainConfig
from ..errors import RLError
from ..protocol import CHECKPOINT_FILES, CHECKPOINT_RULE, MIN_TEST_PLANTS, MIN_VALIDATION_PLANTS, PLANT_SETS

__all__ = ["AgentSpec", "Scale", "SCALES", "STAGES", "REPORT_FORMAT", "PAPER_FIGURES", "cost_seeds", "agent_dir",
           "eval_dir", "render_size"]

STAGES = ("dataset", "detector", "agents", "evaluations", "report")
# 2: the final-test plants, the checkpoint rule, the seeds pooled; 3: each agent evaluated right after its
# training, the stage markers of the dataset and the detector with their files' digests (a run across machines)
REPORT_FORMAT = "berryrl-reproduce-3"
DATASET, DETECTOR = "dataset", "detector"  # the run folder's dataset and detector folders


@dataclass(frozen=True)
class AgentSpec:
    """One agent of a scale: ``berryrl train`` of ``train`` (its preset and options) in an environment with
    ``env``'s fields (``berryrl.env.EnvConfig``, beyond the preset's) and reward oracle ``oracle``
    ("detector" or "truth"), once per seed; ``role`` says what the report does with it: "paper" (the
    paper's agent), "headline" (the default preset with the detector reward, over the seeds), "truth" (the
    same preset with the truth oracle, for the cost table)."""

    name: str
    role: str
    oracle: str
    train: TrainConfig
    env: dict = field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)
    label: str = ""

    def args(self) -> list[str]:
        """The ``berryrl train`` flags of this agent (besides its oracle, seed and folder)."""
        base = TrainConfig(out=self.train.out, preset=self.train.preset)
        env = self.train.env(self.env)
        return ["--preset", self.train.preset, *to_argv(self.train, base), *to_argv(env, self.train.env())]


@dataclass(frozen=True)
class Scale:
    name: str
    collect: dict  # berrydata collect's options (with the recipe "paper"), as {flag name: value}
    detector: DetectorConfig  # berrydet train of the dataset
    oracle_size: int | None  # the detector's input side inside the environment (None: its training size)
    agents: tuple[AgentSpec, ...]
    episodes: int  # evaluation plants, the same for every policy
    eval_args: tuple[str, ...] = ()  # more berryrl eval options (the smoke scale shortens its episodes)
    workers: int | None = None  # evaluation processes (None: the usable cores)
    budget: str = ""  # what it is sized for, in words
    notes: tuple[str, ...] = field(default_factory=tuple)
    plants: str = "test"  # the plant set every reported evaluation runs on (berryrl.protocol)
    checkpoint: str = CHECKPOINT_RULE  # the run's checkpoint every evaluation takes (the protocol's rule)
    measured: str = ""  # what a whole run of this scale took where it was measured, in words, with its record

    def __post_init__(self):
        if self.plants not in PLANT_SETS or self.plants == "validation":
            raise RLError(f"a scale reports on the test plants (or the development set evaluation), not {self.plants!r}: "
                          "choices are made on validation plants before, by the protocol's rules")
        if self.checkpoint not in CHECKPOINT_FILES:
            raise RLError(f"a scale's checkpoint is one of the protocol's rules ({', '.join(CHECKPOINT_FILES)}), "
                          f"chosen on validation plants, not {self.checkpoint!r}")
        if self.name != "smoke":  # the toy scale of the tests is exempt
            few = [a.name for a in self.agents if 0 < a.train.validate_episodes < MIN_VALIDATION_PLANTS]
            if self.episodes < MIN_TEST_PLANTS or few:
                raise RLError(f"scale {self.name}: the protocol wants at least {MIN_TEST_PLANTS} test plants and "
                              f"{MIN_VALIDATION_PLANTS} validation plants (episodes {self.episodes}"
                              + (f"; agents validating on fewer: {', '.join(few)}" if few else "") + ")")

    def trainings(self) -> int:
        return sum(len(a.seeds) for a in self.agents)

    def training_minutes(self) -> float | None:
        """The agents' wall-clock training budgets (``max_minutes``) summed over their seeds: a floor under
        the run's time on any machine; None when an agent trains by steps alone."""
        budgets = [a.train.max_minutes for a in self.agents]
        if any(b is None for b in budgets):
            return None
        return float(sum(b * len(a.seeds) for a, b in zip(self.agents, budgets)))

    def time_lines(self) -> list[str]:
        """What the run will take, as far as it is known before it starts: its training budgets and the
        measured time of a whole run."""
        minutes = self.training_minutes()
        lines = [f"scale {self.name}: {self.trainings()} agent trainings"
                 + (f", {minutes:g} min of training budgets (--max-minutes) before any evaluation" if minutes else
                    ", each for its steps (no time budget)")]
        return lines + ([f"measured: {self.measured}"] if self.measured else [])

    def checkpoint_file(self) -> str:
        return CHECKPOINT_FILES[self.checkpoint]

    def collect_args(self) -> list[str]:
        return [a for k, v in self.collect.items() for a in (f"--{k.replace('_', '-')}", str(v))]

    def detector_args(self) -> list[str]:
        """The ``berrydet train`` flags of the detector (besides its data and folder)."""
        c = self.detector
        return ["--config", c.config, *to_argv(c, DetectorConfig.named(c.config, data=c.data, out=c.out))]


def _detector(config: str, **fields) -> DetectorConfig:
    return DetectorConfig.named(config, data=DATASET, out=DETECTOR, **fields)


def _train(**fields) -> TrainConfig:
    return TrainConfig(out="", **fields)


_SMOKE_TRAIN = dict(steps=32, warmup=16, batch=8, checkpoint_every=32, validate_episodes=1, serial=True)
_SMOKE_ENV = {"max_steps": 8}


def _cpu_train(minutes: int) -> dict:
    """The cpu scale's training options for a ``minutes`` budget (the paper preset's 10k random warm-up
    steps would take about a third of a 25-minute budget: 2k, as the modern preset's), best.pt on the
    protocol's 30 validation plants."""
    return dict(steps=400_000, warmup=2000, validate_episodes=30, checkpoint_every=2500, max_minutes=minutes)


_FULL_TRAIN = dict(steps=1_000_000, validate_episodes=30, checkpoint_every=20_000)


def _agents(paper_obs: int, ours_obs: int, train: dict, paper_label: str, env: dict | None = None,
            truth_seeds: tuple[int, ...] = (0,), paper_preset: str = "paper",
            paper_seeds: tuple[int, ...] = (0,), seeds: tuple[int, ...] = (0, 1, 2)) -> tuple[AgentSpec, ...]:
    """A scale's three agents, each trained with ``train``: the paper's (``paper_preset``, over ``paper_seeds``),
    the default preset over ``seeds``, the same with the truth oracle (over ``truth_seeds``: the cost table
    has a row for each seed the two share)."""
    env = env or {}
    ours = _train(preset="berry", **train)
    return (
        AgentSpec("paper", "paper", "detector", _train(preset=paper_preset, **train),
                  {"image_size": paper_obs, **env}, paper_seeds, label=paper_label),
        AgentSpec("ours", "headline", "detector", ours, {"image_size": ours_obs, **env}, seeds,
                  label="our agent (preset berry: modern DDPG + the oracle's confidence)"),
        AgentSpec("ours-truth", "truth", "truth", ours, {"image_size": ours_obs, **env}, truth_seeds,
                  label="the same preset, trained with the truth oracle"),
    )


def cost_seeds(scale: Scale) -> tuple[int, ...]:
    """The seeds of the cost table: those both the headline agent and its truth-trained twin have."""
    roles = {s.role: s for s in scale.agents}
    return tuple(s for s in roles["headline"].seeds if s in roles["truth"].seeds)


FIVE = (0, 1, 2, 3, 4)  # the protocol's seeds of every agent row

SCALES: dict[str, Scale] = {
    "smoke": Scale(
        name="smoke",
        collect={"plants": 6, "views": 4, "image_size": 128},
        detector=_detector("yolov2", width=0.25, img=64, epochs=1, batch=8, workers=0),
        oracle_size=None,
        agents=_agents(24, 24, _SMOKE_TRAIN, "the paper's agent (image + pose)", env=_SMOKE_ENV, truth_seeds=(0, 1),
                       paper_seeds=(0, 1)),
        episodes=2, eval_args=("--max-steps", "6", "--trajectories", "1"), workers=1,
        budget="every stage and every row of the report in a few minutes on 2 cores (the numbers mean nothing)"),
    "cpu": Scale(
        name="cpu",
        collect={},
        # the oracle of the RL records: tiny YOLOv2 x0.5 with the paper's loss, 6 epochs, run at 320 px
        # (docs/experiments/2026-12-16-detector-oracle-sizes.md)
        detector=_detector("yolov2", width=0.5, epochs=6),
        oracle_size=320,
        # the paper's agent: the paper's observation and reward with the modern preset's DDPG (at 8 minutes it
        # scores 40.23 against the paper preset's 12.23) for 25 minutes (a 30-minute run of it had its best
        # checkpoint at 25 000 steps, about 24 minutes in: docs/experiments/2026-12-17-paper-agent-8min.md,
        # docs/experiments/2026-12-17-reproduce-cpu-paper-30min.md); the preset berry for 25 minutes too (on 50
        # validation plants 25 minutes beat 8, paired mean return +13.37, 95 % stratified-bootstrap interval over 5
        # seeds x 50 plants [5.31, 21.21]: docs/experiments/2026-12-24-berry-budget-25.md),
        # its truth-trained twin with it (the cost table compares the two at one training)
        agents=_agents(64, 64, _cpu_train(25), "the paper's agent (64 px image + pose, preset modern, 25 min)",
                       paper_preset="modern", seeds=FIVE, truth_seeds=FIVE, paper_seeds=FIVE),
        episodes=100,
        budget="2 CPU cores: the paper's dataset and detector, five seeds of each agent (25 min each), every "
               "evaluation on the 100 final-test plants",
        measured="about 7.5 h on 2 cores of an AMD EPYC without a GPU with the preset berry's two agents at 8 "
                 "min (budgets 205 min then): the dataset 4 min, the detector 43, the "
                 "agents with their evaluations 387, the baselines' evaluation 15 "
                 "(docs/experiments/2026-12-24-reproduce-cpu-five-seeds.md)"),
    "full": Scale(
        name="full",
        collect={},
        detector=_detector("yolov2", model="yolov2"),
        oracle_size=None,
        agents=_agents(800, 128, _FULL_TRAIN, "the paper's agent (800 px image + pose, 10 000 episodes)",
                       truth_seeds=(0, 1, 2), paper_seeds=(0, 1, 2)),
        episodes=100,
        budget="the paper's scale (10 000 training episodes, 800 px observations): a GPU machine, days"),
}

# The paper's figures (Sather & Zhang), each beside ours in the report.
PAPER_FIGURES = {
    "agent_return_over_random": 8.7,
    "hybrid_return_over_agent": 2.5,
    "agent_faster_than_best_baseline": 0.088,
    "fixation": {"high": 82, "low": 64, "none": 67, "long_episodes": 213},
}


def agent_dir(spec: AgentSpec, seed: int) -> str:
    return f"agents/{spec.name}-s{seed}"


def eval_dir(what: str, oracle: str) -> str:
    return f"eval/{what}-{oracle}"


def render_size(scale: Scale) -> int:
    """Every evaluation renders at the detector's input size in the environment, truth ones too, so the
    two oracles judge the same frames."""
    return scale.oracle_size or scale.detector.img

