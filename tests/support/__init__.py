"""What the tests share besides fixtures: where the checkout and its config are, the harnesses
of the real processes and ground stations (:mod:`.flight`, :mod:`.mavproxy`), hostile input
(:mod:`.mavfuzz`), links (:mod:`.relay`, :mod:`.nullmodem`) and the protocol peers several
levels of tests drive."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
"""The checkout."""
CONFIG_PATH = ROOT / "configs" / "delphin2.yaml"
