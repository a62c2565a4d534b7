"""Every `dough ...` example in the README, the docs and the commands' help names a command that
exists and options it has (parsed as the CLI would, without running it); the `--set` examples are
loaded by tests/test_help_examples.py."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import typer

from dough_cli.cli.app import _usage, app

# A reference to a command rather than a whole example: `dough roll` (its --goal missing), `dough rig`.
INCOMPLETE = (_usage.MissingParameter, _usage.NoArgsIsHelpError)

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
EXAMPLE = re.compile(r"`(?:\.venv/bin/)?(dough [^`]+)`|^\s*\.venv/bin/(dough [^#\n]+)", re.M)


def _examples() -> list[tuple[str, str]]:
    found = []
    for page in PAGES:
        for match in EXAMPLE.finditer(page.read_text(encoding="utf-8")):
            text = (match.group(1) or match.group(2)).strip()
            if "<" in text or "..." in text or text.endswith("--set"):  # a pattern, not an example
                continue
            found.append((page.name, text))
    root = typer.main.get_command(app)
    for name, command in root.commands.items():
        for text in re.findall(r"`(dough [^`]+)`", command.help or ""):
            found.append((f"dough {name} --help", text))
    return sorted(set(found))


EXAMPLES = _examples()


def test_there_are_examples_to_check():
    assert len(EXAMPLES) > 20


@pytest.mark.parametrize("where, text", EXAMPLES, ids=[f"{w}: {t}" for w, t in EXAMPLES])
def test_an_example_names_a_command_and_options_that_exist(where, text):
    args = shlex.split(text)[1:]
    command = typer.main.get_command(app)
    while args and hasattr(command, "commands") and args[0] in command.commands:
        name = args.pop(0)
        command = command.commands[name]
    assert not hasattr(command, "commands") or not args or args[0].startswith("-"), (where, text)
    try:
        command.make_context(command.name, list(args))
    except INCOMPLETE:
        pass
    except typer.Exit:  # `--help`, `--version`
        pass
