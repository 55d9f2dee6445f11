"""``berryrl reproduce``'s runner: the stages' commands as subprocesses, the stage markers, resume (the
package's docstring tells the stages and how a rerun continues)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

from berrydata.atomic import atomic_write_json

from ..errors import RLError
from .plan import command_line, plan
from .report import write_report
from .scales import REPORT_FORMAT, SCALES, STAGES, Scale

__all__ = ["reproduce"]


# ---------------------------------------------------------------------------------------------------
# the plan: every command of every stage
# ---------------------------------------------------------------------------------------------------
# ---------------------------------------------------------------------------------------------------
# running the stages
# ---------------------------------------------------------------------------------------------------
def _settings(scale: Scale) -> dict:
    """What a run folder was made with, as its reproduce.json holds it (JSON: tuples become lists)."""
    return json.loads(json.dumps({"format": REPORT_FORMAT, "scale": asdict(scale)}))


def _comparable(settings) -> dict:
    """Settings as compared on a rerun: the scale's words (budget, notes) left out."""
    if not isinstance(settings, dict) or not isinstance(settings.get("scale"), dict):
        return {"unreadable": settings}
    return {**settings, "scale": {k: v for k, v in settings["scale"].items() if k not in ("budget", "notes")}}


def _run(cmd: list[str], out: Path, log, env: dict) -> None:
    argv = [sys.executable, "-m", cmd[0], *cmd[1:]]
    log.write(f"$ {command_line(cmd)}\n")
    log.flush()
    t0 = time.monotonic()
    p = subprocess.run(argv, cwd=out, stdout=log, stderr=subprocess.STDOUT, env=env)
    log.write(f"# exit {p.returncode} after {time.monotonic() - t0:.1f} s\n")
    log.flush()
    if p.returncode != 0:
        raise RLError(f"`{command_line(cmd)}` failed (exit {p.returncode}); its output: "
                      f"{out / 'logs'}/{log.name.rsplit('/', 1)[-1]}")


CHECKPOINT_OF = {("berryrl", "train"): "agent.pt", ("berrydet", "train"): "last.pt"}  # what --resume reads


def _resumable(cmd: list[str], out: Path) -> list[str]:
    """A stage command continued from what a killed run of it wrote: a training with a checkpoint
    resumes; one killed before its first checkpoint starts afresh."""
    ckpt = CHECKPOINT_OF.get((cmd[0], cmd[1]))
    if ckpt is None or "--out" not in cmd:
        return cmd
    where = out / cmd[cmd.index("--out") + 1]
    if (where / ckpt).exists():
        return cmd + ["--resume"]
    if where.exists():
        shutil.rmtree(where)  # nothing to continue from
    return cmd


def _finished_command(cmd: list[str], out: Path) -> bool:
    """Whether a stage command's output is already complete (a stage killed between two commands)."""
    args = cmd[1:]
    where = out / args[args.index("--out") + 1] if "--out" in args else None
    if where is None:
        return False
    if cmd[0] == "berrydata":
        try:
            return json.loads((where / "dataset.json").read_text()).get("complete") is True
        except (OSError, ValueError):
            return False
    if cmd[0] == "berryrl" and args[0] == "eval" or cmd[0] == "berrydet" and args[0] == "eval":
        name = "results.json" if cmd[0] == "berryrl" else "metrics.json"
        return (where / name).exists()  # written last
    return False


def reproduce(out, scale: str = "smoke", stages: list[str] | None = None, progress: Callable[[str], None] | None = None,
              threads: int | None = None) -> Path:
    """Run the stages of ``scale`` (``SCALES``) in ``out`` that are not finished yet (``stages``: only
    these), and return the path of REPORT.md. ``progress(line)`` hears each command as it starts."""
    if scale not in SCALES:
        raise RLError(f"unknown scale {scale!r} (known: {', '.join(SCALES)})")
    if stages is not None:
        bad = [s for s in stages if s not in STAGES]
        if bad:
            raise RLError(f"unknown stage {bad[0]!r} (stages: {', '.join(STAGES)})")
    sc = SCALES[scale]
    out = Path(out).resolve()
    settings = _settings(sc)
    marker = out / "reproduce.json"
    if marker.exists():
        try:
            have = json.loads(marker.read_text())
        except (OSError, ValueError) as e:
            raise RLError(f"{marker} is unreadable ({e}); choose another --out") from None
        if _comparable(have) != _comparable(settings):
            was = have.get("scale", {}).get("name", "?") if isinstance(have, dict) else "?"
            there, here = _comparable(have).get("scale", {}), _comparable(settings)["scale"]
            what = ", ".join(k for k in sorted(set(there) | set(here)) if there.get(k) != here.get(k)) or "format"
            raise RLError(f"{out} was made by `berryrl reproduce --scale {was}` with other settings (its {what} "
                          "differ from this version's); choose another --out (or rerun it with its own scale)")
    elif out.exists() and any(out.iterdir()):
        raise RLError(f"{out} is not empty and holds no reproduce run; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(marker, settings, indent=2)
    (out / "logs").mkdir(exist_ok=True)
    (out / "stages").mkdir(exist_ok=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    commands = plan(sc)
    for stage in STAGES:
        if stages is not None and stage not in stages:
            continue
        done = out / "stages" / f"{stage}.json"
        if done.exists() and stage != "report":  # the report is always written afresh from the files
            continue
        t0 = time.monotonic()
        if stage == "report":
            if progress:
                progress("report: REPORT.md")
            write_report(out, sc)
            ran = []
        else:
            ran = []
            partial = out / "stages" / f"{stage}.partial.json"  # the commands of a stage in progress that finished
            state = json.loads(partial.read_text()) if partial.exists() else {"done": [], "minutes": 0.0}
            finished, t0 = state["done"], t0 - 60.0 * state["minutes"]  # a resumed stage's minutes add up
            with open(out / "logs" / f"{stage}.log", "a") as log:
                for cmd in commands[stage]:
                    line = command_line(cmd)
                    if line in finished or _finished_command(cmd, out):
                        continue
                    cmd = _resumable(cmd, out)
                    if progress:
                        progress(f"{stage}: {command_line(cmd)}")
                    _run(cmd, out, log, env)
                    ran.append(command_line(cmd))
                    finished.append(line)
                    atomic_write_json(partial, {"stage": stage, "done": finished,
                                                "minutes": (time.monotonic() - t0) / 60.0}, indent=2)
        atomic_write_json(done, {"stage": stage, "commands": [command_line(c) for c in commands.get(stage, [])],
                                 "ran_now": ran, "minutes": (time.monotonic() - t0) / 60.0}, indent=2)
        (out / "stages" / f"{stage}.partial.json").unlink(missing_ok=True)
    return out / "REPORT.md"
