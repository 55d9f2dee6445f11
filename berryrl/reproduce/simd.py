"""The vector instructions (SIMD level) a stage's numbers were computed with, and the environment that
makes another machine's numpy and torch compute with the same ones.

numpy and torch pick their kernels by the CPU: on a CPU with AVX-512, numpy's and torch's AVX-512 code
paths round some results differently from the AVX2 ones of a CPU without it. A dataset or a detector
made on one is then not the same bytes as on the other (measured: the paper recipe's COCO files differ
in the signs of zeros, a few field and tabletop images by a few pixel levels, and a detector's training
in its floats; docs/berryrl.md, "a run across machines"). Both libraries can be held to a lower level
by environment variables read when they load: numpy's ``NPY_DISABLE_CPU_FEATURES`` (its dispatch
targets) and torch's ``ATEN_CPU_CAPABILITY``, with oneDNN's ``ONEDNN_MAX_CPU_ISA`` and MKL's
``MKL_CBWR``/``MKL_ENABLE_INSTRUCTIONS`` beside it. So a stage made at a level this machine has, or a
level below it, is made again here at that level: ``env_for(level)``, for the stage's subprocesses only
(nothing in this process changes).
"""

from __future__ import annotations

__all__ = ["level", "env_for", "describe"]

# torch's capability -> the oneDNN and MKL settings of the same instructions (absent: leave them as they are)
_TORCH_LEVELS = ("DEFAULT", "AVX2", "AVX512")
_ONEDNN = {"DEFAULT": "SSE41", "AVX2": "AVX2"}
_MKL = {"DEFAULT": "SSE4_2", "AVX2": "AVX2"}


def _numpy_targets() -> list[str]:
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy 1.x
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    return [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]


def level() -> dict:
    """This process's level: numpy's dispatch targets in use (those its build has that this CPU runs and
    ``NPY_DISABLE_CPU_FEATURES`` leaves on) and torch's CPU capability (``ATEN_CPU_CAPABILITY`` taken into
    account). A JSON-able dict, as a stage marker records it."""
    import numpy
    import torch

    return {"numpy": numpy.__version__, "numpy_targets": _numpy_targets(), "torch": torch.__version__,
            "torch_cpu": str(torch.backends.cpu.get_cpu_capability()).upper()}


def describe(lv: dict | None) -> str:
    """A level in a few words, for logs and errors."""
    if not lv:
        return "not recorded"
    return f"numpy {'+'.join(lv.get('numpy_targets') or []) or 'baseline'}, torch {lv.get('torch_cpu')}"


def env_for(want: dict | None, here: dict | None = None) -> tuple[dict[str, str], str | None]:
    """The environment variables that make a subprocess of this machine compute at level ``want``
    (a stage marker's ``simd``): ``({}, None)`` when it already does or nothing is recorded, ``(env, None)``
    to hold it lower, ``({}, why)`` when this machine cannot (a level above its own, or other library
    versions, whose kernels are not the same either way)."""
    if not want:
        return {}, None
    here = here or level()
    if (want.get("numpy"), want.get("torch")) != (here["numpy"], here["torch"]):
        return {}, (f"numpy {want.get('numpy')} and torch {want.get('torch')} made it, here numpy {here['numpy']} "
                    f"and torch {here['torch']}")
    env: dict[str, str] = {}
    targets = list(want.get("numpy_targets") or [])
    missing = [t for t in targets if t not in here["numpy_targets"]]
    if missing:
        return {}, f"it was made with numpy's {'+'.join(missing)}, which this CPU lacks"
    extra = [t for t in here["numpy_targets"] if t not in targets]
    if extra:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(extra)
    t_want, t_here = str(want.get("torch_cpu")).upper(), here["torch_cpu"]
    if t_want != t_here:
        if t_want not in _TORCH_LEVELS or t_here not in _TORCH_LEVELS or \
                _TORCH_LEVELS.index(t_want) > _TORCH_LEVELS.index(t_here):
            return {}, f"it was made with torch's {t_want} kernels, and this CPU runs {t_here}"
        env["ATEN_CPU_CAPABILITY"] = t_want.lower()
        if t_want in _ONEDNN:
            env["ONEDNN_MAX_CPU_ISA"] = _ONEDNN[t_want]
            env["MKL_CBWR"] = env["MKL_ENABLE_INSTRUCTIONS"] = _MKL[t_want]
    return env, None
