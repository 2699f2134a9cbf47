"""MAVLink FTP with the real MAVProxy, against the daemon and the SITL.

MAVProxy asks for the parameters over FTP (``@PARAM/param.pck``) before PARAM_REQUEST_LIST; it
must get them at once, never print ``FTP: request timed out``, and see the values the parameter
protocol sends.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

from autopilot.config import load_config
from autopilot.service.params import LiveParams
from tests.conftest import CONFIG_PATH
from tests.mavproxy import MAVProxy
from tests.procs import running_daemon, running_sitl, stop_cleanly
from tests.test_mavproxy import free_udp_port

FTP_RETRY_FLOOR_S = 10.0
"""MAVProxy's FTP client retries a request ten times, at least 1 s apart before it has measured
a round trip (``mavproxy_ftp.py``, ``retry_timeout``): a fetch that waits for its FTP to time
out has its parameters this long after connecting at the earliest."""
FTP_TIMEOUT = "FTP: request timed out"
PARAM_LINE = re.compile(r"([A-Z][A-Z0-9_]{0,15})\s+(\S+)\s*$")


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
    count = len(LiveParams(load_config(CONFIG_PATH), None, lambda *_: None).server.names)
    gcs_port = free_udp_port()
    mavproxy = MAVProxy(gcs_port, tmp_path / "mavproxy.log")
    try:
        with (
            running_sitl(tmp_path) as (sitl, board_port),
            running_daemon(board_port, gcs_port, tmp_path) as daemon,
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
    finally:
        mavproxy.close()
    assert len(over_ftp) == count
    assert over_ftp == listed, "param.pck carries what PARAM_REQUEST_LIST sends"
    assert not any(FTP_TIMEOUT in line for line in mavproxy.transcript)
