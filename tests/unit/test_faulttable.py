"""docs/safety.md's dive-fault table is what the offline loop measures: one row flown again."""

from __future__ import annotations

from autopilot_tools import faulttable
from tests.support import ROOT

PAGE = ROOT / "docs" / "safety.md"


def test_the_leak_row_on_the_page_is_the_one_flown_now() -> None:
    page = PAGE.read_text(encoding="utf-8")
    assert faulttable.BEGIN in page and faulttable.END in page
    (leak,) = (
        s for s in faulttable.scenario_runs(faulttable.CAMPAIGN, None) if s.scenario == "leak"
    )
    measured = faulttable.measure(leak)
    assert measured.failsafes == "leak" and measured.latched_s == 0.0
    assert measured.steps == ("gentle", "reverse"), "the leak outweighs the gentle step"
    assert 0.0 < measured.surfaced_s < 60.0
    assert faulttable.row(measured) in page.splitlines()


def test_the_table_goes_between_the_markers_and_nowhere_else() -> None:
    page = f"before\n{faulttable.BEGIN}\nold\n{faulttable.END}\nafter\n"
    done = faulttable.replace_between_markers(page, "| new |")
    assert done == f"before\n{faulttable.BEGIN}\n| new |\n{faulttable.END}\nafter\n"
