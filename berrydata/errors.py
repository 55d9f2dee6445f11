"""Errors a user can cause, and the one way the command lines report them.

``BerryError`` is the root of every user-facing error in berry (berrydet's ``DetError`` and berryrl's
``RLError`` derive from it). ``one_line_errors`` wraps a CLI command: a ``BerryError`` or an ``OSError``
(an unwritable folder, a full disk: the user's to fix, not a crash) becomes one line on stderr and exit
status 2; anything else is a bug and keeps its traceback. ``OneLineGroup`` is the three CLIs' click
group: click's own usage errors (an unknown option, a value out of range) are one line too.
"""

from __future__ import annotations

import functools
import sys

import click


class BerryError(Exception):
    """Base class: a problem with the user's input, reported as one line."""


class RecipeError(BerryError, ValueError):
    """A recipe (TOML or flags) names an unknown key or holds a bad value."""


def recipe_range(section: str, name: str, v, lo: float = float("-inf"), hi: float = float("inf")) -> tuple[float, float]:
    """A recipe's ``[low, high]`` range of numbers as a float pair, checked ``lo <= low <= high <= hi``
    (``RecipeError`` naming ``section.name`` otherwise)."""
    if not (isinstance(v, (tuple, list)) and len(v) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        raise RecipeError(f"{section}.{name} must be a pair [low, high] of numbers, got {v!r}")
    a, b = float(v[0]), float(v[1])
    if not (lo <= a <= b <= hi):
        raise RecipeError(f"{section}.{name} must satisfy {lo} <= low <= high <= {hi}, got {list(v)}")
    return a, b


class DatasetError(BerryError):
    """A dataset folder is missing, foreign, incomplete or malformed."""


class RendererError(BerryError):
    """A rendering backend cannot be used here (no OpenGL library, context or device)."""


def _last_line(msg: str) -> str:
    """An error re-raised from a worker process (torch's DataLoader: "Caught X in DataLoader worker
    process N. Original Traceback ...") carries the worker's traceback: keep its final message."""
    if "\nOriginal Traceback" not in msg:
        return msg
    last = [line for line in msg.splitlines() if line.strip()][-1]
    head, sep, rest = last.partition(": ")
    return rest if sep and " " not in head else last


def one_line_errors(fn):
    """Decorator for CLI commands: user errors are one line ``error: ...`` and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except BerryError as e:
            print(f"error: {_last_line(str(e))}", file=sys.stderr)
            sys.exit(2)
        except OSError as e:
            where = f": {e.filename}" if e.filename else ""
            print(f"error: {e.strerror or e}{where}", file=sys.stderr)
            sys.exit(2)

    return wrapper


class OneLineGroup(click.Group):
    """A click group whose usage errors are one line, ``error: ...``, with click's exit status 2."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.ClickException as e:
            print(f"error: {e.format_message()}", file=sys.stderr)
            sys.exit(e.exit_code)
        except click.Abort:
            print("Aborted!", file=sys.stderr)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)
