"""The service as a system service: logs that cannot be written, and the systemd notify/watchdog
protocol against a real AF_UNIX datagram socket, including a stalled loop that stops the pings."""

from __future__ import annotations

import itertools
import os
import shutil
import signal
import socket
import time
from pathlib import Path

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.processes import Process, daemon_args, running_sitl, stop_cleanly
from tests.support.flight import Flight, flight

WATCHDOG_USEC = 2_000_000
"""2 s, as the shipped unit: the daemon pings every 1 s (half of it)."""
READY_TIMEOUT_S = 30.0
HEALTHY_WINDOW_S = 4.5
"""After READY: at a ping a second, four more at least."""
STALL_S = 3.0
"""Longer than WatchdogSec: systemd would have restarted a service this quiet."""


def test_an_unwritable_log_directory_keeps_the_vehicle_at_the_surface_unless_told(
    tmp_path: Path,
) -> None:
    """No run log: SYS_STATUS says so, the LOGGING failsafe refuses to arm (the vehicle does not
    dive unlogged); with FS_LOG_ENABLE disabled the operator may dive without logs, and does."""
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("a file where the log directory should be\n")
    gcs = GroundStation()
    try:
        with running_sitl(tmp_path) as (sitl, port):
            args = daemon_args(port, gcs.port, tmp_path)
            args[args.index("--log-dir") + 1] = str(blocker / "logs")
            daemon = Process(args, tmp_path / "daemon.log")
            daemon.drain_stdout()
            gcs.wait_heartbeat(30.0)
            status = gcs.wait(
                "SYS_STATUS",
                30.0,
                lambda m: not m.onboard_control_sensors_health & mavlink2.MAV_SYS_STATUS_LOGGING,
            )
            assert status is not None, "SYS_STATUS shows logging unhealthy"
            calibrated = gcs.wait(
                "STATUSTEXT", 30.0, lambda m: m.text.startswith("surface pressure")
            )
            assert calibrated is not None, "ready but for the logs"
            refused = gcs.ask(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            assert refused.result == mavlink2.MAV_RESULT_DENIED, "no dive unlogged"
            assert any("logging" in t for t in gcs.statustexts), gcs.statustexts
            assert gcs.set_param("FS_LOG_ENABLE", 0.0) == 0.0  # disabled
            assert gcs.set_mode(0) == mavlink2.MAV_RESULT_ACCEPTED  # clears the latched fault
            prearm = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
            passed = gcs.wait(
                "SYS_STATUS", 30.0, lambda m: m.onboard_control_sensors_health & prearm
            )
            assert passed is not None, "the pre-arm checks pass once told"
            assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
            assert gcs.set_mode(2) == mavlink2.MAV_RESULT_ACCEPTED
            assert (
                gcs.command(mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE, -1.0)
                == mavlink2.MAV_RESULT_ACCEPTED
            )
            reached = gcs.wait("GLOBAL_POSITION_INT", 60.0, lambda m: m.relative_alt < -800)
            assert reached is not None, "told to, the vehicle flies without its logs"
            stop_cleanly(daemon)
            assert "run log" in daemon.log() and "Traceback" not in daemon.log()
            stop_cleanly(sitl)
    finally:
        gcs.close()


def _received_for(sock: socket.socket, seconds: float) -> list[tuple[float, bytes]]:
    """Every notification for ``seconds``, each stamped when ``recv`` returned it."""
    got = []
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            data = sock.recv(4096)
        except TimeoutError:
            break
        got.append((time.monotonic(), data))  # after recv: the time it arrived, not before
    return got


def _first(sock: socket.socket, what: bytes, timeout_s: float) -> float:
    """The arrival time of the first notification carrying ``what``; others are discarded."""
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            data = sock.recv(4096)
        except TimeoutError:
            break
        if what in data:
            return time.monotonic()
    raise AssertionError(f"no {what!r} within {timeout_s} s")


def _queued(sock: socket.socket) -> list[bytes]:
    """What is waiting in the socket now, without waiting for more."""
    sock.setblocking(False)
    got = []
    try:
        while True:
            got.append(sock.recv(4096))
    except BlockingIOError:
        return got
    finally:
        sock.setblocking(True)


def test_ready_then_watchdog_pings_that_stop_when_the_loop_stalls(tmp_path: Path) -> None:
    path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    gcs = GroundStation()
    env = {"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": str(WATCHDOG_USEC)}
    try:
        with running_sitl(tmp_path, lockstep=False) as (sitl, port):
            daemon = Process(daemon_args(port, gcs.port, tmp_path), tmp_path / "daemon.log", env)
            daemon.drain_stdout()
            _first(sock, b"READY=1", READY_TIMEOUT_S)
            healthy = _received_for(sock, HEALTHY_WINDOW_S)  # from READY, not from the spawn
            pings = [t for t, d in healthy if b"WATCHDOG=1" in d]
            assert len(pings) >= 4, "pinged about every half of WatchdogSec while healthy"
            gaps = [b - a for a, b in itertools.pairwise(pings)]
            assert max(gaps) < WATCHDOG_USEC / 1e6, "systemd never goes WatchdogSec without a ping"
            daemon.proc.send_signal(signal.SIGSTOP)  # the whole loop stalls
            _, status = os.waitpid(daemon.proc.pid, os.WUNTRACED)  # returns once it is stopped
            assert os.WIFSTOPPED(status)
            _queued(sock)  # pings sent before the stop took effect
            stalled = _received_for(sock, STALL_S)
            assert not [d for _, d in stalled if b"WATCHDOG=1" in d], "a stalled loop does not ping"
            daemon.proc.send_signal(signal.SIGCONT)
            _first(sock, b"WATCHDOG=1", WATCHDOG_USEC / 1e6 + STALL_S)  # pings resume
            stop_cleanly(daemon)
            assert any(b"STOPPING=1" in d for d in _queued(sock)), "sent before it exited"
            stop_cleanly(sitl)
    finally:
        gcs.close()
        sock.close()


def _rows(f: Flight) -> int:
    """Rows in the newest run log so far (0 before its header is flushed)."""
    try:
        return len(f.run_log())
    except (AssertionError, ValueError):
        return 0


def test_log_files_deleted_in_flight_are_noticed_and_logging_starts_again(tmp_path: Path) -> None:
    """Removing the log directory in flight loses no later row silently."""
    with flight(tmp_path) as f:
        logs = tmp_path / "logs"
        assert f.gcs.wait("SYS_STATUS", 10.0, lambda m: _rows(f) > 0), "rows are being written"
        shutil.rmtree(logs)
        text = f.wait_text("log files deleted")
        assert "logging again to" in text
        runs, tlogs = sorted(logs.glob("run-*.csv")), sorted(logs.glob("flight-*.tlog"))
        assert len(runs) == 1 and len(tlogs) == 1, "both logs start again in a new directory"
        assert f.gcs.wait("SYS_STATUS", 10.0, lambda m: _rows(f) > 0) is not None
        before = _rows(f)
        grown = f.gcs.wait("SYS_STATUS", 10.0, lambda m: _rows(f) > before + 20)
        assert grown is not None, "rows go on into the new run log"
        assert grown.onboard_control_sensors_health & mavlink2.MAV_SYS_STATUS_LOGGING
        assert tlogs[0].stat().st_size > 0
        f.stop()
    assert "Traceback" not in f.daemon.log()
