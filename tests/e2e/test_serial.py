"""The serial vehicle link (``serial:/dev/…:BAUD``) over a pseudo-terminal null modem.

The lockstep SITL opens one end (its link is the same Link class), the daemon the other, and
``tests/support/nullmodem.py`` is the cable between: control samples flow over a real tty line set
up by pyserial. Pulling the cable (stopping the null modem) is reported and failsafed, not a crash;
plugging it back in (the same link names, new terminals) and the samples flow again."""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from autopilot.errors import LinkError
from autopilot.linkurl import parse_url
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.processes import Process, running_daemon, sitl_args
from tests.support.flight import READY_TIMEOUT_S, Flight
from tests.support.nullmodem import BAUD, SITL_READY, Cable

SAMPLE_S = 0.1
STAMP_TOL_S = 1e-6
FLOWN_MS = 20_000
"""Simulated time to fly over the line before judging it."""
SITL_TIMING = re.compile(r"(\d+) lockstep timeouts(?: \(first at t=([\d.]+) s\))?")


def test_serial_urls() -> None:
    url = parse_url("serial:/dev/ttyUSB0:115200")
    assert (url.kind, url.device, url.baud) == ("serial", "/dev/ttyUSB0", 115200)
    assert str(url) == "serial:/dev/ttyUSB0:115200"
    for bad in ("serial:ttyUSB0:115200", "serial:/dev/ttyUSB0", "serial:/dev/ttyUSB0:0"):
        with pytest.raises(LinkError):
            parse_url(bad)


@contextmanager
def serial_flight(tmp_path: Path) -> Iterator[tuple[Flight, Cable]]:
    board, autopilot = tmp_path / "board-tty", tmp_path / "autopilot-tty"
    cable = Cable(tmp_path, board, autopilot)
    cable.plug()
    gcs = GroundStation()
    sitl = Process(sitl_args("--link", f"serial:{board}:{BAUD}"), tmp_path / "sitl.log")
    try:
        assert SITL_READY.search(sitl.read_line()), sitl.log()
        sitl.drain_stdout()
        vehicle = ("--vehicle", f"serial:{autopilot}:{BAUD}")
        with running_daemon(1, gcs.port, tmp_path, *vehicle) as daemon:
            f = Flight(sitl, daemon, gcs, tmp_path, sitl_port=0)  # on serial, not UDP
            gcs.wait_heartbeat(READY_TIMEOUT_S)
            f.wait_status(mavlink2.MAV_STATE_STANDBY)
            yield f, cable
    finally:
        sitl.stop()
        cable.pull()
        gcs.close()


def wait_board_time(f: Flight, after_ms: int) -> int:
    """Board time as the daemon reports it, once past ``after_ms``."""
    msg = f.gcs.wait(
        "GLOBAL_POSITION_INT", READY_TIMEOUT_S * 2, lambda m: m.time_boot_ms > after_ms
    )
    assert msg is not None, f"board time stuck before {after_ms} ms; log:\n{f.daemon.log()}"
    return int(msg.time_boot_ms)


def test_control_samples_flow_over_a_serial_line(tmp_path: Path) -> None:
    with serial_flight(tmp_path) as (f, _):
        wait_board_time(f, FLOWN_MS)
        assert f.gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert f.gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        f.stop()
    assert "Traceback" not in f.daemon.log()
    stamps = np.array([s.t_s for s in f.run_log()])
    assert stamps[-1] * 1000 >= FLOWN_MS
    np.testing.assert_allclose(np.diff(stamps), SAMPLE_S, atol=STAMP_TOL_S)
    timing = SITL_TIMING.search(f.sitl.log())
    assert timing is not None
    assert timing.group(2) is None or float(timing.group(2)) > stamps[-1]


def test_an_unplugged_board_is_reported_and_comes_back(tmp_path: Path) -> None:
    with serial_flight(tmp_path) as (f, cable):
        before = wait_board_time(f, 1000)
        cable.pull()
        f.wait_text("no board data")
        assert f.daemon.proc.poll() is None, "still running"
        cable.plug()
        wait_board_time(f, before + 2000)
        f.daemon.stop()
    log = f.daemon.log()
    assert re.search(r"vehicle link: \S+ lost \(", log), log
    assert log.count(f"open at {BAUD} baud") >= 2, "reopened when it came back"
    assert "Traceback" not in log
