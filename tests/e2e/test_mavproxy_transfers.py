"""MAVLink FTP and the log protocol with the real MAVProxy, against the daemon and the SITL.

MAVProxy asks for the parameters over FTP (``@PARAM/param.pck``) before PARAM_REQUEST_LIST; it
must get them at once, never print ``FTP: request timed out``, and see the values the parameter
protocol sends. Its ``log list``, ``log download`` and ``log erase`` recover a dive's run log
byte for byte and never touch the files being written; a large download leaves no control
sample behind. MAVProxy is started once the daemon sends
(:func:`tests.mavproxy.mavproxy_beside`), as a ground station connecting to a running vehicle.
"""

from __future__ import annotations

import contextlib
import os
import re
import time
from pathlib import Path

import numpy as np

from autopilot.config import load_config
from autopilot.core.vehicle.params import ParamTable
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.runlog import read_run_log
from autopilot_tools.processes import running_daemon, running_sitl, stop_cleanly
from tests.support import CONFIG_PATH
from tests.support.mavproxy import MAVProxy, free_udp_port, mavproxy_beside
from tests.support.tlogs import tlog_records

DIVE = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0.0\t0.0\t0.0\t0.0\t0.0\t0.0\t0.0\t1\n"
    "1\t0\t3\t16\t5.0\t0.2\t0.0\t0.0\t0.0\t0.0\t-3.0\t1\n"
)
"""A short dive as MAVProxy saves missions: down to 3 m, 5 s there (the tank test's format)."""
FTP_RETRY_FLOOR_S = 10.0
"""MAVProxy's FTP client retries a request ten times, at least 1 s apart before it has measured
a round trip (``mavproxy_ftp.py``, ``retry_timeout``): a fetch that waits for its FTP to time
out has its parameters this long after connecting at the earliest."""
FTP_TIMEOUT = "FTP: request timed out"
LOG_REQUEST_DATA_ID = mavlink2.MAVLINK_MSG_ID_LOG_REQUEST_DATA
LOG_DATA_ID = mavlink2.MAVLINK_MSG_ID_LOG_DATA
PARAM_LINE = re.compile(
    r"([A-Z][A-Z0-9_]{0,15})\s+([-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|nan|inf))(?:[A-Z_]+> ?)?\s*$"
)
"""A ``param show`` line: name and value, and MAVProxy's prompt where it printed it on the
same line (``STABILIZE>``)."""
LOG_LINE = re.compile(r"Log (\d+)\s+numLogs (\d+) lastLog (\d+) size (\d+)")
BIG_LOG_BYTES = 2_000_000
"""A tlog of two minutes' flying: a download of some 11 s at the service's rate."""
SAMPLE_S = 0.1
STAMP_TOL_S = 1e-6
LOCKSTEP_TIMEOUTS = re.compile(r"(\d+) lockstep timeouts")
DIVE_DEPTH_M = 2.5
"""A run log deeper than this recorded the dive to 3 m."""


def shown(mavproxy: MAVProxy) -> dict[str, float]:
    """Every parameter MAVProxy holds, as ``param show *`` prints it."""
    mark = mavproxy.send("param show *")
    mavproxy.send("param status")
    mavproxy.expect(r"Have \d+/\d+ params", since=mark)
    values = {}
    for line in mavproxy.transcript[mark:]:
        match = PARAM_LINE.search(line)
        if match is not None and not line.startswith("Have "):
            values[match.group(1)] = float(match.group(2))
    return values


def test_mavproxy_fetches_the_parameters_over_ftp_at_once(tmp_path: Path) -> None:
    count = len(ParamTable(load_config(CONFIG_PATH)).defs)
    gcs_port = free_udp_port()
    with (
        running_sitl(tmp_path) as (sitl, board_port),
        running_daemon(board_port, gcs_port, tmp_path) as daemon,
        mavproxy_beside(gcs_port, tmp_path / "mavproxy.log") as mavproxy,
    ):
        mavproxy.expect(r"online system 1", 30.0)
        online = time.monotonic()
        assert mavproxy.parameters_held() == count
        fetched_s = time.monotonic() - online
        assert fetched_s < FTP_RETRY_FLOOR_S, f"{fetched_s:.2f} s: as slow as a timeout"
        mavproxy.expect(rf"Received {count} parameters \(ftp\)")
        over_ftp = shown(mavproxy)
        mavproxy.send("set param_ftp 0")
        mark = mavproxy.send("param fetch")
        mavproxy.expect(rf"Received {count} parameters\s*$", 30.0, since=mark)
        listed = shown(mavproxy)
        stop_cleanly(daemon)
        stop_cleanly(sitl)
    assert len(over_ftp) == count
    assert over_ftp == listed, "param.pck carries what PARAM_REQUEST_LIST sends"
    assert not any(FTP_TIMEOUT in line for line in mavproxy.printed())


def listed(mavproxy: MAVProxy, count: int) -> dict[int, int]:
    """``log list``: log id → size, once MAVProxy has printed all ``count``."""
    mark = mavproxy.send("log list")
    mavproxy.expect(rf"Log {count}\s+numLogs {count} ", since=mark)
    sizes = {}
    for line in mavproxy.transcript[mark:]:
        if (match := LOG_LINE.search(line)) is not None:
            assert int(match.group(2)) == int(match.group(3)) == count, line
            sizes[int(match.group(1))] = int(match.group(4))
    return sizes


