"""The vector instructions (SIMD level) a stage's numbers were computed with, and the environment that
makes another machine's numpy, OpenCV and torch compute with the same ones.

numpy, OpenCV and torch pick their kernels by the CPU: on a CPU with AVX-512, their AVX-512 code paths
round some results differently from the AVX2 ones of a CPU without it, and where the CPU computes bf16
natively, ``--precision auto`` trains a detector in bf16 rather than fp32. A dataset or a detector made
on one is then not the same bytes as on the other (measured: the paper recipe's COCO files differ in the
signs of zeros, a few field and tabletop images by a few pixel levels, and a detector's training in its
floats; docs/berryrl.md, "a run across machines"). The libraries can be held to a lower level by
environment variables read when they load: numpy's ``NPY_DISABLE_CPU_FEATURES`` (its dispatch targets),
OpenCV's ``OPENCV_CPU_DISABLE``, torch's ``ATEN_CPU_CAPABILITY``, with oneDNN's ``ONEDNN_MAX_CPU_ISA``
(also what keeps bf16 off) and MKL's ``MKL_CBWR``/``MKL_ENABLE_INSTRUCTIONS`` beside it. So a stage made
at a level this machine has, or a level below it, is made again here at that level: ``env_for(level)``,
for the stage's subprocesses only (nothing in this process changes). Holding is measured to give a
dataset's bytes across CPU types; a detector's training differs across them even held
(docs/experiments/2026-12-25-simd-levels.md).
"""

from __future__ import annotations

__all__ = ["level", "env_for", "describe", "DROP"]

# torch's capability -> the oneDNN and MKL settings of the same instructions (absent: leave them as they are)
_TORCH_LEVELS = ("DEFAULT", "AVX2", "AVX512")
_ONEDNN = {"DEFAULT": "SSE41", "AVX2": "AVX2"}
_MKL = {"DEFAULT": "SSE4_2", "AVX2": "AVX2"}
_NO_BF16 = "AVX512_CORE_VNNI"  # oneDNN's AVX-512 without bf16: native_bf16() is False under it
# a held subprocess's environment drops these (NPY_ENABLE_CPU_FEATURES beside NPY_DISABLE_CPU_FEATURES
# stops numpy from loading; the hold names every target it leaves off)
DROP = ("NPY_ENABLE_CPU_FEATURES",)


def _numpy_build() -> tuple[list[str], list[str], dict]:
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy 1.x
        from numpy.core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    return list(__cpu_baseline__), list(__cpu_dispatch__), __cpu_features__


def _opencv_targets() -> list[str]:
    """OpenCV's dispatched features in use: those its build dispatches (``*``) that this CPU runs and
    ``OPENCV_CPU_DISABLE`` leaves on (``?``: not available)."""
    import cv2

    return [t[1:] for t in cv2.getCPUFeaturesLine().split() if t.startswith("*") and not t.endswith("?")]


def level() -> dict:
    """This process's level: numpy's dispatch targets in use (those its build has that this CPU runs and
    ``NPY_DISABLE_CPU_FEATURES`` leaves on) with its build's baseline and dispatch lists, OpenCV's
    dispatched features in use, torch's CPU capability (``ATEN_CPU_CAPABILITY`` taken into account) and
    whether it computes bf16 natively (``berrydet.device.native_bf16``: what ``--precision auto`` trains
    in). A JSON-able dict, as a stage marker records it."""
    import cv2
    import numpy
    import torch

    from berrydet.device import native_bf16

    baseline, dispatch, features = _numpy_build()
    return {"numpy": numpy.__version__, "numpy_baseline": baseline, "numpy_dispatch": dispatch,
            "numpy_targets": [t for t in dispatch if features.get(t)],
            "opencv": cv2.__version__, "opencv_targets": _opencv_targets(),
            "torch": torch.__version__, "torch_cpu": str(torch.backends.cpu.get_cpu_capability()).upper(),
            "bf16": native_bf16()}


def describe(lv: dict | None) -> str:
    """A level in a few words, for logs and errors."""
    if not lv:
        return "not recorded"
    words = f"numpy {'+'.join(lv.get('numpy_targets') or []) or 'baseline'}"
    if "opencv_targets" in lv:  # OpenCV's are in ascending order: the highest says which
        words += f", OpenCV {(lv['opencv_targets'] or ['baseline'])[-1]}"
    words += f", torch {lv.get('torch_cpu')}"
    return words + (", bf16" if lv.get("bf16") else "")


