"""The ground-station protocols with the real MAVProxy against the daemon and the lockstep SITL.

``wp load`` of the shipped .waypoints file is accepted and ``wp save`` reads back the same
items; ``param set`` of r_w changes the running controller; arming and a mode change work;
then the mission flies to completion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from autopilot.runlog import read_run_log
from autopilot_tools.ground.missionfile.wpl import load_waypoints
from autopilot_tools.processes import running_daemon, running_sitl, stop_cleanly
from tests.support import ROOT
from tests.support.mavproxy import MAVProxy, free_udp_port

WAYPOINTS = ROOT / "configs" / "missions" / "tank_test.waypoints"
BOUND_TOL_N = 1e-9


def test_mavproxy_loads_tunes_arms_and_flies_the_tank_test(tmp_path: Path) -> None:
    gcs_port = free_udp_port()
    saved = tmp_path / "saved.waypoints"
    # MAVProxy first, so that it is listening before the autopilot's first STATUSTEXT.
    mavproxy = MAVProxy(gcs_port, tmp_path / "mavproxy.log")
    try:
        with (
            running_sitl(tmp_path) as (sitl, board_port),
            running_daemon(board_port, gcs_port, tmp_path) as daemon,
        ):
            mavproxy.expect(r"online system 1", 30.0)
            mavproxy.expect(r"AP: surface pressure", 30.0)
            mavproxy.parameters_held()  # MAVProxy fetches them itself
            mark = mavproxy.send(f"wp load {WAYPOINTS}")
            mavproxy.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", since=mark)
            mark = mavproxy.send(f"wp save {saved}")
            mavproxy.expect(r"Saved 4 waypoints", since=mark)
            mark = mavproxy.send("param set MPC_RW 2.0")
            mavproxy.expect(r"AP: set MPC_RW=2", since=mark)
            mark = mavproxy.send("param show MPC_RW")
            mavproxy.expect(r"MPC_RW\s+2\.0", since=mark)
            mark = mavproxy.send("param set MPC_NC 500")  # out of range: refused with a reason
            mavproxy.expect(r"AP: refused MPC_NC: 500 outside", since=mark)
            mavproxy.expect(r"Failed to set MPC_NC", since=mark)  # MAVProxy saw the old value back
            mark = mavproxy.send("arm throttle")
            mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=mark)
            mark = mavproxy.send("mode ALT_HOLD")
            mavproxy.expect(r"DO_SET_MODE: ACCEPTED", since=mark)
            mavproxy.expect(r"Mode ALT_HOLD", since=mark)
            mark = mavproxy.send("mode AUTO")
            mavproxy.expect(r"DO_SET_MODE: ACCEPTED", since=mark)
            for seq in (1, 2, 3):
                mavproxy.expect(rf"AP: reached item {seq}:", 60.0, since=mark)
            mavproxy.expect(r"AP: mission complete", 30.0, since=mark)
            mark = mavproxy.send("disarm")
            mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=mark)
            stop_cleanly(daemon)
            stop_cleanly(sitl)
    finally:
        mavproxy.close()
    assert load_waypoints(saved) == load_waypoints(WAYPOINTS), (
        "wp save reads back what wp load sent"
    )
    samples = list(read_run_log(sorted((tmp_path / "logs").glob("run-*.csv"))[-1]))
    labels = [s.tuning for s in samples]
    assert any("r_w=0.5" in label for label in labels) and "r_w=2 " in labels[-1]
    changed = next(i for i, label in enumerate(labels) if "r_w=2 " in label)
    step_s = samples[changed].t_s - samples[changed - 1].t_s
    assert abs(step_s - 0.1) < 1e-6, "the new controller took over at the next sample, none missed"
    flown = [s for s in samples if s.mission_seq >= 0 and s.mode == "AUTO"]
    assert all("r_w=2 " in s.tuning for s in flown), "the mission flew the tuned controller"
    assert flown[0].mission_seq == 1 and flown[-1].mission_seq == 3, "home (0) not flown"
    u = np.array([[s.u_front_n, s.u_rear_n] for s in flown])
    assert np.all(u >= 0.7 - BOUND_TOL_N) and np.all(u <= 10.0 + BOUND_TOL_N)
