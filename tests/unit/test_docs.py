"""The pages that state what the code does say what it does: the parameter table of
docs/safety.md is the parameter table of the shipped config."""

from __future__ import annotations

from autopilot_tools.paramdoc import BEGIN, END, parameter_table
from tests.support import ROOT


def test_the_safety_page_lists_every_parameter_as_the_vehicle_has_it() -> None:
    page = (ROOT / "docs" / "safety.md").read_text(encoding="utf-8")
    assert BEGIN in page and END in page
    shown = page.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert shown == parameter_table().strip(), (
        "docs/safety.md's parameter table is out of date: python -m autopilot_tools.paramdoc"
    )