_FIELDS = {"numpy": str, "numpy_targets": list, "torch": str, "torch_cpu": str}  # every recorded level has these
_OPTIONAL = {"numpy_baseline": list, "numpy_dispatch": list, "opencv": str, "opencv_targets": list, "bf16": bool}


def _check(want) -> None:
    """A ``ValueError`` naming what is wrong when ``want`` is not a level as ``level()`` writes it."""
    if not isinstance(want, dict):
        raise ValueError(f"a level is a JSON object, got {type(want).__name__}")
    for k, kind in {**_FIELDS, **_OPTIONAL}.items():
        if (k in want or k in _FIELDS) and not isinstance(want.get(k), kind):
            raise ValueError(f"its {k!r} is {want.get(k)!r}, not a {kind.__name__}")
    for k in ("numpy_targets", "opencv_targets"):
        if not all(isinstance(t, str) for t in want.get(k, [])):
            raise ValueError(f"its {k!r} holds a non-string")


def env_for(want: dict | None, here: dict | None = None) -> tuple[dict[str, str], str | None]:
    """The environment variables that make a subprocess of this machine compute at level ``want``
    (a stage marker's ``simd``): ``({}, None)`` when it already does or nothing is recorded, ``(env, None)``
    to hold it lower (``DROP``: variables to leave out of that subprocess's environment), ``({}, why)`` when
    this machine cannot (a level above its own, or other library versions or builds, whose kernels are not
    the same either way). A recorded level without some field (an older marker) holds what it records.
    ``want`` not a level: ``ValueError``."""
    if not want:
        return {}, None
    _check(want)
    here = here or level()
    if (want["numpy"], want["torch"]) != (here["numpy"], here["torch"]):
        return {}, (f"numpy {want['numpy']} and torch {want['torch']} made it, here numpy {here['numpy']} "
                    f"and torch {here['torch']}")
    if "numpy_baseline" in want and want["numpy_baseline"] != here["numpy_baseline"]:
        return {}, (f"a numpy build with the baseline {'+'.join(want['numpy_baseline'])} made it, here "
                    f"{'+'.join(here['numpy_baseline'])}")
    if "opencv" in want and want["opencv"] != here["opencv"]:
        return {}, f"OpenCV {want['opencv']} made it, here OpenCV {here['opencv']}"
    env: dict[str, str] = {}
    targets = want["numpy_targets"]
    missing = [t for t in targets if t not in here["numpy_targets"]]
    if missing:
        whose = "this numpy build" if any(t not in here["numpy_dispatch"] for t in missing) else "this CPU"
        return {}, f"it was made with numpy's {'+'.join(missing)}, which {whose} lacks"
    if any(t not in targets for t in here["numpy_targets"]):  # every other target of the build off
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(t for t in here["numpy_dispatch"] if t not in targets)
    if "opencv_targets" in want:
        missing = [t for t in want["opencv_targets"] if t not in here["opencv_targets"]]
        if missing:
            return {}, f"it was made with OpenCV's {'+'.join(missing)}, which this CPU lacks"
        extra = [t for t in here["opencv_targets"] if t not in want["opencv_targets"]]
        if extra:
            env["OPENCV_CPU_DISABLE"] = ",".join(extra)
    t_want, t_here = want["torch_cpu"].upper(), here["torch_cpu"]
    if t_want != t_here:
        if t_want not in _TORCH_LEVELS or t_here not in _TORCH_LEVELS or \
                _TORCH_LEVELS.index(t_want) > _TORCH_LEVELS.index(t_here):
            return {}, f"it was made with torch's {t_want} kernels, and this CPU runs {t_here}"
        env["ATEN_CPU_CAPABILITY"] = t_want.lower()
        if t_want in _ONEDNN:
            env["ONEDNN_MAX_CPU_ISA"] = _ONEDNN[t_want]
            env["MKL_CBWR"] = env["MKL_ENABLE_INSTRUCTIONS"] = _MKL[t_want]
    if "bf16" in want and want["bf16"] != here["bf16"]:
        if want["bf16"]:
            return {}, "it was made with native bf16 (--precision auto trained in bf16), which this CPU lacks"
        if "ONEDNN_MAX_CPU_ISA" not in env:  # torch at AVX-512 on both: oneDNN below its bf16 instructions
            env["ONEDNN_MAX_CPU_ISA"] = _NO_BF16
    return env, None
