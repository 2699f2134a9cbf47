"""Which code flew a run: a hash of the source of every module that decides its outcome.

Part of each run's key (:mod:`autopilot_tools.campaigns.spec`) and written in each row, so that
a resumed campaign never mixes rows of two versions of the controller, the simulator or the
metrics, and a Dask worker with other code installed is caught.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
from pathlib import Path

CODE_HEX_DIGITS = 12
RUN_MODULES = (
    "autopilot.core.control",
    "autopilot.core.control.drag_aware",
    "autopilot.core.vehicle",
    "autopilot.config",
    "autopilot.runlog",
    "autopilot_tools.analysis.summary",
    "autopilot_tools.analysis.metrics",
    "autopilot_tools.campaigns.runner",
    "autopilot_tools.pid",
    "sitl.sensors",
    "sitl.closed_loop",
    "sitl.faults",
    "sitl.power",
    "sitl.vehicle",
    "sitl.wire",
)
"""The source that decides what a run does and what its row says (a package: the modules in its
folder, not its subpackages, which are listed on their own)."""


def _sources(modules: tuple[str, ...]) -> list[tuple[str, Path]]:
    found = []
    for name in modules:
        module = importlib.import_module(name)
        path = Path(str(module.__file__))
        if path.name == "__init__.py":
            found += [(f"{name}.{p.stem}", p) for p in path.parent.glob("*.py")]
        else:
            found.append((name, path))
    return sorted(found)


@functools.cache
def code_digest(modules: tuple[str, ...] = RUN_MODULES) -> str:
    """SHA-256 over the paths and bytes of ``modules`` (by default a closed-loop campaign's,
    :data:`RUN_MODULES`), first 12 hex digits."""
    digest = hashlib.sha256()
    for name, path in _sources(modules):
        digest.update(name.encode("utf-8") + b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()[:CODE_HEX_DIGITS]
