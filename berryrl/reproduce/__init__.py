"""``berryrl reproduce``: the paper's loop end to end, in resumable stages, and its report.

Stages, each a list of the real commands (``python -m berrydata|berrydet|berryrl ...``, run as
subprocesses, their output in ``OUT/logs/``), each finished stage marked in ``OUT/stages/NAME.json``
with the settings it ran with:

1. ``dataset``: ``berrydata collect`` of the paper's recipe (Algorithm 1; the embedded recipe "paper").
2. ``detector``: ``berrydet train`` on it, ``berrydet eval`` on its test split (the PR curves).
3. ``agents``: ``berryrl train`` of every agent of the scale (the paper's agent: image and pose only,
   rewarded by the detector; the default preset ``berry``, rewarded by the detector, over several
   seeds; the same preset rewarded by the truth oracle, for the cost of the detector's errors), seed by
   seed across them, each training followed by its ``berryrl eval`` on the evaluation plants: as the
   agent and its hybrid with the detector as the oracle, and for the default preset's two agents with
   the truth oracle too (the cost table, for every seed the two share: ``cost_seeds``).
4. ``evaluations``: ``berryrl eval`` of the baselines on the same plants with the detector as the oracle.
5. ``report``: ``OUT/REPORT.md``, its figures in ``OUT/figures/``, and ``OUT/report.json``.

Rerunning skips the stages marked finished (and writes the report afresh). In a stage that was killed,
the commands that had finished (``OUT/stages/NAME.partial.json``) are skipped and the one that was
killed continues from what it wrote: collection resumes, training runs ``--resume`` from its last
checkpoint, an evaluation runs again. A folder made at another scale or with other settings is
refused, in one line.

A run moves to another machine with its small files (everything but ``*.pt``, ``dataset/images/`` and
``dataset/annotations/``): the markers of the dataset and detector stages record their files' SHA-256 (``products``), and a later
command that needs files that are not here has them made again in ``OUT/remake/STAGE``, where they
must come out byte for byte the same (the same machine type; for the dataset also one whose CPU is
held to the vector instructions the stage's marker records, ``simd``; a detector's training differs
across CPU types even held), else the run stops in one line; an agent
whose checkpoint is gone before its evaluations ran is trained again (its earlier folder kept in
``agents/lost/``).

Modules: ``scales`` (the scales as config instances, and the run folder's layout), ``plan`` (every
command of every stage), ``stages`` (the runner), ``simd`` (the SIMD level a stage ran at, and how another
CPU is held to it), ``report`` (REPORT.md).

Scales (``SCALES``): ``smoke`` (minutes: every stage and every row of the report, at toy sizes),
``cpu`` (the paper's dataset and detector, five seeds each of the paper's agent, the
default preset and its truth-trained twin, 25 minutes each, every evaluation on 100 final-test plants, on two
cores) and ``full`` (the paper's scale: 10 000
episodes of training, 800 px observations; a GPU).
"""

from .report import write_report
from .scales import PAPER_FIGURES, REPORT_FORMAT, SCALES, STAGES, AgentSpec, Scale, cost_seeds
from .plan import command_line, plan
from .stages import reproduce

__all__ = ["AgentSpec", "Scale", "SCALES", "STAGES", "reproduce", "plan", "cost_seeds", "REPORT_FORMAT", "command_line",
           "write_report", "PAPER_FIGURES"]
