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
from ..report import file_sha256
from .plan import command_line, plan
from .report import write_report
from .scales import DATASET, DETECTOR, REPORT_FORMAT, SCALES, STAGES, Scale
from .simd import DROP, describe, env_for, level

__all__ = ["reproduce"]


# ---------------------------------------------------------------------------------------------------
# running the stages
# ---------------------------------------------------------------------------------------------------
def _settings(scale: Scale) -> dict:
    """What a run folder was made with, as its reproduce.json holds it (JSON: tuples become lists)."""
    return json.loads(json.dumps({"format": REPORT_FORMAT, "scale": asdict(scale)}))


def _comparable(settings) -> dict:
    """Settings as compared on a rerun: the scale's words (budget, notes, measured) left out."""
    if not isinstance(settings, dict) or not isinstance(settings.get("scale"), dict):
        return {"unreadable": settings}
    words = ("budget", "notes", "measured")
    return {**settings, "scale": {k: v for k, v in settings["scale"].items() if k not in words}}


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


def _out_of(cmd: list[str]) -> str | None:
    """The folder a stage command writes (relative to the run's folder), or None."""
    return cmd[cmd.index("--out") + 1] if "--out" in cmd else None


def _resumable(cmd: list[str], out: Path) -> list[str]:
    """A stage command continued from what a killed run of it wrote: a training with a checkpoint
    resumes; one killed before its first checkpoint starts afresh."""
    ckpt, rel = CHECKPOINT_OF.get((cmd[0], cmd[1])), _out_of(cmd)
    if ckpt is None or rel is None:
        return cmd
    where = out / rel
    if (where / ckpt).exists():
        return cmd + ["--resume"]
    if where.exists():
        shutil.rmtree(where)  # nothing to continue from
    return cmd


def _finished_command(cmd: list[str], out: Path) -> bool:
    """Whether a stage command's output is already complete (a stage killed between two commands)."""
    args, rel = cmd[1:], _out_of(cmd)
    if rel is None:
        return False
    where = out / rel
    if cmd[0] == "berrydata":
        try:
            return json.loads((where / "dataset.json").read_text()).get("complete") is True
        except (OSError, ValueError):
            return False
    if cmd[0] == "berryrl" and args[0] == "eval" or cmd[0] == "berrydet" and args[0] == "eval":
        name = "results.json" if cmd[0] == "berryrl" else "metrics.json"
        return (where / name).exists()  # written last
    return False


# ---------------------------------------------------------------------------------------------------
# a run moved to another machine without its large files (docs/berryrl.md: a run across machines)
# ---------------------------------------------------------------------------------------------------
FOLDER_OF = {"dataset": DATASET, "detector": DETECTOR}  # the stages whose files later stages read, and where


def _held(want: dict | None, env: dict, log, what: str, source: Path) -> tuple[dict, dict, str | None]:
    """The environment that runs a byte-checked stage's commands (``FOLDER_OF``) at the SIMD level
    ``want`` it was made or begun at (``simd.env_for``; ``source``: the marker that records it), the
    level they then run at, and why not that one: where this machine cannot hold it, they run at its
    own, and the log says why. A marker whose level is not one is an RLError."""
    here = level()
    try:
        extra, why = env_for(want, here)
    except ValueError as e:
        raise RLError(f"{source}: its simd is not a SIMD level ({e}); restore it, or delete the marker to "
                      "make the stage afresh") from None
    if why:
        log.write(f"# {what}: made at {describe(want)}; run here at {describe(here)}: {why}\n")
        return env, here, why
    if extra:
        log.write(f"# {what}: made at {describe(want)}, held there here ("
                  + " ".join(f"{k}={v!r}" for k, v in extra.items()) + ")\n")
        if "NPY_DISABLE_CPU_FEATURES" in extra:  # it names every target of the build left off, the caller's too
            env = {k: v for k, v in env.items() if k not in DROP}
    return {**env, **extra}, (want if extra else here), None


