"""Flight campaigns (autopilot_tools/campaigns/flight.py): every limit of every input held on every
sample of every envelope run of a small campaign, the mismatch in the vehicle and not in the
controller, the rows through the sweep's results file, and a bad file named."""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from autopilot.config import VehicleConfig
from autopilot.errors import ConfigError
from autopilot_tools import sitl_cli as cli
from autopilot_tools.campaigns.flight import (
    STATUS_OK,
    FlightRun,
    execute_flight,
    flight_rows,
    is_flight_campaign,
    load_flight_campaign,
)
from autopilot_tools.campaigns.flight_report import summary
from autopilot_tools.campaigns.sweep import RESULTS_NAME, Row, run_flights
from sitl.flight_loop import FlightRow
from tests.support import CONFIG_PATH, ROOT

TOP_SPEED_M_S = 1.05
"""The most the propeller holds at its top set-point (docs/model.md, (C1))."""
BOUND_TOL = 1e-9
"""A command this far past a limit is float rounding (the flight loop's own tolerance)."""
CAMPAIGN = f"""\
kind: flight
config: {CONFIG_PATH}
depth_noise_m: 0.01
max_duration_s: 200.0
legs:
  - {{depth_m: 1.0, hold_s: 5.0, settle: true}}
  - {{depth_m: 1.0, hold_s: 30.0, cruise: true}}
  - {{depth_m: 2.0, hold_s: 30.0, cruise: true}}
  - {{depth_m: 2.0, hold_s: 10.0}}
speeds_m_s: [0.6, 1.2]
mismatch:
  nominal: {{}}
  all_high: {{sternplane_lift: 1.3, sternplane_moment: 1.3, hull_lift: 1.3, hull_moment: 1.3,
              surge_drag: 1.3, thruster_loss: 1.3}}
controllers: [envelope]
seeds: [1]
"""


def _write(tmp_path: Path, text: str = CAMPAIGN) -> Path:
    path = tmp_path / "flights.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def beyond(config: VehicleConfig, rows: Sequence[FlightRow]) -> list[tuple[float, str, float]]:
    """Every (time, input, value) of a command beyond its amplitude or its rate limit: both
    thrusters' (17)–(18), the sternplanes' angle and rate, the propeller's range and rate."""
    lim, plane, h = config.limits, config.vertical_plane, config.controller.sample_time_s
    assert plane is not None
    fins, prop = plane.sternplanes, plane.propeller
    found: list[tuple[float, str, float]] = []
    prev: FlightRow | None = None
    for row in rows:
        inputs = (
            (
                "front",
                row.thrust_n[0],
                lim.u_min_n[0],
                lim.u_max_n[0],
                lim.du_min_n[0],
                lim.du_max_n[0],
                prev.thrust_n[0] if prev else None,
            ),
            (
                "rear",
                row.thrust_n[1],
                lim.u_min_n[1],
                lim.u_max_n[1],
                lim.du_min_n[1],
                lim.du_max_n[1],
                prev.thrust_n[1] if prev else None,
            ),
            (
                "sternplanes",
                row.sternplane_deg,
                fins.min_deg,
                fins.max_deg,
                -fins.rate_deg_per_s * h,
                fins.rate_deg_per_s * h,
                prev.sternplane_deg if prev else None,
            ),
            (
                "propeller",
                row.propeller_setpoint,
                0.0,
                prop.max_setpoint,
                -prop.rate_setpoint_per_s * h,
                prop.rate_setpoint_per_s * h,
                prev.propeller_setpoint if prev else None,
            ),
        )
        for name, value, low, high, down, up, before in inputs:
            if not low - BOUND_TOL <= value <= high + BOUND_TOL:
                found.append((row.t_s, name, value))
            if before is not None and not down - BOUND_TOL <= value - before <= up + BOUND_TOL:
                found.append((row.t_s, f"{name} rate", value - before))
        prev = row
    return found


