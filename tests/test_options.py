"""berrydata.options: command-line options generated from a frozen dataclass, checked by it, and written
back as flags; the reproduce scales' configs survive the round trip through their command lines."""

from __future__ import annotations

from dataclasses import dataclass

import click
import pytest
from click.testing import CliRunner

from berrydata.options import check_settings, options_from, resolve, setting, to_argv


@dataclass(frozen=True)
class Toy:
    name: str = setting(cli=False, default="x")
    steps: int = setting(10, "Steps.", min=1)
    rate: float = setting(0.5, "Rate.", min=0, max=1, max_open=True)
    mode: str = setting("a", "Mode.", choices=("a", "b"))
    cells: int = setting(1, "Cells.", choices=(1, 3))
    fast: bool = setting(False, "Fast.")
    where: str | None = setting(None, "Where.", shown="here")

    def __post_init__(self):
        check_settings(self, ValueError)


@click.command()
@options_from(Toy)
def toy(**given):
    click.echo(repr(resolve(Toy, given)))


def test_options_default_to_not_given_and_the_dataclass_resolves():
    r = CliRunner().invoke(toy, [])
    assert r.exit_code == 0 and r.output.strip() == repr(Toy())
    r = CliRunner().invoke(toy, ["--steps", "3", "--fast", "--mode", "b", "--where", "there", "--cells", "3"])
    assert r.output.strip() == repr(Toy(steps=3, fast=True, mode="b", where="there", cells=3))  # 3, not "3"
    r = CliRunner().invoke(toy, ["--cells", "2"])
    assert r.exit_code == 2 and "'2' is not one of '1', '3'" in r.output
    help_ = CliRunner().invoke(toy, ["--help"]).output
    assert "[default: 0.5; range: [0, 1)]" in help_ and "[default: here]" in help_ and "--fast / --no-fast" in help_
    assert "--name" not in help_


@pytest.mark.parametrize("fields, words", [({"steps": 0}, "--steps must be >= 1, got 0"),
                                           ({"rate": 1.0}, "--rate must be in [0, 1), got 1.0"),
                                           ({"mode": "c"}, "--mode must be one of a, b, got 'c'"),
                                           ({"rate": float("nan")}, "--rate must be a number")])
def test_settings_are_checked_once_naming_the_flag(fields, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
        Toy(**fields)


def test_to_argv_gives_back_the_same_config():
    for cfg in (Toy(), Toy(steps=3, rate=0.25, fast=True), Toy(mode="b", where="w", cells=3)):
        r = CliRunner().invoke(toy, to_argv(cfg))
        assert r.output.strip() == repr(cfg)
    assert to_argv(Toy(fast=False), base=Toy(fast=True)) == ["--no-fast"]


def test_every_reproduce_command_resolves_to_its_scales_configs():
    """The flags berryrl reproduce writes for each agent and detector parse, through the real commands, back
    into the configs the scale holds."""
    from berrydet.cli import main as det_main
    from berrydet.config import TrainConfig as DetConfig
    from berryrl.cli import main as rl_main
    from berryrl.config import TrainConfig
    from berryrl.reproduce import SCALES

    for scale in SCALES.values():
        ctx = det_main.commands["train"].make_context("train", [".", "--out", "d", *scale.detector_args()])
        given = {k: v for k, v in ctx.params.items() if k not in ("nproc", "quiet", "resume")}
        cfg = DetConfig.named(given.pop("config"), data=scale.detector.data, out=scale.detector.out,
                              **{k: v for k, v in given.items() if k not in ("data", "out")})
        assert cfg == scale.detector, scale.name
        for spec in scale.agents:
            ctx = rl_main.commands["train"].make_context("train", ["--oracle", "truth", "--out", "o", *spec.args()])
            train = resolve(TrainConfig, ctx.params, out=spec.train.out)
            assert train == spec.train, (scale.name, spec.name)
            assert train.env(ctx.params) == spec.train.env(spec.env), (scale.name, spec.name)


def test_the_defaults_are_the_measured_rows():
    """berrydet train's default is the command of the README's headline detector row
    (docs/experiments/2026-12-18-box-departures.md), and berryrl train's default preset is
    the reproduce record's "our agent" (--preset modern --image-size 64 --observe-confidence)."""
    from dataclasses import replace

    from berrydet.config import TrainConfig as DetConfig
    from berryrl.config import TrainConfig
    from berryrl.env import EnvConfig

    measured = DetConfig.named("yolov2", data="d", out="o", model="yolov2-tiny-s8", width=0.5, epochs=12, ema=0.999,
                               box_loss="ciou", positive_iou=0.35, head="decoupled")
    assert replace(measured, config="berry") == DetConfig(data="d", out="o")
    berry, modern = TrainConfig(out="o"), TrainConfig(out="o", preset="modern")
    # and the actor's pre-tanh penalty (docs/experiments/2026-12-22-pre-tanh-seeds.md)
    assert berry.preset == "berry" and replace(berry.ddpg(), preset="modern") == replace(modern.ddpg(), pre_tanh_l2=0.001)
    assert berry.env() == replace(EnvConfig(), image_size=64, observe_confidence=True)
    assert TrainConfig(out="o", preset="paper").env() == EnvConfig()  # the paper's observation, exact
