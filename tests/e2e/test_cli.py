"""Every entry point of pyproject's [project.scripts]: ``--version``, ``--help``, and an option
list in which every option says what it does and shows its default."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

import pytest

from tests.support import ROOT

SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
TIMEOUT_S = 120.0


def parsers(
    parser: argparse.ArgumentParser, path: str
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """The parser and every subcommand's, by the command line that reaches it."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from parsers(sub, f"{path} {name}")


def build_parser(script: str) -> argparse.ArgumentParser:
    module, _, _ = SCRIPTS[script].partition(":")
    built = importlib.import_module(module).build_parser()
    assert isinstance(built, argparse.ArgumentParser)
    return built


def test_every_script_answers_version_and_help() -> None:
    """Run as a user runs them: the installed scripts, all at once (they start in parallel)."""
    here = Path(sys.executable).parent
    version = metadata.version("delphin-autopilot")
    runs = {
        (name, flag): subprocess.Popen(
            [str(here / name), flag], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for name in SCRIPTS
        for flag in ("--version", "--help")
    }
    for (name, flag), proc in runs.items():
        out, err = proc.communicate(timeout=TIMEOUT_S)
        assert proc.returncode == 0, f"{name} {flag}: {err}"
        if flag == "--version":
            assert out == f"{name} {version}\n"
        else:
            assert out.startswith(f"usage: {name}") and "`" not in out, f"{name} --help"


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_every_option_has_help_and_shows_its_default(script: str) -> None:
    for path, parser in parsers(build_parser(script), script):
        text = parser.format_help()
        assert "`" not in text, f"{path}: reST markup in the help"
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
                continue
            name = "/".join(action.option_strings) or action.dest
            assert action.help, f"{path} {name} has no help"
            formatter = parser._get_formatter()
            shown = formatter._expand_help(action) if action.help else ""
            valued = action.default not in (None, False, argparse.SUPPRESS, [])
            if action.option_strings and valued:
                assert "default" in shown, f"{path} {name}: default {action.default!r} not shown"
