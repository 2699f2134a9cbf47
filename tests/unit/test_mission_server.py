"""The vehicle side of the mission protocol, driven with real MAVLink 2 frames.

Every message a ground station sends is packed by a pymavlink MAVLink 2 encoder and decoded by
the vehicle's own decoder, and every answer goes back the same way, so the server sees exactly
the field types that arrive off the wire. Time is the ``now_s`` argument: no test sleeps.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from autopilot.mavlink import messages
from autopilot.mavlink import mission_items as m
from autopilot.mavlink.dialect import delphin as common
from autopilot.mavlink.messages import BROADCAST
from autopilot.mavlink.mission_items import MissionItem, as_transmitted, mission_id, waypoint
from autopilot.mavlink.mission_server import (
    DEFAULT_TIMEOUT_S,
    ITEM_TIMEOUT_S,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAX_RETRIES,
    MISSION_MODE_IN_MISSION,
    NO_MISSION_TOTAL,
    CurrentStatus,
)
from autopilot.service.stores import MissionStore
from autopilot_tools.ground.missionfile import load_mission
from tests.support import ROOT
from tests.support.missions import (
    ALL,
    COMPID,
    FENCE,
    MAX_DEPTH_M,
    MISSION,
    RALLY,
    SYSID,
    Gcs,
    Vehicle,
    kinds,
    only,
)

HALF_ITEM_TIMEOUT_S = ITEM_TIMEOUT_S / 2
TANK_TEST = load_mission(ROOT / "configs" / "missions" / "tank_test.waypoints")
OTHER = tuple(as_transmitted(waypoint(i, 0.5 + 0.25 * i, 5.0)) for i in range(4))


def said(msgs: list[Any]) -> str:
    """The text of the STATUSTEXTs among ``msgs``, chunks joined (one text per test here)."""
    return "".join(str(x.text) for x in msgs if x.get_type() == "STATUSTEXT")


@pytest.fixture
def vehicle(tmp_path: Path) -> Vehicle:
    return Vehicle(tmp_path / "state")


@pytest.fixture
def gcs(vehicle: Vehicle) -> Gcs:
    return Gcs(vehicle, "udp:127.0.0.1:14550")


@pytest.fixture
def stored(vehicle: Vehicle, gcs: Gcs) -> tuple[MissionItem, ...]:
    """The tank test, uploaded, as the mission every error case must leave in place."""
    assert gcs.upload(TANK_TEST).type == m.MAV_MISSION_ACCEPTED
    vehicle.replaced.clear()
    return TANK_TEST


# --- upload and download ---------------------------------------------------------------------


def test_upload_requests_each_item_and_acks_with_the_mission_id(vehicle: Vehicle, gcs: Gcs) -> None:
    replies = gcs.count(len(TANK_TEST))
    for seq, item in enumerate(TANK_TEST):
        request = only(replies, "MISSION_REQUEST_INT")
        assert (request.seq, request.mission_type) == (seq, MISSION)
        assert (request.target_system, request.target_component) == (255, 190)
        assert request.get_srcSystem() == SYSID
        assert vehicle.server.items == ()  # nothing replaced until the whole upload is in
        replies = gcs.item(item)
    ack = only(replies, "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (m.MAV_MISSION_ACCEPTED, MISSION)
    assert messages.plan_id(ack) == mission_id(TANK_TEST) != 0
    assert vehicle.server.items == TANK_TEST
    assert vehicle.replaced == [TANK_TEST]
    current = only(replies, "MISSION_CURRENT")  # the current item changed: broadcast
    assert messages.plan_id(current) == mission_id(TANK_TEST)
    assert current.total == len(TANK_TEST) - 1  # home is not counted
    assert MissionStore(vehicle.state_dir).load(MAX_DEPTH_M) == TANK_TEST  # survives restart


def test_download_returns_the_upload_verbatim_with_the_same_id(stored: tuple, gcs: Gcs) -> None:
    items, ident = gcs.download()
    assert items == stored
    assert ident == mission_id(stored)


def test_deprecated_mission_request_is_answered_with_mission_item_int(
    stored: tuple, gcs: Gcs
) -> None:
    gcs.request_list()
    reply = only(gcs.request(1), "MISSION_ITEM_INT")
    assert (reply.seq, reply.z, reply.frame) == (1, stored[1].z, stored[1].frame)


def test_deprecated_mission_item_is_accepted_with_degrees_converted(
    vehicle: Vehicle, gcs: Gcs
) -> None:
    items = (replace(TANK_TEST[0], x=-353632620, y=1491652370), *TANK_TEST[1:])
    replies = gcs.count(len(items))
    for item in items:
        replies = gcs.float_item(item, item.x / 1e7, item.y / 1e7)
    assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    home = vehicle.server.items[0]
    float32_resolution_deg = 4e-6  # float32 carries about 7 digits
    assert home.x == pytest.approx(-353632620, abs=float32_resolution_deg * 1e7)
    assert home.y == pytest.approx(1491652370, abs=2 * float32_resolution_deg * 1e7)
    assert vehicle.server.items[1:] == items[1:]


def test_a_mission_without_home_as_qgc_sends_it_is_accepted(vehicle: Vehicle, gcs: Gcs) -> None:
    plan = load_mission(ROOT / "configs" / "missions" / "tank_test.plan")
    assert gcs.upload(plan).type == m.MAV_MISSION_ACCEPTED
    assert [sp.depth_m for sp in m.setpoints(vehicle.server.items)] == [1.0, 3.0, 2.0]


def test_count_zero_clears_the_mission(vehicle: Vehicle, gcs: Gcs, stored: tuple) -> None:
    ack = only(gcs.count(0), "MISSION_ACK")
    assert (ack.type, messages.plan_id(ack)) == (m.MAV_MISSION_ACCEPTED, 0)
    assert vehicle.unchanged(())
    assert vehicle.replaced == [()]


def test_clear_all_clears_and_answers_with_its_mission_type(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    ack = only(gcs.clear(ALL), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (m.MAV_MISSION_ACCEPTED, ALL)
    assert vehicle.unchanged(())
    gcs.upload(TANK_TEST)
    assert only(gcs.clear(), "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    assert vehicle.unchanged(())


# --- every bad item: its own result, and the stored mission untouched -------------------------


@pytest.mark.parametrize(
    ("change", "result"),
    [
        ({"command": 22}, m.MAV_MISSION_UNSUPPORTED),
        ({"frame": 1}, m.MAV_MISSION_UNSUPPORTED_FRAME),
        ({"frame": m.MAV_FRAME_GLOBAL}, m.MAV_MISSION_UNSUPPORTED_FRAME),
        ({"z": -(MAX_DEPTH_M + 0.5)}, m.MAV_MISSION_INVALID_PARAM7),
        ({"z": 0.5}, m.MAV_MISSION_INVALID_PARAM7),
        ({"z": math.nan}, m.MAV_MISSION_INVALID_PARAM7),
        ({"z": -math.inf}, m.MAV_MISSION_INVALID_PARAM7),
        ({"param1": math.nan}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param1": math.inf}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param1": -1.0}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param2": -0.2}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param2": math.nan}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param3": math.inf}, m.MAV_MISSION_INVALID_PARAM3),
        ({"param4": -math.inf}, m.MAV_MISSION_INVALID_PARAM4),
    ],
)
def test_a_bad_item_is_rejected_with_its_result_and_changes_nothing(
    vehicle: Vehicle, gcs: Gcs, stored: tuple, change: dict[str, float], result: int
) -> None:
    bad = (*OTHER[:2], replace(OTHER[2], **change), OTHER[3])
    ack = gcs.upload(bad)
    assert (ack.type, ack.mission_type) == (result, MISSION)
    assert said(gcs.inbox).startswith("Mission rejected: item 2")
    assert vehicle.unchanged(stored)
    assert vehicle.replaced == []
    assert not vehicle.server.upload_in_progress
    assert gcs.item(bad[3]) == []  # the upload is over: a late item is ignored


@pytest.mark.parametrize(
    ("change", "result"),
    [
        ({"command": 21}, m.MAV_MISSION_UNSUPPORTED),  # MAV_CMD_NAV_LAND as "home"
        ({"command": 0}, m.MAV_MISSION_UNSUPPORTED),
        ({"param1": math.nan}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param2": math.inf}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param3": math.nan}, m.MAV_MISSION_INVALID_PARAM3),
        ({"param4": -math.inf}, m.MAV_MISSION_INVALID_PARAM4),
        ({"z": math.inf}, m.MAV_MISSION_INVALID_PARAM7),
    ],
)
def test_a_home_item_is_a_waypoint_with_finite_params_or_rejected(
    vehicle: Vehicle, gcs: Gcs, stored: tuple, change: dict[str, float], result: int
) -> None:
    """Item 0 in frame 0 is home as MAVProxy and Mission Planner send it: NAV_WAYPOINT, params
    0; it is never flown, so anything else in it is an error, not a default."""
    bad = (replace(TANK_TEST[0], **change), *TANK_TEST[1:])
    ack = gcs.upload(bad)
    assert (ack.type, ack.mission_type) == (result, MISSION)
    assert said(gcs.inbox).startswith("Mission rejected: item 0")
    assert vehicle.unchanged(stored)


@pytest.mark.parametrize(
    ("x", "y", "result"),
    [
        (math.nan, 0.0, m.MAV_MISSION_INVALID_PARAM5_X),
        (math.inf, 0.0, m.MAV_MISSION_INVALID_PARAM5_X),
        (0.0, math.nan, m.MAV_MISSION_INVALID_PARAM6_Y),
        (0.0, -math.inf, m.MAV_MISSION_INVALID_PARAM6_Y),
        (0.0, 1e30, m.MAV_MISSION_INVALID_PARAM6_Y),
    ],
)
def test_a_float_item_with_non_finite_lat_lon_is_rejected(
    vehicle: Vehicle, gcs: Gcs, stored: tuple, x: float, y: float, result: int
) -> None:
    gcs.count(len(OTHER))
    assert only(gcs.float_item(OTHER[0], x, y), "MISSION_ACK").type == result
    assert vehicle.unchanged(stored)


def test_too_many_items_is_no_space(vehicle: Vehicle, gcs: Gcs, stored: tuple) -> None:
    replies = gcs.count(m.MAX_ITEMS + 1)
    assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_NO_SPACE
    assert "MISSION_REQUEST_INT" not in kinds(replies)
    assert vehicle.unchanged(stored)


def test_an_item_beyond_the_count_is_invalid_sequence(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    gcs.count(2)
    gcs.item(OTHER[0])
    ack = only(gcs.item(OTHER[3]), "MISSION_ACK")
    assert ack.type == m.MAV_MISSION_INVALID_SEQUENCE
    assert vehicle.unchanged(stored)


def test_home_anywhere_but_item_zero_is_an_unsupported_frame(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    bad = (OTHER[0], replace(TANK_TEST[0], seq=1))
    assert gcs.upload(bad).type == m.MAV_MISSION_UNSUPPORTED_FRAME
    assert vehicle.unchanged(stored)


# --- the vehicle's refusals -------------------------------------------------------------------


def test_upload_refused_while_flying_is_denied_with_the_reason(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    vehicle.refusal = "AUTO mission in progress"
    replies = gcs.count(len(OTHER))
    assert kinds(replies) == ["MISSION_ACK", "STATUSTEXT"]
    assert replies[0].type == m.MAV_MISSION_DENIED
    assert replies[1].text == "Mission denied: AUTO mission in progress"
    assert only(gcs.clear(), "MISSION_ACK").type == m.MAV_MISSION_DENIED
    assert only(gcs.count(0), "MISSION_ACK").type == m.MAV_MISSION_DENIED
    assert vehicle.unchanged(stored)


def test_a_refusal_that_arises_during_an_upload_denies_it_at_the_end(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    gcs.count(len(OTHER))
    for item in OTHER[:-1]:
        gcs.item(item)
    vehicle.refusal = "AUTO started"
    assert only(gcs.item(OTHER[-1]), "MISSION_ACK").type == m.MAV_MISSION_DENIED
    assert vehicle.unchanged(stored)


def test_a_storage_failure_is_mission_error_and_keeps_the_old_mission(
    vehicle: Vehicle, gcs: Gcs, stored: tuple, monkeypatch: pytest.MonkeyPatch
) -> None:
    def disk_full(*args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("autopilot.files.os.replace", disk_full)
    assert gcs.upload(OTHER).type == m.MAV_MISSION_ERROR
    monkeypatch.undo()
    assert vehicle.unchanged(stored)
    assert vehicle.replaced == []


# --- timeouts and retries, driven by now_s ----------------------------------------------------


def test_a_missing_item_is_re_requested_every_250_ms_then_the_upload_is_cancelled(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    gcs.count(len(OTHER))
    gcs.item(OTHER[0])  # at t = 0: request for item 1 goes out
    gcs.inbox.clear()
    vehicle.poll(ITEM_TIMEOUT_S - 0.01)
    assert gcs.inbox == []
    for retry in range(1, MAX_RETRIES + 1):
        vehicle.poll(retry * ITEM_TIMEOUT_S)
        assert [(x.get_type(), x.seq) for x in gcs.inbox] == [("MISSION_REQUEST_INT", 1)]
        gcs.inbox.clear()
        vehicle.poll(retry * ITEM_TIMEOUT_S + HALF_ITEM_TIMEOUT_S)
        assert gcs.inbox == []
    vehicle.poll((MAX_RETRIES + 1) * ITEM_TIMEOUT_S)
    assert pytest.approx((MAX_RETRIES + 1) * ITEM_TIMEOUT_S) == DEFAULT_TIMEOUT_S
    ack = only(gcs.inbox, "MISSION_ACK")
    assert ack.type == m.MAV_MISSION_OPERATION_CANCELLED
    assert "timed out at item 1" in said(gcs.inbox)
    assert vehicle.unchanged(stored)
    assert gcs.item(OTHER[1]) == []
    vehicle.poll(10.0)
    assert gcs.inbox == []


def test_retries_count_per_item(vehicle: Vehicle, gcs: Gcs) -> None:
    gcs.count(len(OTHER))
    t = 0.0
    for item in OTHER:
        for _ in range(MAX_RETRIES):  # every item may need all its retries
            t += ITEM_TIMEOUT_S
            vehicle.poll(t)
        vehicle.now_s = t
        replies = gcs.item(item)
    assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    assert vehicle.server.items == OTHER


def test_an_out_of_order_item_re_requests_the_expected_one_and_a_repeat_is_ignored(
    vehicle: Vehicle, gcs: Gcs
) -> None:
    gcs.count(len(OTHER))
    gcs.item(OTHER[0])
    request = only(gcs.item(OTHER[2]), "MISSION_REQUEST_INT")  # item 2 before item 1: dropped
    assert request.seq == 1
    assert gcs.item(OTHER[0]) == []  # a repeat of the item already accepted
    for item in OTHER[1:]:
        replies = gcs.item(item)
    assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    assert vehicle.server.items == OTHER


def test_out_of_sequence_items_are_recoverable_and_use_up_no_retries(
    vehicle: Vehicle, gcs: Gcs
) -> None:
    gcs.count(len(OTHER))
    gcs.item(OTHER[0])
    for _ in range(3 * MAX_RETRIES):  # a burst of items 2 before item 1, at the same instant
        assert [(x.get_type(), x.seq) for x in gcs.item(OTHER[2])] == [("MISSION_REQUEST_INT", 1)]
    assert vehicle.server.upload_in_progress, "the spec calls them recoverable"
    for item in OTHER[1:]:
        replies = gcs.item(item)
    assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED


def test_out_of_sequence_items_do_not_keep_a_stalled_upload_alive(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    gcs.count(len(OTHER))
    gcs.item(OTHER[0])  # t = 0: the last progress
    t = 0.0
    while vehicle.server.upload_in_progress and t < 3 * DEFAULT_TIMEOUT_S:
        t += HALF_ITEM_TIMEOUT_S / 2
        vehicle.poll(t)
        vehicle.now_s = t
        gcs.item(OTHER[2])
    assert t == pytest.approx(DEFAULT_TIMEOUT_S), "abandoned on the spec's timeouts"
    assert vehicle.unchanged(stored)


def test_a_station_restarting_an_upload_it_never_answers_is_abandoned_on_the_timeout(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    """MISSION_COUNT 1000 once a second, never an item: a restart does not reset the clock."""
    t = 0.0
    answers = []
    while t < 2 * DEFAULT_TIMEOUT_S:
        vehicle.now_s = t
        answers += gcs.count(m.MAX_ITEMS)
        for step in range(1, 5):
            vehicle.poll(t + step * ITEM_TIMEOUT_S)
            answers += gcs.inbox
            gcs.inbox.clear()
        t += 1.0
    cancelled = [a for a in answers if a.get_type() == "MISSION_ACK"]
    assert cancelled and cancelled[0].type == m.MAV_MISSION_OPERATION_CANCELLED
    assert vehicle.unchanged(stored)


def test_another_station_may_take_over_an_upload_that_stalled(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    holder = Gcs(vehicle, "udp:10.0.0.66:14550", sysid=66)
    holder.count(m.MAX_ITEMS)  # t = 0, and never an item
    vehicle.now_s = ITEM_TIMEOUT_S - 0.01
    assert only(gcs.count(len(OTHER)), "MISSION_ACK").type == m.MAV_MISSION_DENIED
    vehicle.poll(ITEM_TIMEOUT_S)  # the holder is late: its request goes out again
    vehicle.now_s = ITEM_TIMEOUT_S + 0.01
    holder.inbox.clear()
    assert only(gcs.count(len(OTHER)), "MISSION_REQUEST_INT").seq == 0, "the stalled one yields"
    ack = only(holder.inbox, "MISSION_ACK")
    assert ack.type == m.MAV_MISSION_OPERATION_CANCELLED
    assert "another ground station" in said(holder.inbox)
    holder.count(m.MAX_ITEMS)  # and cannot take it back while this one makes progress
    assert only(holder.inbox, "MISSION_ACK").type == m.MAV_MISSION_DENIED
    for item in OTHER:
        replies = gcs.item(item)
    assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED


def test_a_long_reason_comes_whole_in_statustext_chunks(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    vehicle.refusal = "AUTO is flying the mission: switch to DEPTH_HOLD to change it"
    replies = gcs.count(len(OTHER))
    texts = [x for x in replies if x.get_type() == "STATUSTEXT"]
    assert len(texts) >= 2 and len({x.id for x in texts}) == 1 and texts[0].id != 0
    assert [x.chunk_seq for x in texts] == list(range(len(texts)))
    assert "".join(x.text for x in texts) == f"Mission denied: {vehicle.refusal}"


def test_a_repeat_of_the_last_item_after_the_ack_gets_the_ack_again(gcs: Gcs) -> None:
    first = gcs.upload(OTHER)
    again = only(gcs.item(OTHER[-1]), "MISSION_ACK")  # our ACK was lost on the way
    assert (again.type, messages.plan_id(again)) == (first.type, messages.plan_id(first))
    assert gcs.item(OTHER[1]) == []


def test_the_gcs_cancelling_its_upload_leaves_the_mission(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    gcs.count(len(OTHER))
    gcs.item(OTHER[0])
    assert gcs.ack(m.MAV_MISSION_OPERATION_CANCELLED) == []
    assert not vehicle.server.upload_in_progress
    vehicle.poll(5.0)
    assert gcs.inbox == []
    assert vehicle.unchanged(stored)


def test_the_same_gcs_sending_count_again_restarts_its_upload(vehicle: Vehicle, gcs: Gcs) -> None:
    gcs.count(len(OTHER))
    gcs.item(OTHER[0])
    assert only(gcs.count(2), "MISSION_REQUEST_INT").seq == 0
    assert gcs.upload(OTHER[:2]).type == m.MAV_MISSION_ACCEPTED
    assert vehicle.server.items == OTHER[:2]


# --- two ground stations ----------------------------------------------------------------------


def test_a_second_gcs_starting_an_upload_is_denied_and_the_first_carries_on(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    qgc = Gcs(vehicle, "udp:10.0.0.7:14550", sysid=255, compid=190)  # same ids, other link
    mp = Gcs(vehicle, "udp:10.0.0.8:14550", sysid=254, compid=190)
    gcs.count(len(OTHER))
    gcs.item(OTHER[0])
    gcs.inbox.clear()
    for other in (qgc, mp):
        replies = other.count(2)
        assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_DENIED
        assert "another ground station" in said(replies)
        assert only(other.clear(), "MISSION_ACK").type == m.MAV_MISSION_DENIED
        assert other.item(OTHER[1]) == []  # not its upload: ignored
        assert other.download() == (stored, mission_id(stored))  # reading is fine
    assert gcs.inbox == []
    for item in OTHER[1:]:
        replies = gcs.item(item)
    assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    assert only(mp.inbox, "MISSION_CURRENT").total == len(OTHER)  # broadcast to everyone
    assert vehicle.server.items == OTHER
    assert mp.upload(TANK_TEST).type == m.MAV_MISSION_ACCEPTED  # free again afterwards


def test_a_download_keeps_its_snapshot_while_another_gcs_uploads(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    reader = Gcs(vehicle, "tcp:10.0.0.9:5760", sysid=253)
    count = only(reader.request_list(), "MISSION_COUNT")
    assert gcs.upload(OTHER).type == m.MAV_MISSION_ACCEPTED
    got = [only(reader.request_int(seq), "MISSION_ITEM_INT").z for seq in range(count.count)]
    assert got == [item.z for item in stored]
    reader.ack()
    assert reader.download() == (OTHER, mission_id(OTHER))


def test_an_abandoned_download_expires_after_the_default_timeout(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    reader = Gcs(vehicle, "tcp:10.0.0.9:5760", sysid=253)
    reader.request_list()
    gcs.upload(OTHER)
    vehicle.poll(DEFAULT_TIMEOUT_S + 0.01)
    assert only(reader.request_int(1), "MISSION_ITEM_INT").z == OTHER[1].z


def test_a_request_beyond_the_mission_is_invalid_sequence(stored: tuple, gcs: Gcs) -> None:
    gcs.request_list()
    ack = only(gcs.request_int(len(stored)), "MISSION_ACK")
    assert ack.type == m.MAV_MISSION_INVALID_SEQUENCE


# --- fence and rally plans --------------------------------------------------------------------


@pytest.mark.parametrize("plan", [FENCE, RALLY])
def test_fence_and_rally_plans_are_empty_and_cannot_be_uploaded(
    vehicle: Vehicle, gcs: Gcs, stored: tuple, plan: int
) -> None:
    count = only(gcs.request_list(plan), "MISSION_COUNT")
    assert (count.count, count.mission_type, messages.plan_id(count)) == (0, plan, 0)
    assert only(gcs.request_int(0, plan), "MISSION_ACK").type == m.MAV_MISSION_INVALID_SEQUENCE
    ack = only(gcs.count(3, plan), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (m.MAV_MISSION_UNSUPPORTED, plan)
    ack = only(gcs.count(0, plan), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (m.MAV_MISSION_ACCEPTED, plan)
    ack = only(gcs.clear(plan), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (m.MAV_MISSION_ACCEPTED, plan)
    assert vehicle.unchanged(stored)


def test_an_unknown_mission_type_is_unsupported(vehicle: Vehicle, gcs: Gcs, stored: tuple) -> None:
    for replies in (gcs.request_list(7), gcs.count(1, 7), gcs.clear(7), gcs.request_int(0, 7)):
        assert only(replies, "MISSION_ACK").type == m.MAV_MISSION_UNSUPPORTED
    assert vehicle.unchanged(stored)


def test_fence_items_during_a_mission_upload_are_ignored(vehicle: Vehicle, gcs: Gcs) -> None:
    gcs.count(len(OTHER))
    assert gcs.item(OTHER[0], plan=FENCE) == []
    assert gcs.upload(OTHER).type == m.MAV_MISSION_ACCEPTED


# --- the current item -------------------------------------------------------------------------


def test_mission_set_current_moves_the_sequencer_and_broadcasts_mission_current(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    other = Gcs(vehicle, "udp:10.0.0.8:14550", sysid=254)
    replies = gcs.send(common.MAVLink_mission_set_current_message(SYSID, 0, 2))
    assert vehicle.set_current_calls == [2]
    current = only(replies, "MISSION_CURRENT")
    assert (current.seq, current.total, current.mission_state) == (2, 3, m.MISSION_STATE_ACTIVE)
    assert current.mission_mode == MISSION_MODE_IN_MISSION
    assert messages.plan_id(current) == mission_id(stored)
    assert only(other.inbox, "MISSION_CURRENT").seq == 2
    for bad in (0, len(stored)):  # home, and one past the end
        other.inbox.clear()
        replies = gcs.send(common.MAVLink_mission_set_current_message(SYSID, 0, bad))
        assert kinds(replies) == ["STATUSTEXT"]
        assert kinds(other.inbox) == ["STATUSTEXT"]  # broadcast, as the spec says
    assert vehicle.set_current_calls == [2]


@pytest.mark.parametrize(
    ("param1", "param2", "result", "calls"),
    [
        (3.0, 0.0, MAV_RESULT_ACCEPTED, [3]),
        (1.0, 1.0, MAV_RESULT_ACCEPTED, [1]),
        (-1.0, 1.0, MAV_RESULT_ACCEPTED, [2]),  # keep the current item (2), reset
        (4.0, 0.0, MAV_RESULT_FAILED, []),
        (0.0, 0.0, MAV_RESULT_FAILED, []),
        (1.5, 0.0, MAV_RESULT_DENIED, []),
        (math.nan, 0.0, MAV_RESULT_DENIED, []),
        (1.0, 2.0, MAV_RESULT_DENIED, []),
    ],
)
def test_do_set_mission_current_command(
    vehicle: Vehicle, stored: tuple, param1: float, param2: float, result: int, calls: list[int]
) -> None:
    vehicle.status = CurrentStatus(2, m.MISSION_STATE_PAUSED)
    got, out = vehicle.set_current_command(param1, param2)
    assert (got, vehicle.set_current_calls) == (result, calls)
    assert [(msg.get_type(), peer) for msg, peer in out] == [
        ("MISSION_CURRENT" if result == MAV_RESULT_ACCEPTED else "STATUSTEXT", BROADCAST)
    ]


def test_set_current_refused_by_the_sequencer_is_denied(vehicle: Vehicle, stored: tuple) -> None:
    vehicle.accept_set_current = False
    result, out = vehicle.set_current_command(2.0, 0.0)
    assert result == MAV_RESULT_DENIED
    assert out[0][0].get_type() == "STATUSTEXT"


def test_mission_current_reports_no_mission_as_the_spec_says(vehicle: Vehicle, gcs: Gcs) -> None:
    gcs.inbox.clear()
    vehicle.deliver([(vehicle.server.mission_current(vehicle.status), BROADCAST)])
    current = only(gcs.inbox, "MISSION_CURRENT")
    assert (current.total, current.mission_state) == (NO_MISSION_TOTAL, m.MISSION_STATE_NO_MISSION)
    assert messages.plan_id(current) == 0
    gcs.upload((TANK_TEST[0],))  # home alone is no mission to fly
    assert only(gcs.inbox, "MISSION_CURRENT").total == NO_MISSION_TOTAL


# --- addressing -------------------------------------------------------------------------------


def test_messages_for_another_vehicle_or_our_own_echo_are_ignored(
    vehicle: Vehicle, gcs: Gcs, stored: tuple
) -> None:
    assert gcs.send(common.MAVLink_mission_count_message(SYSID + 1, 0, 0, MISSION)) == []
    assert gcs.send(common.MAVLink_mission_clear_all_message(SYSID, COMPID + 5, MISSION)) == []
    echo = Gcs(vehicle, "router", sysid=SYSID, compid=COMPID)
    assert echo.clear() == []
    assert gcs.send(common.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)) == []
    assert only(gcs.count(0, compid=COMPID), "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED


# --- the message builders ---------------------------------------------------------------------


def test_plan_ids_sit_where_the_spec_puts_them_on_the_wire() -> None:
    """Offsets of the spec's generated C structs: MISSION_ACK 4, MISSION_COUNT 5, CURRENT 6."""
    tx = common.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
    cases = [
        (messages.mission_ack(255, 190, 0, MISSION, 0x01020304), 4),
        (messages.mission_count(255, 190, 3, MISSION, 0x01020304), 5),
        (messages.mission_current(1, 3, m.MISSION_STATE_ACTIVE, 1, 0x01020304), 6),
    ]
    for msg, offset in cases:
        frame = msg.pack(tx)
        payload = frame[10 : 10 + frame[1]]
        assert payload[offset : offset + 4] == bytes([4, 3, 2, 1])
        assert len(payload) == offset + 4


def test_mission_item_reached_round_trips() -> None:
    tx = common.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
    (got,) = common.MAVLink(None).parse_buffer(messages.mission_item_reached(3).pack(tx))
    assert (got.get_type(), got.seq) == ("MISSION_ITEM_REACHED", 3)
