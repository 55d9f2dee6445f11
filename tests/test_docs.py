"""The documentation holds together: links resolve inside the repository, the commands it shows exist,
and the README stays a short user's document. Fast: nothing is rendered."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
CLI_DOC = ROOT / "docs" / "cli.md"
MAX_README_LINES = 220

FENCE = re.compile(r"^(\s*)(```|~~~)(.*)$")
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
INLINE_CODE = re.compile(r"`[^`\n]*`")
COMMAND = re.compile(r"^(berrydata|berrydet|berryrl)\s+([A-Za-z][\w-]*)")


def markdown_files() -> list[Path]:
    return [README, *sorted((ROOT / "docs").rglob("*.md"))]


def split_code(text: str) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """(prose lines, [(info string, lines) of each fenced code block])."""
    prose, blocks = [], []
    block = None
    for line in text.splitlines():
        m = FENCE.match(line)
        if block is None and m:
            block = (m.group(3).strip().lower(), [])
        elif block is not None and m and not m.group(3).strip():
            blocks.append(block)
            block = None
        elif block is not None:
            block[1].append(line)
        else:
            prose.append(line)
    assert block is None, "an unclosed code block"
    return prose, blocks


def relative_links(path: Path) -> list[str]:
    prose, _ = split_code(path.read_text(encoding="utf-8"))
    text = INLINE_CODE.sub("", "\n".join(prose))
    out = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
            continue  # http(s), mailto, ...; anchors within the page
        out.append(target)
    return out


@pytest.mark.parametrize("path", markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve_inside_the_repository(path):
    broken = []
    for target in relative_links(path):
        file_part = target.split("#", 1)[0].split("?", 1)[0]
        if not file_part:
            continue
        resolved = (path.parent / file_part).resolve()
        if not resolved.is_relative_to(ROOT):
            broken.append(f"{target} (outside the repository)")
        elif not resolved.exists():
            broken.append(f"{target} (no such file)")
    assert not broken, f"{path.relative_to(ROOT)}: " + ", ".join(broken)


def test_the_readme_has_links_and_pictures():
    links = relative_links(README)
    assert any(t.endswith(".png") for t in links)
    assert any(t.startswith("docs/") and t.endswith(".md") for t in links)


def named_commands(path: Path) -> list[tuple[str, str, str]]:
    """(cli, subcommand, line) for each command line of the file's shell code blocks."""
    _, blocks = split_code(path.read_text(encoding="utf-8"))
    out = []
    for info, lines in blocks:
        if info.startswith(("python", "py", "toml", "json")):
            continue
        for line in lines:
            code = re.split(r"\s#", " " + line, maxsplit=1)[0]  # drop a trailing comment
            for segment in re.split(r"&&|\|\||;|\|", code):
                m = COMMAND.match(segment.strip().removeprefix("$").strip())
                if m:
                    out.append((m.group(1), m.group(2), line.strip()))
    return out


def cli_groups():
    from berrydata.cli import main as berrydata
    from berrydet.cli import main as berrydet
    from berryrl.cli import main as berryrl

    return {"berrydata": berrydata, "berrydet": berrydet, "berryrl": berryrl}


@pytest.mark.parametrize("path", [README, CLI_DOC], ids=lambda p: str(p.relative_to(ROOT)))
def test_commands_shown_are_real_subcommands(path):
    groups = cli_groups()
    found = named_commands(path)
    assert found, f"{path.name} shows no berrydata/berrydet/berryrl command"
    unknown = [line for cli, sub, line in found if sub not in groups[cli].commands]
    assert not unknown, f"{path.name}: unknown subcommands in: " + " | ".join(unknown)


def test_cli_doc_covers_every_subcommand():
    found = {(cli, sub) for cli, sub, _ in named_commands(CLI_DOC)}
    missing = [f"{cli} {sub}" for cli, group in cli_groups().items() for sub in group.commands
               if (cli, sub) not in found]
    assert not missing, "docs/cli.md does not show: " + ", ".join(missing)


def test_readme_is_short():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines (at most {MAX_README_LINES})"


def test_readme_quickstart_commands():
    text = README.read_text(encoding="utf-8")
    assert "pip install -e . && berrydata collect --out datasets/demo\n" in text
    assert "pip install -e '.[test]' && python -m pytest\n" in text


def readme_command_lines() -> list[tuple[str, list[str]]]:
    """(cli, argv after it) of each berrydata/berrydet/berryrl command in the README's shell blocks,
    continuation lines (a trailing backslash) joined, trailing comments dropped."""
    import shlex

    _, blocks = split_code(README.read_text(encoding="utf-8"))
    out = []
    for info, lines in blocks:
        if info.startswith(("python", "py", "toml", "json")):
            continue
        joined, cur = [], ""
        for line in lines:
            code = re.split(r"\s#", " " + line, maxsplit=1)[0].strip()
            if code.endswith("\\"):
                cur += code[:-1] + " "
                continue
            joined.append(cur + code)
            cur = ""
        for code in joined:
            for segment in re.split(r"&&|\|\||;", code):
                words = shlex.split(segment.strip().removeprefix("$").strip())
                if words and words[0] in ("berrydata", "berrydet", "berryrl"):
                    out.append((words[0], words[1:]))
    return out


def test_readme_commands_parse_and_their_help_runs():
    """Every README command names real options with the right number of values (parsed by the command's
    own click parser, nothing run), and its subcommand's --help runs."""
    import click
    from click.testing import CliRunner

    groups = cli_groups()
    found = readme_command_lines()
    assert len(found) >= 15, found
    helped = set()
    for cli, argv in found:
        sub = groups[cli].commands[argv[0]]
        parser = sub.make_parser(click.Context(sub, info_name=argv[0]))
        try:
            parser.parse_args(list(argv[1:]))
        except Exception as e:  # noqa: BLE001 - the failure names the command
            raise AssertionError(f"README: `{cli} {' '.join(argv)}` does not parse: {e}") from None
        if (cli, argv[0]) not in helped:
            res = CliRunner().invoke(groups[cli], [argv[0], "--help"])
            assert res.exit_code == 0 and "Usage:" in res.output, (cli, argv[0], res.output)
            helped.add((cli, argv[0]))


def test_readme_reproduce_commands_dry_run(tmp_path):
    """Each README `berryrl reproduce` runs as a dry run: its plan prints and nothing is written."""
    from click.testing import CliRunner

    from berryrl.cli import main

    runs = [argv for cli, argv in readme_command_lines() if cli == "berryrl" and argv[0] == "reproduce"]
    assert runs
    for argv in runs:
        argv = [a if not a.startswith("runs/") else str(tmp_path / a) for a in argv]
        res = CliRunner().invoke(main, [*argv, "--dry-run"])
        assert res.exit_code == 0, res.output
        assert "# agents" in res.output and "berrydet train" in res.output
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_every_records_table_script_runs_on_its_own_files():
    """The records' table.py scripts read their result files through berryrl.report and print tables."""
    import subprocess
    import sys

    scripts = sorted((ROOT / "docs" / "experiments").glob("2026-12-17-*/table.py"))
    assert len(scripts) >= 6
    for script in scripts:
        p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert p.returncode == 0, f"{script.relative_to(ROOT)}: {p.stderr[-400:]}"
        assert "|---" in p.stdout, script
