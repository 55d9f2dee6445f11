"""The headless OpenGL context of the ``gl`` backend (``render_gl``): EGL's devices and their CUDA
devices, one moderngl context per process made on first use, and the probe that makes one in a child
process (``probe``: so that the caller, which forks rendering workers, holds none).

Only the standard library is imported at the top (moderngl where a context is made): the probe's child
imports this module alone, in a fraction of a second, instead of the renderer and its meshes.
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import os
import subprocess
import sys

from .errors import RendererError

__all__ = ["egl_devices", "gl_context", "holds_context", "context_info", "probe"]

EGL_CUDA_DEVICE_NV = 0x323A


def _egl_library():
    from ctypes.util import find_library

    name = find_library("EGL")
    if name is None:
        raise RendererError("no EGL library (libEGL.so) on this machine: install Mesa's libegl1 or a GPU driver, "
                            "or use --renderer tiny")
    try:
        return ctypes.CDLL(name)
    except OSError as e:
        raise RendererError(f"cannot load the EGL library {name}: {e}") from None


def egl_devices() -> list[dict]:
    """The EGL devices of this machine, in EGL's order: [{"index", "cuda_device" (int or None)}].

    ``cuda_device`` is the device's ``EGL_CUDA_DEVICE_NV`` attribute (NVIDIA drivers only; None on
    Mesa). An empty list where EGL has no device enumeration (``EGL_EXT_device_enumeration``).
    """
    egl = _egl_library()
    get = egl.eglGetProcAddress
    get.restype = ctypes.c_void_p
    get.argtypes = [ctypes.c_char_p]
    q_devices, q_attrib = get(b"eglQueryDevicesEXT"), get(b"eglQueryDeviceAttribEXT")
    if not q_devices:
        return []
    query_devices = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                                     ctypes.POINTER(ctypes.c_int))(q_devices)
    n = ctypes.c_int(0)
    if not query_devices(0, None, ctypes.byref(n)) or n.value <= 0:
        return []
    devices = (ctypes.c_void_p * n.value)()
    query_devices(n.value, devices, ctypes.byref(n))
    query_attrib = None
    if q_attrib:
        query_attrib = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_void_p, ctypes.c_int,
                                        ctypes.POINTER(ctypes.c_ssize_t))(q_attrib)
    out = []
    for i in range(n.value):
        cuda = None
        if query_attrib is not None:
            v = ctypes.c_ssize_t(-1)
            if query_attrib(devices[i], EGL_CUDA_DEVICE_NV, ctypes.byref(v)):
                cuda = int(v.value)
        out.append({"index": i, "cuda_device": cuda})
    return out


def _egl_index(gl_device: int) -> int | None:
    """The EGL device index that renders on CUDA device ``gl_device`` (-1: EGL's default device)."""
    if gl_device < 0:
        return None
    devices = egl_devices()
    for d in devices:
        if d["cuda_device"] == gl_device:
            return d["index"]
    cuda = sorted(d["cuda_device"] for d in devices if d["cuda_device"] is not None)
    raise RendererError(f"no EGL device renders on CUDA device {gl_device} "
                        f"(EGL devices with CUDA: {cuda if cuda else 'none'}); use --gl-device -1 for EGL's default")


_CONTEXTS: dict[tuple[int, int], object] = {}  # (process id, gl_device) -> moderngl.Context


def _load_triton_first() -> None:
    """Load triton, where it is installed, before the first context loads Mesa's libLLVM (llvmpipe).

    triton (torch's kernel compiler, installed with CUDA builds of torch) bundles its own LLVM; loaded
    after Mesa's, it crashes the process (measured: ``import triton`` after a context: SIGSEGV; before
    it: both work). torch imports it lazily (e.g. on the first optimiser), so a process that renders
    first and trains second would crash. berrydata does not use triton; it only orders the two loads."""
    if "triton" in sys.modules or importlib.util.find_spec("triton") is None:
        return
    try:
        importlib.import_module("triton")
    except Exception:  # noqa: BLE001 - a broken triton is torch's concern, not the renderer's
        pass


def gl_context(gl_device: int = -1):
    """This process's moderngl context on ``gl_device`` (made on first use). Raises ``RendererError``."""
    key = (os.getpid(), int(gl_device))
    ctx = _CONTEXTS.get(key)
    if ctx is not None:
        return ctx
    try:
        import moderngl
    except ImportError:
        raise RendererError("the gl renderer needs moderngl (pip install moderngl); or use --renderer tiny") from None
    try:
        if sys.platform.startswith("linux"):
            _load_triton_first()
            index = _egl_index(int(gl_device))
            kwargs = {} if index is None else {"device_index": index}
            ctx = moderngl.create_context(standalone=True, backend="egl", require=330, **kwargs)
        else:  # macOS, Windows: the platform's own standalone context
            ctx = moderngl.create_context(standalone=True, require=330)
    except RendererError:
        raise
    except Exception as e:  # glcontext raises bare Exceptions naming the EGL call that failed
        msg = " ".join(str(e).split()) or type(e).__name__
        raise RendererError(f"cannot create a headless OpenGL 3.3 context: {msg}; use --renderer tiny") from None
    _CONTEXTS[key] = ctx
    return ctx


def holds_context() -> bool:
    """Whether this process has made a GL context (a forked child would inherit it broken)."""
    pid = os.getpid()
    return any(k[0] == pid for k in _CONTEXTS)


def context_info(ctx) -> dict:
    info = ctx.info
    return {"backend": "gl", "vendor": info["GL_VENDOR"], "renderer": info["GL_RENDERER"], "version": info["GL_VERSION"]}


def probe(gl_device: int = -1, timeout: float = 60.0) -> dict:
    """Make a context in a child process and return its ``context_info``; raises ``RendererError``.

    A child, so that the caller holds no GL context (a process that forks rendering workers must not).
    """
    code = ("import json,sys\nfrom berrydata.errors import RendererError\nfrom berrydata import gl_context as g\n"
            "try:\n    print(json.dumps(g.context_info(g.gl_context(int(sys.argv[1])))))\n"
            "except RendererError as e:\n    print(json.dumps({'error': str(e)}))\n")
    try:
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # berrydata importable in the child
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")]))}
        p = subprocess.run([sys.executable, "-c", code, str(int(gl_device))], capture_output=True, text=True,
                           timeout=timeout, env=env)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise RendererError(f"cannot probe for an OpenGL context: {e}") from None
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
        raise RendererError(f"cannot create a headless OpenGL context: {tail}")
    out = json.loads(lines[-1])
    if "error" in out:
        raise RendererError(out["error"])
    return out
