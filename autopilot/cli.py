"""What every command of the package shares: ``--version``, help that shows each option's
default in plain text, and a check for an optional part before the work starts.

Each entry point of ``pyproject.toml``'s ``[project.scripts]`` builds its parser with
:func:`parser` (and its subcommands' with :func:`subcommand`), so ``--help`` reads the same
everywhere: the first line of the module's docstring without reST markup, every option with a
help text, a default that is a value shown as ``(default: …)``.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
from importlib import metadata
from typing import Any

from autopilot import __version__

DISTRIBUTION = "delphin-autopilot"

_ROLE = re.compile(r":[a-z:]+:`~?([^`]*)`")


def version() -> str:
    """The installed distribution's version (the source's own when it is not installed)."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return __version__


def plain(text: str) -> str:
    """reST markup out of a docstring line: roles become their target, ``literals`` plain."""
    return _ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1], text).replace("``", "")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Appends ``(default: X)`` to an option's help when X is a value and the help does not
    already say what the default is; the description and epilog keep their lines."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        shown = (
            action.option_strings
            and default not in (None, False, argparse.SUPPRESS)
            and default != []
            and "default" not in text
            and "%(default)" not in text
        )
        return f"{text} (default: %(default)s)" if shown else text


def parser(
    prog: str, doc: str | None, *, details: bool = False, **kwargs: Any
) -> argparse.ArgumentParser:
    """An entry point's parser: description from ``doc``'s first line (with ``details``, the
    rest of ``doc`` after the options), ``--version``."""
    first, _, rest = (doc or "").strip().partition("\n")
    built = argparse.ArgumentParser(
        prog=prog,
        description=plain(first),
        epilog=plain(rest.strip("\n")) if details else None,
        formatter_class=HelpFormatter,
        **kwargs,
    )
    built.add_argument(
        "--version", action="version", version=f"%(prog)s {version()}", help="print the version"
    )
    return built


def subcommand(
    sub: Any, name: str, help_text: str, doc: str | None = None, **kwargs: Any
) -> argparse.ArgumentParser:
    """A subcommand's parser (``sub`` from ``add_subparsers``) with the same help format."""
    description = plain((doc or help_text).strip().split("\n")[0])
    made: argparse.ArgumentParser = sub.add_parser(
        name, help=help_text, description=description, formatter_class=HelpFormatter, **kwargs
    )
    return made


def missing_extra(module: str, extra: str, needed_by: str) -> str | None:
    """Why ``needed_by`` cannot run (``module`` of the ``extra`` is not installed), or None.

    Found without importing it, so the check costs nothing when it passes."""
    if importlib.util.find_spec(module) is not None:
        return None
    return (
        f"{needed_by} needs {module}, which is not installed: pip install '{DISTRIBUTION}[{extra}]'"
    )
