"""A parameter and a mission, raced, never persist a state the next start refuses.

Before: PARAM_SET FS_MAX_DEPTH=2.0 sent just before the last item of a 3.5 m mission was
accepted, and so was the mission; the restart then discarded the mission as corrupt. Now each
side is checked against what the other has in play: a mission against the strictest
FS_MAX_DEPTH in force, committed or pending; a parameter set against the stored mission, one
being written and the items an upload has received so far. Real daemon and lockstep SITL.
"""

from __future__ import annotations

import signal
from pathlib import Path

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.messages import mission_item_int
from autopilot.mavlink.mission_items import MissionItem, waypoint
from tests.support.flight import Flight, flight

OLD = (waypoint(0, 1.0, 5.0, 0.2), waypoint(1, 1.5, 5.0, 0.2))
DEEP = (waypoint(0, 1.0, 5.0, 0.2), waypoint(1, 2.0, 5.0, 0.2), waypoint(2, 3.5, 5.0, 0.2))
LOWER_S = 2.0
"""The FS_MAX_DEPTH that cuts under the 3.5 m item."""
WAIT_S = 10.0


def _set(f: Flight, name: str, value: float) -> None:
    f.gcs.mav.param_set_send(
        f.gcs.target_system,
        f.gcs.target_component,
        name.encode("ascii"),
        value,
        mavlink2.MAV_PARAM_TYPE_REAL32,
    )


def _request(f: Flight, seq: int) -> None:
    msg = f.gcs.wait(("MISSION_REQUEST_INT", "MISSION_REQUEST"), WAIT_S, lambda m: m.seq == seq)
    assert msg is not None, f"no request for item {seq}"


def _send_item(f: Flight, item: MissionItem) -> None:
    f.gcs.mav.send(mission_item_int(f.gcs.target_system, f.gcs.target_component, item))


def _restart(f: Flight, tmp_path: Path) -> tuple[tuple[MissionItem, ...], float]:
    f.daemon.stop(signal.SIGTERM)
    f.sitl.stop()
    with flight(tmp_path) as again:
        items = again.gcs.download()
        max_depth = again.gcs.params()["FS_MAX_DEPTH"]
        log = again.daemon.log()
        again.stop()
    assert "corrupt" not in log and "discard" not in log, log
    return items, max_depth


def _upload_all_but_the_last(f: Flight, items: tuple[MissionItem, ...]) -> None:
    f.gcs.mav.mission_count_send(
        f.gcs.target_system,
        f.gcs.target_component,
        len(items),
        mavlink2.MAV_MISSION_TYPE_MISSION,
    )
    for item in items[:-1]:
        _request(f, item.seq)
        _send_item(f, item)
    _request(f, items[-1].seq)


def test_a_lower_max_depth_sent_after_a_deep_item_arrived_is_refused_and_the_mission_kept(
    tmp_path: Path,
) -> None:
    deep_first = (waypoint(0, 1.0, 5.0, 0.2), waypoint(1, 3.5, 5.0, 0.2), waypoint(2, 1.0, 5.0))
    with flight(tmp_path) as f:
        default = f.gcs.params()["FS_MAX_DEPTH"]
        assert default > 3.5, "the shipped FS_MAX_DEPTH allows the deep mission"
        _upload_all_but_the_last(f, deep_first)
        f.gcs.statustexts.clear()
        _set(f, "FS_MAX_DEPTH", LOWER_S)  # the 3.5 m item has been received: it is in play
        echo = f.gcs.wait("PARAM_VALUE", WAIT_S, lambda m: m.param_id == "FS_MAX_DEPTH")
        assert echo is not None and echo.param_value == default, "refused: the old value echoed"
        assert "FS_MAX_DEPTH below the mission's 3.5 m set-point" in f.wait_text("refused")
        _send_item(f, deep_first[-1])
        ack = f.gcs.wait("MISSION_ACK", WAIT_S)
        assert ack is not None and ack.type == mavlink2.MAV_MISSION_ACCEPTED
        items, max_depth = _restart(f, tmp_path)
    assert [i.z for i in items] == [i.z for i in deep_first], "the mission survives the restart"
    assert max_depth == default


def test_a_lower_max_depth_sent_just_before_the_deep_last_item_refuses_that_item(
    tmp_path: Path,
) -> None:
    """The race: FS_MAX_DEPTH=2.0, then at once the 3.5 m last item."""
    with flight(tmp_path) as f:
        assert f.gcs.upload(OLD) == mavlink2.MAV_MISSION_ACCEPTED
        _upload_all_but_the_last(f, DEEP)
        _set(f, "FS_MAX_DEPTH", LOWER_S)
        _send_item(f, DEEP[-1])
        ack = f.gcs.wait("MISSION_ACK", WAIT_S)
        assert ack is not None and ack.type == mavlink2.MAV_MISSION_INVALID_PARAM7, "3.5 m > 2 m"
        echo = f.gcs.wait(
            "PARAM_VALUE", WAIT_S, lambda m: m.param_id == "FS_MAX_DEPTH" and m.param_value == 2.0
        )
        assert echo is not None, "the parameter is in force"
        items, max_depth = _restart(f, tmp_path)
    assert [i.z for i in items] == [i.z for i in OLD], "the old mission is kept"
    assert max_depth == LOWER_S


def test_a_mission_deeper_than_a_pending_max_depth_is_refused_and_the_old_kept(
    tmp_path: Path,
) -> None:
    with flight(tmp_path) as f:
        assert f.gcs.upload(OLD) == mavlink2.MAV_MISSION_ACCEPTED
        # The PARAM_SET goes first, the upload at once after it: the change is pending (not
        # yet echoed or in force) while the items arrive; they are checked against it.
        _set(f, "FS_MAX_DEPTH", LOWER_S)
        result = f.gcs.upload(DEEP)
        assert result == mavlink2.MAV_MISSION_INVALID_PARAM7, "the 3.5 m item is below the new 2 m"
        echo = f.gcs.wait(
            "PARAM_VALUE", WAIT_S, lambda m: m.param_id == "FS_MAX_DEPTH" and m.param_value == 2.0
        )
        assert echo is not None, "the parameter is in force"
        items, max_depth = _restart(f, tmp_path)
    assert [i.z for i in items] == [i.z for i in OLD], "the old mission is kept"
    assert max_depth == LOWER_S
