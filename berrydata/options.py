"""Command-line options generated from a frozen dataclass: one source of defaults, help text and ranges.

A field declares itself with ``setting`` (``dataclasses.field`` with the option's metadata)::

    @dataclass(frozen=True)
    class TrainConfig:
        epochs: int = setting(6, "Training epochs.", min=1)
        box_loss: str = setting("ciou", "Box loss.", choices=("mse", "ciou"))

        def __post_init__(self):
            check_settings(self, DetError)          # ranges and choices, one line naming the flag

and a click command takes its options from the class::

    @click.command()
    @options_from(TrainConfig, exclude=("data",))
    def train(**given): cfg = resolve(TrainConfig, given)

Generated options default to ``None`` ("not given"), so that a named configuration can supply the
value and a flag overrides single fields (``resolve``); their help shows the dataclass default (or
``shown``). Validation is the dataclass's own (``check_settings`` from the same metadata): click does
not check ranges a second time. Booleans become ``--name/--no-name`` flags.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import MISSING, fields, replace
from typing import Any, Callable

__all__ = ["setting", "check_settings", "options_from", "resolve", "default_of", "flag_name", "to_argv"]


def setting(default: Any = MISSING, help: str = "", *, min: float | None = None, max: float | None = None,
            min_open: bool = False, max_open: bool = False, choices: tuple | None = None, cli: bool = True,
            flag: str | None = None, shown: str | None = None, default_factory: Any = MISSING):
    """A dataclass field with the metadata of its command-line option (``cli=False``: no option)."""
    meta = {"help": help, "min": min, "max": max, "min_open": min_open, "max_open": max_open,
            "choices": tuple(choices) if choices is not None else None, "cli": cli, "flag": flag, "shown": shown}
    if default_factory is not MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def flag_name(f: dataclasses.Field) -> str:
    """The option's flag: ``--`` and the field's name with dashes (or the field's own ``flag``)."""
    return f.metadata.get("flag") or "--" + f.name.replace("_", "-")


def default_of(cls, name: str):
    """The default of dataclass ``cls``'s field ``name`` (a KeyError names a field without one)."""
    for f in fields(cls):
        if f.name == name:
            if f.default is not MISSING:
                return f.default
            if f.default_factory is not MISSING:
                return f.default_factory()
            raise KeyError(f"{cls.__name__}.{name} has no default")
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def _base_type(cls, f: dataclasses.Field):
    """(the field's type without ``| None``, whether None is allowed)."""
    hint = typing.get_type_hints(cls)[f.name]
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else str), True
    return hint, False


def _range_words(m) -> str:
    lo, hi = m.get("min"), m.get("max")
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f"{'>' if m['min_open'] else '>='} {lo:g}"
    if lo is None:
        return f"{'<' if m['max_open'] else '<='} {hi:g}"
    return f"{'(' if m['min_open'] else '['}{lo:g}, {hi:g}{')' if m['max_open'] else ']'}"


def check_settings(obj, error: type[Exception] = ValueError, prefix: str | None = None) -> None:
    """Raise ``error`` naming the first field of dataclass ``obj`` outside its range or choices: by its
    flag (``--image-size``), or with ``prefix`` as ``prefix + name`` (``env.image_size``)."""
    for f in fields(obj):
        m, v = f.metadata, getattr(obj, f.name)
        if not m or v is None:
            continue
        if prefix is not None:  # a library's name, and the flag that sets it where there is one
            name = prefix + f.name + (f" ({flag_name(f)})" if m.get("cli", True) else "")
        else:
            name = flag_name(f) if m.get("cli", True) else f.name
        if m.get("choices") is not None and v not in m["choices"]:
            raise error(f"{name} must be one of {', '.join(map(str, m['choices']))}, got {v!r}")
        lo, hi = m.get("min"), m.get("max")
        if lo is None and hi is None:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (isinstance(v, float) and not math.isfinite(v)):
            raise error(f"{name} must be a number in {_range_words(m)}, got {v!r}")
        if (lo is not None and (v <= lo if m["min_open"] else v < lo)) or \
                (hi is not None and (v >= hi if m["max_open"] else v > hi)):
            raise error(f"{name} must be {_range_words(m) if lo is None or hi is None else 'in ' + _range_words(m)}, "
                        f"got {v!r}")


def _cli_fields(cls, include, exclude):
    out = []
    for f in fields(cls):
        if not f.metadata.get("cli", False) or f.name in exclude or (include is not None and f.name not in include):
            continue
        out.append(f)
    return out


def options_from(cls, include: tuple[str, ...] | None = None, exclude: tuple[str, ...] = (),
                 shown: dict | None = None) -> Callable:
    """A decorator adding one click option per (included) field of ``cls`` that has ``setting`` metadata.
    Each defaults to None (not given). ``shown`` maps field names to the default the help should show
    (default: the field's ``shown`` metadata, else its dataclass default)."""
    import click

    opts = []
    for f in _cli_fields(cls, include, exclude):
        m = f.metadata
        typ, _ = _base_type(cls, f)
        try:
            dflt = default_of(cls, f.name)
        except KeyError:
            dflt = None
        show = (shown or {}).get(f.name, m.get("shown"))
        if show is None:
            show = "" if dflt is None else str(dflt)
        words = [m.get("help", "")]
        rng = _range_words(m)
        extra = "; ".join(x for x in (f"default: {show}" if show != "" else "", rng and f"range: {rng}") if x)
        if extra:
            words.append(f"[{extra}]")
        helptext = " ".join(w for w in words if w)
        name = flag_name(f)
        if typ is bool:
            opts.append(click.option(f"{name}/--no-{name[2:]}", f.name, default=None, help=helptext))
            continue
        convert = None
        if m.get("choices") is not None:
            ctype = click.Choice([str(c) for c in m["choices"]])
            if typ in (int, float):  # a numeric choice comes back as the field's type, not its spelling
                convert = lambda ctx, param, v, typ=typ: None if v is None else typ(v)  # noqa: E731
        else:
            ctype = {int: int, float: float}.get(typ, str)
        opts.append(click.option(name, f.name, default=None, type=ctype, help=helptext, callback=convert))

    def deco(fn):
        for o in reversed(opts):
            fn = o(fn)
        return fn

    return deco


def resolve(cls, given: dict, base=None, **fixed):
    """``base`` (an instance of ``cls``; default: ``cls(**fixed)``) with every option in ``given`` that
    was given (not None) and names a field of ``cls``; ``fixed`` fields are set as they are."""
    names = {f.name for f in fields(cls)}
    chosen = {k: v for k, v in given.items() if k in names and k not in fixed and v is not None}
    if base is None:
        return cls(**fixed, **chosen)
    return replace(base, **fixed, **chosen)


def to_argv(obj, base=None, include: tuple[str, ...] | None = None) -> list[str]:
    """The command-line flags that turn ``base`` (default: the class's defaults) into ``obj``: one flag per
    option field whose value differs (for a command line written from a config: ``berryrl reproduce``)."""
    cls = type(obj)
    argv: list[str] = []
    for f in _cli_fields(cls, include, ()):
        v = getattr(obj, f.name)
        if base is not None:
            ref = getattr(base, f.name)
        else:
            try:
                ref = default_of(cls, f.name)
            except KeyError:
                ref = MISSING
        if v == ref or v is None:
            continue
        name = flag_name(f)
        if isinstance(v, bool):
            argv.append(name if v else f"--no-{name[2:]}")
        else:
            argv += [name, f"{v:g}" if isinstance(v, float) else str(v)]
    return argv
