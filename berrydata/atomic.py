"""Atomic files: a reader sees the old file or the whole new one, never a part.

The one home for writing files in berry (COCO files, manifests, checkpoints, demonstrations, logs).
Each write goes to a unique temporary file in the target's folder (``mkstemp``), is flushed and
``fsync``-ed, then ``os.replace``-d over the target; on any error the temporary file is removed and the
old target, if any, is left as it was.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator

__all__ = ["atomic_open", "atomic_write_bytes", "atomic_write_text", "atomic_write_json", "TEMP_SUFFIX"]

TEMP_SUFFIX = ".tmp"  # temporary files are ``.<name>.<random>.tmp`` beside their target


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "wb", newline: str | None = None) -> Iterator[IO]:
    """``with atomic_open(path) as f: torch.save(obj, f)`` (or ``np.savez(f, ...)``, ``f.write(...)``).

    ``mode`` is ``"wb"`` or ``"w"`` (text, UTF-8). The target appears only when the block ends without
    an exception."""
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_open mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=TEMP_SUFFIX, dir=path.parent)
    try:
        kw = {} if mode == "wb" else {"encoding": "utf-8", "newline": newline}
        with os.fdopen(fd, mode, **kw) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_open(path, "wb") as f:
        f.write(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_open(path, "w") as f:
        f.write(text)


def atomic_write_json(path: str | os.PathLike, obj, indent: int | None = None) -> None:
    """JSON, compact unless ``indent`` is given (the COCO files' exact bytes depend on this)."""
    atomic_write_bytes(path, json.dumps(obj, indent=indent, separators=None if indent else (",", ":")).encode("utf-8"))