def download(mavproxy: MAVProxy, log_id: int, path: Path) -> bytes:
    mark = mavproxy.send(f"log download {log_id} {path}")
    mavproxy.expect(rf"Finished downloading {re.escape(str(path))}", 120.0, since=mark)
    return path.read_bytes()


def dive(mavproxy: MAVProxy, mission: Path) -> None:
    mission.write_text(DIVE)
    mark = mavproxy.send(f"wp load {mission}")
    mavproxy.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", since=mark)
    mark = mavproxy.send("arm throttle")
    mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=mark)
    mark = mavproxy.send("mode AUTO")
    mavproxy.expect(r"AP: mission complete", 120.0, since=mark)
    mark = mavproxy.send("disarm")
    mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=mark)


def test_mavproxy_lists_downloads_and_erases_a_dives_logs(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    gcs_port = free_udp_port()
    with running_sitl(tmp_path) as (sitl, board_port), contextlib.ExitStack() as stack:
        first = stack.enter_context(running_daemon(board_port, gcs_port, tmp_path))
        mavproxy = stack.enter_context(mavproxy_beside(gcs_port, tmp_path / "mavproxy.log"))
        mavproxy.expect(r"online system 1", 30.0)
        mavproxy.parameters_held()
        dive(mavproxy, tmp_path / "dive.waypoints")
        stop_cleanly(first)
        dived, dived_tlog = sorted(logs.glob("run-*.csv"))[0], sorted(logs.glob("*.tlog"))[0]
        mark = len(mavproxy.printed())
        # A fresh state directory: the new daemon calibrates the surface again and says so,
        # which is how MAVProxy learns where it is (and the test, that it is up).
        fresh = ("--state-dir", str(tmp_path / "state-2"))
        with running_daemon(board_port, gcs_port, tmp_path, *fresh) as second:
            mavproxy.expect(r"AP: surface pressure", 30.0, since=mark)
            sizes = listed(mavproxy, 4)
            assert sizes[1] == dived.stat().st_size and sizes[2] == dived_tlog.stat().st_size
            got = download(mavproxy, 1, tmp_path / "dive.csv")
            assert got == dived.read_bytes(), "the dive's run log, byte for byte"
            now = sorted(logs.glob("run-*.csv"))[1]
            sizes = listed(mavproxy, 4)  # the run log being written, as far as it is now
            got_now = download(mavproxy, 3, tmp_path / "now.csv")
            assert len(got_now) == sizes[3] and got_now == now.read_bytes()[: sizes[3]]
            mark = mavproxy.send("log erase")
            mavproxy.expect(rf"AP: logs erased: 2; kept 2 being written: {now.name}", since=mark)
            now_tlog = logs / now.name.replace("run-", "flight-").replace(".csv", ".tlog")
            assert sorted(logs.iterdir()) == sorted([now, now_tlog])
            assert list(listed(mavproxy, 2)) == [1, 2]
            stop_cleanly(second)
        stop_cleanly(sitl)
    assert max(s.depth_m for s in read_run_log(tmp_path / "dive.csv")) > DIVE_DEPTH_M
    ids = [int.from_bytes(frame[7:10], "little") for _, frame in tlog_records(now_tlog)]
    assert LOG_REQUEST_DATA_ID in ids and LOG_DATA_ID not in ids, "the files are not copied in"
    assert not any(FTP_TIMEOUT in line for line in mavproxy.printed())


def test_a_large_download_leaves_no_board_sample_unanswered(tmp_path: Path) -> None:
    """The lockstep board, armed: while a large log goes out, the board never waits out a
    command (every sample answered within its lockstep timeout, the loop never held up by the
    transfer) and the run log has every sample. Lateness in wall time under load is the
    bench's (``autopilot-bench --section load``), not a test's: on a shared machine it is the
    scheduler's as much as the daemon's."""
    logs = tmp_path / "logs"
    logs.mkdir()
    big = logs / "flight-20200101-000000.tlog"
    big.write_bytes(os.urandom(BIG_LOG_BYTES))
    gcs_port = free_udp_port()
    with (
        running_sitl(tmp_path) as (sitl, board_port),
        running_daemon(board_port, gcs_port, tmp_path) as daemon,
        mavproxy_beside(gcs_port, tmp_path / "mavproxy.log") as mavproxy,
    ):
        mavproxy.expect(r"online system 1", 30.0)
        mavproxy.parameters_held()
        mark = mavproxy.send("arm throttle")
        mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=mark)
        assert listed(mavproxy, 3)[1] == BIG_LOG_BYTES
        got = download(mavproxy, 1, tmp_path / "big.tlog")
        stop_cleanly(sitl)  # the board first: its count must end while the daemon answers
        stop_cleanly(daemon)
    assert got == big.read_bytes()
    timing = LOCKSTEP_TIMEOUTS.search(sitl.log())
    assert timing is not None, f"the board printed no command timing; log:\n{sitl.log()}"
    assert int(timing.group(1)) == 0, sitl.log()[-2000:]
    (run_log,) = logs.glob("run-*.csv")
    stamps = np.array([s.t_s for s in read_run_log(run_log)])
    np.testing.assert_allclose(
        np.diff(stamps), SAMPLE_S, atol=STAMP_TOL_S, err_msg="one row per sample, none missed"
    )