def test_every_sample_of_every_envelope_run_is_within_every_limit(tmp_path: Path) -> None:
    campaign = load_flight_campaign(_write(tmp_path))
    assert len(campaign.runs) == 4
    for run in campaign.runs:
        rows = flight_rows(run)
        assert rows[-1].leg == len(run.legs) - 1, (run.speed_m_s, run.mismatch, "completes")
        assert max(r.sternplane_deg for r in rows) - min(r.sternplane_deg for r in rows) > 0.1
        assert beyond(run.design, rows) == [], (run.speed_m_s, run.mismatch)
        plane = run.design.vertical_plane
        assert plane is not None
        if run.speed_m_s > TOP_SPEED_M_S:  # a demand beyond the top speed: the propeller's top
            assert max(r.propeller_setpoint for r in rows) == plane.propeller.max_setpoint
    result = execute_flight(campaign.runs[0])
    assert result["status"] == STATUS_OK and result["beyond_limits"] == 0, result


def test_the_check_finds_the_old_schemes_thrusters_off_below_their_floor(tmp_path: Path) -> None:
    """The old hand-over turns the thrusters off (0 N, under the 0.7 N floor) at speed: the same
    check that passes the envelope finds those samples."""
    text = CAMPAIGN.replace("controllers: [envelope]", "controllers: [handover]")
    run = next(r for r in load_flight_campaign(_write(tmp_path, text)).runs if r.speed_m_s == 1.2)
    found = beyond(run.design, flight_rows(run))
    assert any(name in ("front", "rear") and value < 0.7 for _, name, value in found)


def test_the_mismatch_is_in_the_vehicle_and_the_controller_keeps_the_nominal(
    tmp_path: Path,
) -> None:
    campaign = load_flight_campaign(_write(tmp_path))
    nominal, high = (r for r in campaign.runs if r.speed_m_s == 0.6)
    assert nominal.design == high.design
    assert nominal.plant.vertical_plane == nominal.design.vertical_plane
    plane, base = high.plant.vertical_plane, high.design.vertical_plane
    assert plane is not None and base is not None
    assert plane.sternplanes.lift_per_deg == pytest.approx(1.3 * base.sternplanes.lift_per_deg)
    assert plane.hull.moment_per_deg == pytest.approx(1.3 * base.hull.moment_per_deg)
    assert plane.surge.drag_kg_m == pytest.approx(1.3 * base.surge.drag_kg_m)
    assert plane.thruster_loss_speed_m_s == pytest.approx(base.thruster_loss_speed_m_s / 1.3)
    assert len({r.key for r in campaign.runs}) == len(campaign.runs)


class SerialFlights:
    """The sweep's engine, in this process."""

    def __call__(self, runs: Sequence[FlightRun]) -> Iterator[Row]:
        return (execute_flight(run) for run in runs)


def test_the_sweep_writes_a_row_per_run_and_resumes_without_flying_again(tmp_path: Path) -> None:
    text = CAMPAIGN.replace("speeds_m_s: [0.6, 1.2]", "speeds_m_s: [0.6]").replace(
        "max_duration_s: 200.0", "max_duration_s: 20.0"
    )
    campaign = load_flight_campaign(_write(tmp_path, text))
    out = tmp_path / "out"
    rows, flown = run_flights(campaign, out, SerialFlights(), stream=io.StringIO())
    assert flown == len(campaign.runs) == 2
    with open(out / RESULTS_NAME, encoding="utf-8", newline="") as stream:
        written = list(csv.DictReader(stream))
    assert [r["key"] for r in written] == [r.key for r in campaign.runs]
    assert {r["status"] for r in written} == {"incomplete"}, "20 s is too short to finish"
    again, flown = run_flights(
        campaign, out, lambda runs: iter(()), resume=True, stream=io.StringIO()
    )
    assert again.keys() == rows.keys() and flown == 0
    assert "| envelope | 0.6 |" in summary(campaign, again)


def test_a_bad_flight_campaign_names_file_line_key_and_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, CAMPAIGN.replace("surge_drag: 1.3", "surge_drag: -1.0"))
    with pytest.raises(ConfigError, match=re.escape("mismatch.all_high.surge_drag")):
        load_flight_campaign(path)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out)]) == 2
    assert "mismatch.all_high.surge_drag" in capsys.readouterr().err and not out.exists()


def test_the_sweep_knows_a_flight_campaign_by_its_kind(tmp_path: Path) -> None:
    assert is_flight_campaign(ROOT / "configs" / "campaigns" / "envelope.yaml")
    assert not is_flight_campaign(ROOT / "configs" / "campaigns" / "disturbance.yaml")
    assert not is_flight_campaign(_write(tmp_path, CAMPAIGN.replace("kind: flight", "kind: x")))
    assert not is_flight_campaign(tmp_path / "nowhere.yaml")
