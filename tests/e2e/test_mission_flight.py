"""End to end: upload, arm, start and fly the tank test with three processes."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_DENIED,
    MAV_MISSION_OPERATION_CANCELLED,
    MAX_ITEMS,
    waypoint,
)
from autopilot_tools.ground.missionfile import load_mission
from tests.support import ROOT
from tests.support.flight import Station, flight

BOUND_TOL_N = 1e-9
MISSION_TIMEOUT_S = 120.0
TANK_TEST = ROOT / "configs" / "missions" / "tank_test.yaml"


def test_tank_test_flies_to_completion_over_mavlink(tmp_path: Path) -> None:
    items = load_mission(TANK_TEST)
    with flight(tmp_path) as f:
        gcs = f.gcs
        reached: list[int] = []
        gcs.on_message = lambda m: (
            reached.append(m.seq) if m.get_type() == "MISSION_ITEM_REACHED" else None
        )
        assert gcs.upload(items) == MAV_MISSION_ACCEPTED
        assert gcs.download() == items, "the vehicle stores what was sent"
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.mission_start() == mavlink2.MAV_RESULT_ACCEPTED
        hb = gcs.wait(
            "HEARTBEAT", 5.0, lambda m: m.type == mavlink2.MAV_TYPE_SUBMARINE and m.custom_mode == 3
        )
        assert hb is not None and hb.base_mode & mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
        # While AUTO flies, a new upload is refused and the stored mission stays.
        assert gcs.upload((waypoint(0, 0.5, 1.0),)) == MAV_MISSION_DENIED
        f.wait_complete(MISSION_TIMEOUT_S)
        assert gcs.download() == items
        assert gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        f.stop()
    assert reached == [0, 1, 2], "MISSION_ITEM_REACHED for each item, in order"
    samples = f.run_log()
    flown = [s for s in samples if s.mission_seq >= 0]
    u = np.array([[s.u_front_n, s.u_rear_n] for s in flown])
    du = np.array([[s.du_front_n, s.du_rear_n] for s in flown])
    assert np.all(u >= 0.7 - BOUND_TOL_N) and np.all(u <= 10.0 + BOUND_TOL_N), (
        "(17) at every sample"
    )
    assert np.all(np.abs(du) <= 2.0 + BOUND_TOL_N), "(18) at every sample"
    references = [s.depth_ref_m for s in flown]
    sequence = [
        references[0],
        *(b for a, b in itertools.pairwise(references) if b != a),
    ]
    assert sequence == [1.0, 3.0, 2.0]
    assert [s.mission_seq for s in flown][-1] == 2
    final = [s for s in flown if s.t_s > flown[-1].t_s - 20.0]
    assert abs(np.mean([s.depth_m for s in final]) - 2.0) < 0.05, "holding the last set-point"
    # Every sample on a solved plan, but for solves that ran past the vehicle's 20 ms wall-clock
    # cap (a loaded test machine; the fallback flies them, within the limits checked above).
    assert all(s.solver_status in ("solved", "time_limit_reached") for s in flown)


def test_a_station_holding_an_upload_open_without_answering_locks_no_one_out(
    tmp_path: Path,
) -> None:
    """MISSION_COUNT 1000, re-sent, never an item: once it is late by the spec's item timeout
    (the vehicle's re-request says so), another station's upload goes ahead."""
    items = load_mission(TANK_TEST)
    with flight(tmp_path) as f:
        holder = Station(f, system_id=66)
        holder.heartbeat()
        count = mavlink2.MAVLink_mission_count_message(1, 1, MAX_ITEMS, 0)
        holder.send(count)
        first = lambda m: m.seq == 0  # noqa: E731
        assert holder.wait("MISSION_REQUEST_INT", 10.0, first) is not None
        assert holder.wait("MISSION_REQUEST_INT", 10.0, first) is not None, "re-requested: late"
        holder.send(count)  # a restart buys no time
        assert f.gcs.upload(items) == MAV_MISSION_ACCEPTED
        ack = holder.wait("MISSION_ACK", 10.0)
        assert ack is not None and ack.type == MAV_MISSION_OPERATION_CANCELLED
        assert f.gcs.download() == items
        holder.close()
        f.stop()