def _products(stage: str, root: Path) -> dict[str, str]:
    """The files of a finished stage that later stages read, each with its SHA-256: the manifest and COCO
    files of the dataset (its images follow from them), the detector's best.pt (the reward oracle, whose
    digest every evaluation records)."""
    if stage == "dataset":
        files = [root / DATASET / "dataset.json", *sorted((root / DATASET / "annotations").glob("*.json"))]
    elif stage == "detector":
        files = [root / DETECTOR / "best.pt"]
    else:
        return {}
    return {f.relative_to(root).as_posix(): file_sha256(f) for f in files if f.is_file()}


def _whole(stage: str, out: Path) -> bool:
    """Whether a finished stage's files are all here (a folder carried without its large files is not)."""
    if stage == "detector":
        return (out / DETECTOR / "best.pt").is_file()
    try:
        manifest = json.loads((out / DATASET / "dataset.json").read_text())
        return manifest.get("complete") is True and all(
            sum(1 for _ in (out / DATASET / "images" / split).iterdir()) >= c["images"]
            for split, c in manifest["counts"].items() if c["images"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False


def _needs(cmd: list[str]) -> list[str]:
    """The stages whose files ``cmd`` reads."""
    need = ["dataset"] if cmd[0] == "berrydet" else []  # train and eval read the dataset
    return need + (["detector"] if f"{DETECTOR}/best.pt" in cmd else [])


def _remake(stage: str, out: Path, commands: dict, log, env: dict, progress) -> None:
    """Make a finished stage's missing files again: its commands that write its folder run in
    ``OUT/remake/STAGE`` (beside a link to each folder they read), what they make must be the stage's
    recorded files byte for byte, and then the files this folder lacks are moved in; the files it has are
    left as they are. Different bytes (another machine type, another version) are an RLError."""
    folder = FOLDER_OF[stage]
    mark = json.loads((out / "stages" / f"{stage}.json").read_text())
    want = mark.get("products") or {}
    stage_env, _, _ = _held(mark.get("simd"), env, log, f"{stage} (made again)", out / "stages" / f"{stage}.json")
    where = out / "remake" / stage
    if where.exists():
        shutil.rmtree(where)
    where.mkdir(parents=True)
    for cmd in commands[stage]:
        if _out_of(cmd) != folder:
            continue  # the detector's test evaluation: its metrics are in the folder already
        for dep in _needs(cmd):
            _ensure(dep, out, commands, log, env, progress)
            if not (where / FOLDER_OF[dep]).exists():
                (where / FOLDER_OF[dep]).symlink_to(out / FOLDER_OF[dep], target_is_directory=True)
        if progress:
            progress(f"{stage} (its files are not here: made again in remake/{stage}): {command_line(cmd)}")
        log.write(f"# {stage}: {folder}/ lacks its files; made again in remake/{stage}\n")
        _run(cmd, where, log, stage_env)
    got = _products(stage, where)
    bad = sorted(k for k in want if got.get(k) != want[k])
    if not want or bad:
        what = f"{bad[0]} (SHA-256 {got.get(bad[0], 'none')[:12]}, the run's {want[bad[0]][:12]})" if bad else \
            "nothing to compare (its stage marker records no files)"
        levels = f"made at {describe(mark.get('simd'))}, here {describe(level())}"
        raise RLError(f"{out / folder} lacks its files and making them again here gave other bytes: {what} "
                      f"({levels}); the rest of the run needs the run's own: put them back in {out / folder} "
                      f"(what was made is in {where})")
    for f in sorted((where / folder).rglob("*")):
        target = out / folder / f.relative_to(where / folder)
        if f.is_file() and not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(f, target)
    shutil.rmtree(where)
    if not any((out / "remake").iterdir()):
        (out / "remake").rmdir()


def _ensure(stage: str, out: Path, commands: dict, log, env: dict, progress) -> None:
    """A finished stage's files, made again if they are not here (``_remake``)."""
    if (out / "stages" / f"{stage}.json").exists() and not _whole(stage, out):
        _remake(stage, out, commands, log, env, progress)


def _retrain_lost(cmds: list[list[str]], finished: list[str], out: Path, log) -> None:
    """Agents trained but not yet wholly evaluated whose checkpoint is not here (a run moved between an
    agent's training and its evaluations) are trained again, and every evaluation of them made again:
    the earlier training's folder and its evaluations go to ``agents/lost/`` and ``eval/lost/`` (a
    training is not the same twice, and an agent's figures come from one training)."""
    for train in cmds:
        run = _out_of(train)
        if train[:2] != ["berryrl", "train"] or command_line(train) not in finished:
            continue
        evals = [c for c in cmds if "--agent" in c and str(Path(c[c.index("--agent") + 1]).parent) == run]
        todo = [c for c in evals if command_line(c) not in finished and not _finished_command(c, out)]
        if not todo or all((out / c[c.index("--agent") + 1]).exists() for c in todo):
            continue
        for folder, kind in [(run, "agents"), *((_out_of(c), "eval") for c in evals)]:
            if (out / folder).exists():
                lost = out / kind / "lost"
                lost.mkdir(parents=True, exist_ok=True)
                k = 1 + sum(1 for _ in lost.glob(f"{Path(folder).name}.*"))
                os.replace(out / folder, lost / f"{Path(folder).name}.{k}")
                log.write(f"# {folder}/ moved to {kind}/lost/{Path(folder).name}.{k}\n")
        log.write(f"# {run}/ has no checkpoint for its evaluations still to run: trained again, evaluated again\n")
        for c in [train, *evals]:
            if command_line(c) in finished:
                finished.remove(command_line(c))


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
    for line in sc.time_lines() if progress else ():  # what it costs, once the folder is known to be its own
        progress(f"# {line}")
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
        t0, simd = time.monotonic(), None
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
                if stage in FOLDER_OF:  # byte-checked: a resumed stage goes on at the level it began at
                    stage_env, simd, why = _held(state.get("simd"), env, log, stage, partial)
                    if why and "simd" in state:  # begun at a level this machine cannot go on at
                        raise RLError(f"{stage} was begun at {describe(state['simd'])} and this machine cannot "
                                      f"go on at it ({why}); go on on a machine that can, or delete "
                                      f"{out / FOLDER_OF[stage]} and {partial} to make it afresh here")
                    if "simd" not in state:  # recorded before its first command, which may be cut and resumed
                        atomic_write_json(partial, {"stage": stage, **state, "simd": simd}, indent=2)
                else:
                    stage_env, simd = env, level()
                _retrain_lost(commands[stage], finished, out, log)
                for cmd in commands[stage]:
                    line = command_line(cmd)
                    if line in finished or _finished_command(cmd, out):
                        continue
                    for dep in _needs(cmd):
                        _ensure(dep, out, commands, log, env, progress)
                    cmd = _resumable(cmd, out)
                    if progress:
                        progress(f"{stage}: {command_line(cmd)}")
                    _run(cmd, out, log, stage_env)
                    ran.append(command_line(cmd))
                    finished.append(line)
                    atomic_write_json(partial, {"stage": stage, "done": finished, "simd": simd,
                                                "minutes": (time.monotonic() - t0) / 60.0}, indent=2)
        atomic_write_json(done, {"stage": stage, "commands": [command_line(c) for c in commands.get(stage, [])],
                                 "ran_now": ran, "minutes": (time.monotonic() - t0) / 60.0,
                                 "products": _products(stage, out), **({"simd": simd} if simd else {})}, indent=2)
        (out / "stages" / f"{stage}.partial.json").unlink(missing_ok=True)
    return out / "REPORT.md"
