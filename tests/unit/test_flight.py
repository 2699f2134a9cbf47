"""Operator requests and fault actions on the vehicle's state (autopilot/core/vehicle/flight.py),
pure."""

from __future__ import annotations

from autopilot.core.vehicle import flight as fl
from autopilot.core.vehicle.events import Say, Severity
from autopilot.core.vehicle.failsafe import Action, Fault
from autopilot.core.vehicle.mission import Setpoint
from autopilot.core.vehicle.modes import Mode

PLAN = (Setpoint(0, 1.0, 60.0, 0.2), Setpoint(1, 3.0, 60.0, 0.2))


def _armed_auto() -> fl.Flight:
    flight = fl.arm(fl.Flight(plan=PLAN), True, force=False, not_ready=None).flight
    return fl.mission_start(flight, 0).flight


def test_arming_waits_for_readiness_and_a_clear_failsafe() -> None:
    waiting = fl.arm(fl.Flight(), True, force=False, not_ready="no depth data from the board")
    assert not waiting.decision.accepted and waiting.decision.temporary
    latched, _ = fl.fault(fl.Flight(), Fault.SENSOR, "NaN", Action.SURFACE, 0.0)
    refused = fl.arm(latched, True, force=False, not_ready=None)
    assert not refused.decision.accepted and not refused.decision.temporary
    assert fl.arm(latched, True, force=True, not_ready=None).flight.armed


def test_standby_right_after_disarm_clears_a_ground_station_failsafe() -> None:
    """STANDBY at once after DISARM is accepted although the GCS fault was present."""
    flight, events = fl.fault(
        _armed_auto(), Fault.GCS, "no heartbeat for 5.1 s", Action.SURFACE, 1.0
    )
    assert flight.mode is Mode.SURFACE and "FAILSAFE gcs" in events[0].text  # type: ignore[union-attr]
    disarmed = fl.arm(flight, False, force=False, not_ready=None).flight
    cleared = fl.set_mode(disarmed, int(Mode.STANDBY), 0.0)
    assert cleared.decision.accepted, cleared.decision.reason
    assert cleared.flight.failsafes.active is None


def test_a_sensor_fault_still_present_cannot_be_cleared() -> None:
    flight, _ = fl.fault(_armed_auto(), Fault.SENSOR, "NaN", Action.SURFACE, 1.0)
    disarmed = fl.arm(flight, False, force=False, not_ready=None).flight
    refused = fl.set_mode(disarmed, int(Mode.STANDBY), 0.0)
    assert not refused.decision.accepted and "still present: sensor" in refused.decision.reason
    gone, _ = fl.fault(disarmed, Fault.SENSOR, None, Action.SURFACE, 0.0)
    assert fl.set_mode(gone, int(Mode.STANDBY), 0.0).decision.accepted


def test_a_fault_latches_once_and_acts_only_when_armed() -> None:
    flight, first = fl.fault(fl.Flight(), Fault.DEPTH, "too deep", Action.SURFACE, 0.0)
    assert flight.mode is Mode.STANDBY and len(first) == 1
    again, second = fl.fault(flight, Fault.DEPTH, "deeper", Action.SURFACE, 0.0)
    assert second == () and again.failsafes.latched == ((Fault.DEPTH, "too deep"),)
    held, _ = fl.fault(_armed_auto(), Fault.GCS, "lost", Action.HOLD, 1.3)
    assert held.mode is Mode.DEPTH_HOLD and held.hold_depth_m == 1.3 and not held.running


def test_a_new_mission_gives_auto_way_to_depth_hold_at_the_depth_now() -> None:
    flying = _armed_auto()
    assert fl.upload_refusal(flying) is not None
    paused = fl.set_mode(flying, int(Mode.DEPTH_HOLD), 2.2).flight
    assert fl.upload_refusal(paused) is None
    replaced = fl.replace_mission(flying, PLAN[:1], 1, 2.2).flight
    assert replaced.mode is Mode.DEPTH_HOLD and replaced.hold_depth_m == 2.2
    assert replaced.plan == PLAN[:1] and not replaced.running


def test_a_mission_close_to_the_maximum_depth_is_stored_with_the_margin_it_leaves() -> None:
    """The controller overshoots a set-point; a mission closer to FS_MAX_DEPTH than the margin
    is stored with a warning that names the item and what is left, others without one."""
    deep = (Setpoint(0, 1.0, 60.0, 0.2), Setpoint(1, 3.4, 60.0, 0.2), Setpoint(2, 3.3, 60.0, 0.2))
    outcome = fl.replace_mission(fl.Flight(), deep, 3, 0.0, max_depth_m=3.8, margin_m=0.7)
    assert outcome.decision.accepted and outcome.flight.plan == deep
    warnings = [e for e in outcome.events if isinstance(e, Say) and e.severity is Severity.WARNING]
    assert len(warnings) == 1
    assert "mission item 1 reaches 3.40 m: 0.40 m left to FS_MAX_DEPTH 3.80 m" in warnings[0].text
    calm = fl.replace_mission(fl.Flight(), PLAN, 2, 0.0, max_depth_m=3.8, margin_m=0.7)
    assert [e.severity for e in calm.events if isinstance(e, Say)] == [Severity.INFO]


def test_the_mission_state_follows_the_flight() -> None:
    assert fl.mission_state(fl.Flight()) == (0, fl.MissionState.NO_MISSION)
    assert fl.mission_state(fl.Flight(plan=PLAN))[1] is fl.MissionState.NOT_STARTED
    flying = _armed_auto()
    assert fl.mission_state(flying)[1] is fl.MissionState.ACTIVE
    moved = fl.set_current(flying, 1)
    assert moved.decision.accepted and fl.mission_state(moved.flight)[0] == 1
    assert not fl.set_current(flying, 7).decision.accepted


def test_mission_start_refuses_an_item_beyond_the_mission() -> None:
    flight = fl.arm(fl.Flight(plan=PLAN), True, force=False, not_ready=None).flight
    refused = fl.mission_start(flight, 9)
    assert not refused.decision.accepted and refused.flight.mode is Mode.STANDBY


def test_texts_name_a_mode_as_the_vehicle_and_as_ardusub_ground_stations_do() -> None:
    """MAVProxy and QGC show mode 2 as ALT_HOLD (ArduSub's numbers): the texts say both."""
    assert [m.shown for m in Mode] == [
        "STANDBY (STABILIZE)",
        "DEPTH_HOLD (ALT_HOLD)",
        "AUTO",
        "SURFACE",
    ]
    held = fl.set_mode(fl.Flight(armed=True), Mode.DEPTH_HOLD, 1.0)
    assert [e.text for e in held.events if isinstance(e, Say)] == ["mode DEPTH_HOLD (ALT_HOLD)"]
    flying = fl.set_mode(fl.Flight(armed=True, plan=(Setpoint(0, 1.0, 1.0, 0.2),)), Mode.AUTO, 1.0)
    assert fl.upload_refusal(flying.flight) == (
        "AUTO is flying the mission: switch to DEPTH_HOLD (ALT_HOLD) to change it"
    )
    latched = fl.Flight(failsafes=fl.Failsafes(((Fault.GCS, "gone"),)))
    assert fl.set_mode(latched, Mode.DEPTH_HOLD, 0.0).decision.reason == (
        "DEPTH_HOLD (ALT_HOLD) refused: failsafe gcs is latched"
    )
