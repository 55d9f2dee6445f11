"""The evaluation protocol: which plants a figure may be measured on, and which choices are made where.

Every plant is ``berrydata.plant.generate_plant`` of ``plant_rng(plant_seed, plant_id)``; the id ranges
below are disjoint, so a plant belongs to exactly one set:

============  ===========================  =============================================================
set           plant ids                    what it is for
============  ===========================  =============================================================
train         random in [0, 2^30)          training episodes and demonstrations
evaluation    2^30 + k                     the paper's evaluation plants: every figure on record before
                                           this protocol was measured (and several choices made) on
                                           them, so they are a development set now, not a test set
test          2^30 + 2^28 + k              the final-test plants: no run before the protocol used them;
                                           each reported figure scores them once, after every choice
validation    2^30 + 2^29 + k              every choice: ``berryrl train`` keeps ``best.pt`` by the mean
                                           return on the first ``--validate-episodes`` of them, and
                                           checkpoints, presets, oracles and ablations are compared on
                                           them (``berryrl eval --plants validation``, at least
                                           ``MIN_VALIDATION_PLANTS``)
============  ===========================  =============================================================

k = 0, 1, ... in order, from ``first`` (``berryrl eval --first-plant``). A set holds at most
``capacity`` plants; a range that would run past it (into the next set's ids) is refused.

The checkpoint rule (``CHECKPOINT_RULE``): which of a run's checkpoints a figure evaluates, fixed
before any final-test evaluation. ``best`` is ``best.pt``, the best on the first
``--validate-episodes`` validation plants; ``last`` is ``agent.pt``, the end of the run. It is measured
on validation plants that the best checkpoint was not chosen on (``--first-plant`` past them);
docs/berryrl.md#the-evaluation-protocol names the measurement.

Nothing is chosen on the final-test plants: ``best.pt`` is chosen on validation plants only
(``ddpg.validate``), and ``check_final_test`` refuses a final-test evaluation of any checkpoint but
the rule's (``berryrl eval --plants test --agent RUN/best.pt`` is a choice of checkpoint); ``berryrl
reproduce`` evaluates the rule's checkpoint and its scales report on the test plants.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import RLError

__all__ = ["PlantSet", "PLANT_SETS", "TRAIN_PLANT_END", "EVAL_PLANT_BASE", "TEST_PLANT_BASE", "VALID_PLANT_BASE",
           "MIN_VALIDATION_PLANTS", "MIN_TEST_PLANTS", "CHECKPOINT_RULE", "CHECKPOINT_FILES", "plant_range",
           "plant_set_of", "check_final_test", "checkpoint_of", "checkpoint_kind", "run_dir_of"]

TRAIN_PLANT_END = 1 << 30  # training plants are drawn in [0, TRAIN_PLANT_END)
EVAL_PLANT_BASE = TRAIN_PLANT_END  # the paper's evaluation plants ("previously unseen"): a development set
TEST_PLANT_BASE = EVAL_PLANT_BASE + (1 << 28)  # the final-test plants
VALID_PLANT_BASE = EVAL_PLANT_BASE + (1 << 29)  # validation plants (every choice)

MIN_VALIDATION_PLANTS = 30  # a choice between runs is made on at least this many validation plants
MIN_TEST_PLANTS = 100  # a final-test figure is measured on at least this many test plants

CHECKPOINT_FILES = {"best": "best.pt", "last": "agent.pt"}
# measured on 50 validation plants best.pt was not chosen on, 3 seeds of the preset berry: best 67.93, last
# 63.50 (docs/experiments/2026-12-18-rl-protocol.md)
CHECKPOINT_RULE = "best"


@dataclass(frozen=True)
class PlantSet:
    name: str
    base: int  # the id of plant k = 0
    capacity: int  # plants in the set
    purpose: str

    def ids(self, count: int, first: int = 0) -> range:
        """Plant ids ``base + first`` .. ``base + first + count - 1``; RLError when they leave the set."""
        if first < 0:
            raise RLError(f"the first plant must be >= 0, got {first}")
        if count < 1:
            raise RLError(f"a plant range needs at least 1 plant, got {count}")
        if first + count > self.capacity:
            nxt = next((s.name for s in sorted(PLANT_SETS.values(), key=lambda s: s.base)
                        if s.base >= self.base + self.capacity), None)
            raise RLError(f"{self.name} plants {first}..{first + count - 1} run past the set's {self.capacity} plants"
                          + (f" into the {nxt} plants" if nxt else ""))
        return range(self.base + first, self.base + first + count)


PLANT_SETS: dict[str, PlantSet] = {
    "evaluation": PlantSet("evaluation", EVAL_PLANT_BASE, TEST_PLANT_BASE - EVAL_PLANT_BASE,
                           "the paper's evaluation plants (every figure before the protocol): a development set"),
    "validation": PlantSet("validation", VALID_PLANT_BASE, (1 << 31) - VALID_PLANT_BASE,
                           "every choice: checkpoints, presets, oracles, ablations"),
    "test": PlantSet("test", TEST_PLANT_BASE, VALID_PLANT_BASE - TEST_PLANT_BASE,
                     "the final-test plants: scored once per reported figure, after every choice"),
}


def plant_range(plants: str, count: int, first: int = 0) -> range:
    """The ids of ``count`` plants of set ``plants`` from plant ``first`` (``PlantSet.ids``)."""
    if plants not in PLANT_SETS:
        raise RLError(f"plants must be one of {', '.join(PLANT_SETS)}, got {plants!r}")
    return PLANT_SETS[plants].ids(count, first)


def plant_set_of(plant_id: int) -> str:
    """The set a plant id belongs to: "train", "evaluation", "test" or "validation"."""
    if 0 <= plant_id < TRAIN_PLANT_END:
        return "train"
    for s in PLANT_SETS.values():
        if s.base <= plant_id < s.base + s.capacity:
            return s.name
    raise RLError(f"plant id {plant_id} is in no plant set")


def run_dir_of(path):
    """The run folder of an agent checkpoint file (``RUN/best.pt``, ``RUN/checkpoints/agent-N.pt``), a Path."""
    from pathlib import Path

    p = Path(path)
    return p.parent.parent if p.parent.name == "checkpoints" else p.parent


def checkpoint_kind(path) -> str:
    """Which checkpoint of its run an agent file is: "best" (best.pt), "last" (agent.pt) or its file name."""
    from pathlib import Path

    p = Path(path)
    inside = p.parent.name != "checkpoints"
    return {v: k for k, v in CHECKPOINT_FILES.items()}.get(p.name, p.name) if inside else p.name


def check_final_test(plants: str, agent_path) -> None:
    """Refuse a final-test evaluation of an agent checkpoint other than the rule's: which checkpoint
    to report is a choice, made on validation plants, and the rule fixes it."""
    if plants != "test" or not agent_path:
        return
    kind = checkpoint_kind(agent_path)
    if kind != CHECKPOINT_RULE:
        want = CHECKPOINT_FILES[CHECKPOINT_RULE]
        raise RLError(f"the test plants evaluate a run's {want} (the protocol's checkpoint rule {CHECKPOINT_RULE!r}), "
                      f"not {agent_path}: choosing another checkpoint is done on --plants validation")


def checkpoint_of(run_dir, rule: str = CHECKPOINT_RULE):
    """The checkpoint of run folder ``run_dir`` that ``rule`` ("best" or "last") names, as a Path."""
    from pathlib import Path

    if rule not in CHECKPOINT_FILES:
        raise RLError(f"checkpoint rule must be one of {', '.join(CHECKPOINT_FILES)}, got {rule!r}")
    path = Path(run_dir) / CHECKPOINT_FILES[rule]
    if not path.is_file():
        raise RLError(f"{run_dir} has no {CHECKPOINT_FILES[rule]} (the checkpoint rule {rule!r} names it)")
    return path
