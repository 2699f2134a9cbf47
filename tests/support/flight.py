"""Three real processes over UDP: the lockstep SITL, the daemon, and a pymavlink ground station."""

from __future__ import annotations

import contextlib
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.runlog import Sample, read_run_log
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.processes import Process, running_daemon, running_sitl, stop_cleanly
from tests.support import CONFIG_PATH

READY_TIMEOUT_S = 30.0


@dataclass
class Flight:
    sitl: Process
    daemon: Process
    gcs: GroundStation
    tmp_path: Path
    sitl_port: int
    """Where the board listens (UDP); a restarted daemon is pointed at it."""

    def run_log(self) -> list[Sample]:
        logs = sorted((self.tmp_path / "logs").glob("run-*.csv"))
        assert logs, f"no run log in {self.tmp_path / 'logs'}"
        return list(read_run_log(logs[-1]))

    def tlog(self) -> Path:
        logs = sorted((self.tmp_path / "logs").glob("flight-*.tlog"))
        assert logs, "no tlog"
        return logs[-1]

    def wait_status(
        self, status: int, timeout_s: float = READY_TIMEOUT_S
    ) -> mavlink2.MAVLink_heartbeat_message:
        msg = self.gcs.wait(
            "HEARTBEAT",
            timeout_s,
            lambda m: m.type == mavlink2.MAV_TYPE_SUBMARINE and m.system_status == status,
        )
        assert msg is not None, (
            f"no heartbeat with system_status {status}; daemon log:\n{self.daemon.log()}"
        )
        return msg

    def wait_prearm(self, timeout_s: float = READY_TIMEOUT_S) -> None:
        """Until SYS_STATUS says the pre-arm checks pass (the board's health reports in, the
        surface known): arming then is refused only for what changed since."""
        bit = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
        msg = self.gcs.wait(
            "SYS_STATUS", timeout_s, lambda m: m.onboard_control_sensors_health & bit
        )
        assert msg is not None, f"pre-arm checks never passed; daemon log:\n{self.daemon.log()}"

    def wait_text(self, words: str, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for text in self.gcs.statustexts:
                if words in text:
                    return text
            self.gcs.wait("STATUSTEXT", min(1.0, deadline - time.monotonic()))
        raise AssertionError(f"no STATUSTEXT with {words!r}; saw {self.gcs.statustexts}")

    def wait_complete(self, timeout_s: float) -> None:
        """Until MISSION_CURRENT reports the mission complete; else fail with the daemon's log."""
        done = self.gcs.wait(
            "MISSION_CURRENT",
            timeout_s,
            lambda m: m.mission_state == mavlink2.MISSION_STATE_COMPLETE,
        )
        assert done is not None, f"mission did not complete; daemon log:\n{self.daemon.log()}"

    def stop(self) -> None:
        stop_cleanly(self.daemon)
        stop_cleanly(self.sitl)


class Station:
    """A second ground station on its own socket, known to the daemon by its heartbeat."""

    def __init__(self, f: Flight, system_id: int = 254) -> None:
        (address,) = f.gcs.conn.clients
        self.daemon = (address[0], int(address[1]))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.encoder = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=190)
        self.decoder = mavlink2.MAVLink(None)

    def send(self, msg: Any) -> None:
        self.sock.sendto(bytes(msg.pack(self.encoder)), self.daemon)

    def heartbeat(self) -> None:
        self.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))

    def wait(self, kind: str, timeout_s: float, predicate: Any = None) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with contextlib.suppress(TimeoutError):
                data = self.sock.recv(65536)
                for msg in self.decoder.parse_buffer(data) or []:
                    if msg.get_type() == kind and (predicate is None or predicate(msg)):
                        return msg
        return None

    def close(self) -> None:
        self.sock.close()


@contextmanager
def flight(
    tmp_path: Path,
    sitl_extra: tuple[str, ...] = (),
    daemon_extra: tuple[str, ...] = (),
    config: Path = CONFIG_PATH,
    ready: bool = True,
    lockstep: bool = True,
    daemon_env: dict[str, str] | None = None,
    memory_capped: bool = False,
) -> Iterator[Flight]:
    gcs = GroundStation()
    sitl_args = ("--config", str(config), *sitl_extra)
    try:
        with (
            running_sitl(tmp_path, *sitl_args, lockstep=lockstep) as (sitl, port),
            running_daemon(
                port,
                gcs.port,
                tmp_path,
                *daemon_extra,
                config=config,
                env=daemon_env,
                memory_capped=memory_capped,
            ) as daemon,
        ):
            f = Flight(sitl, daemon, gcs, tmp_path, port)
            gcs.wait_heartbeat(READY_TIMEOUT_S)
            if ready:
                f.wait_status(mavlink2.MAV_STATE_STANDBY)
                f.wait_prearm()
            yield f
    finally:
        gcs.close()
