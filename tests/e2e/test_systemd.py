"""The systemd integration: the notify protocol, the watchdog decision, and the unit files.

The notify tests bind a real AF_UNIX datagram socket, by filesystem path and by abstract
name, name it in NOTIFY_SOCKET and read what arrives, with the sender's credentials as
systemd sees them. The unit tests run systemd-analyze on the files in systemd/.
"""

from __future__ import annotations

import logging
import math
import os
import random
import re
import shlex
import shutil
import socket
import struct
import subprocess
import sys
import textwrap
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from autopilot.config import VehicleConfig
from autopilot.linkurl import parse_url
from autopilot.service.main import build_parser
from autopilot.service.sdnotify import (
    MAX_MESSAGE_BYTES,
    MAX_STATUS_CHARS,
    NOTIFY_SOCKET_ENV,
    US_PER_S,
    WATCHDOG_PID_ENV,
    WATCHDOG_USEC_ENV,
    Notifier,
    WatchdogPolicy,
)
from tests.support import ROOT

# How long a test waits for a datagram that must arrive; it returns as soon as it does.
RECEIVE_TIMEOUT_S = 5.0
# struct ucred: pid, uid, gid.
UCRED = struct.Struct("iii")


@dataclass(frozen=True)
class Datagram:
    assignments: list[str]
    pid: int


class NotifyReceiver:
    """The service manager's end: a bound datagram socket that reports each sender's PID."""

    def __init__(self, name: str, address: str | bytes) -> None:
        self.name = name
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        # As systemd does, so that the kernel attaches SCM_CREDENTIALS to every datagram.
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
        self.sock.bind(address)
        self.sock.settimeout(RECEIVE_TIMEOUT_S)

    def receive(self) -> Datagram:
        data, ancillary, _flags, _addr = self.sock.recvmsg(
            MAX_MESSAGE_BYTES + 1, socket.CMSG_SPACE(UCRED.size)
        )
        pid = -1
        for level, kind, payload in ancillary:
            if level == socket.SOL_SOCKET and kind == socket.SCM_CREDENTIALS:
                pid, _uid, _gid = UCRED.unpack(payload[: UCRED.size])
        return Datagram([line for line in data.decode().split("\n") if line], pid)

    def receive_until(self, last: str) -> list[list[str]]:
        """Every datagram up to and including the first that contains ``last``."""
        seen = []
        while True:
            assignments = self.receive().assignments
            seen.append(assignments)
            if last in assignments:
                return seen

    def drain(self) -> int:
        self.sock.setblocking(False)
        count = 0
        try:
            while True:
                self.sock.recv(MAX_MESSAGE_BYTES + 1)
                count += 1
        except BlockingIOError:
            return count
        finally:
            self.sock.settimeout(RECEIVE_TIMEOUT_S)

    def close(self) -> None:
        self.sock.close()


def _abstract_name() -> str:
    return f"@delphin-autopilot-test/{uuid.uuid4().hex}"


@pytest.fixture(params=["path", "abstract"])
def receiver(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[NotifyReceiver]:
    if request.param == "path":
        path = str(tmp_path / "notify")
        r = NotifyReceiver(path, path)
    else:
        name = _abstract_name()
        r = NotifyReceiver(name, b"\0" + name[1:].encode())
    yield r
    r.close()


def _notifier(name: str, **extra: str) -> Notifier:
    return Notifier({NOTIFY_SOCKET_ENV: name, **extra})


# --- the notify protocol -----------------------------------------------------------------


def test_without_notify_socket_every_call_is_a_no_op() -> None:
    notifier = Notifier({WATCHDOG_USEC_ENV: "2000000"})
    assert not notifier.enabled
    assert notifier.watchdog_timeout_s is None
    assert not notifier.ready("up")
    assert not notifier.watchdog()
    assert not notifier.stopping()
    notifier.close()


def test_messages_arrive_as_the_protocol_says(receiver: NotifyReceiver) -> None:
    with _notifier(receiver.name) as notifier:
        assert notifier.enabled
        assert notifier.ready("links up, estimate ready")
        first = receiver.receive()
        assert first.assignments == ["READY=1", "STATUS=links up, estimate ready"]
        # What NotifyAccess=main checks: the datagram carries our PID.
        assert first.pid == os.getpid()

        assert notifier.status("DEPTH_HOLD 2.0 m")
        assert receiver.receive().assignments == ["STATUS=DEPTH_HOLD 2.0 m"]
        assert notifier.watchdog()
        assert receiver.receive().assignments == ["WATCHDOG=1"]
        assert notifier.extend_timeout(2.5)
        assert receiver.receive().assignments == ["EXTEND_TIMEOUT_USEC=2500000"]

        before_us = time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000
        assert notifier.reloading()
        after_us = time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000
        reloading = receiver.receive().assignments
        assert reloading[0] == "RELOADING=1"
        key, _, value = reloading[1].partition("=")
        assert key == "MONOTONIC_USEC"
        assert before_us <= int(value) <= after_us

        assert notifier.stopping("thrusters safe, flushing logs")
        assert receiver.receive().assignments == [
            "STOPPING=1",
            "STATUS=thrusters safe, flushing logs",
        ]


def test_a_status_text_cannot_inject_assignments(receiver: NotifyReceiver) -> None:
    with _notifier(receiver.name) as notifier:
        assert notifier.status("mission 'x\nMAINPID=1\rREADY=1\0'")
        assert receiver.receive().assignments == ["STATUS=mission 'x MAINPID=1 READY=1 '"]


def test_a_long_status_is_cut_and_an_oversized_message_is_refused(
    receiver: NotifyReceiver, caplog: pytest.LogCaptureFixture
) -> None:
    with _notifier(receiver.name) as notifier:
        assert notifier.status("é" * (2 * MAX_MESSAGE_BYTES))
        assert receiver.receive().assignments == ["STATUS=" + "é" * MAX_STATUS_CHARS]

        with caplog.at_level(logging.WARNING, logger="autopilot.service.sdnotify"):
            assert not notifier.send("X_DELPHIN=" + "x" * MAX_MESSAGE_BYTES)
        assert "exceeds" in caplog.text
        # Nothing was sent: the next datagram to arrive is the next one we send.
        assert notifier.watchdog()
        assert receiver.receive().assignments == ["WATCHDOG=1"]


@pytest.mark.parametrize("name", ["relative/notify", "@", "vsock:2:9999"])
def test_an_unusable_notify_socket_disables_notifications(
    name: str, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING, logger="autopilot.service.sdnotify"):
        notifier = _notifier(name, **{WATCHDOG_USEC_ENV: "2000000"})
    assert not notifier.enabled
    assert notifier.watchdog_timeout_s is None
    assert not notifier.ready()
    assert "not notifying systemd" in caplog.text


@pytest.mark.parametrize("kind", ["path", "abstract", "not-a-socket"])
def test_an_unreachable_socket_never_raises_and_is_logged_once(
    kind: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    if kind == "path":
        name = str(tmp_path / "nobody-bound-here")
    elif kind == "abstract":
        name = _abstract_name()
    else:
        plain = tmp_path / "plain-file"
        plain.write_text("")
        name = str(plain)
    with (
        caplog.at_level(logging.DEBUG, logger="autopilot.service.sdnotify"),
        _notifier(name) as notifier,
    ):
        assert notifier.enabled
        results = [notifier.watchdog() for _ in range(50)]
    assert not any(results)
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    assert name in warnings[0].getMessage()


def test_a_full_socket_never_raises_and_recovers(
    receiver: NotifyReceiver, caplog: pytest.LogCaptureFixture
) -> None:
    # A manager that does not read: the kernel queue fills (net.unix.max_dgram_qlen) and a
    # blocking socket would stall the caller here; ours must return at once instead.
    max_attempts = 100_000
    with (
        caplog.at_level(logging.DEBUG, logger="autopilot.service.sdnotify"),
        _notifier(receiver.name) as notifier,
    ):
        sent = 0
        for _ in range(max_attempts):
            if not notifier.watchdog():
                break
            sent += 1
        else:
            pytest.fail(f"the queue never filled in {max_attempts} datagrams")
        assert not notifier.watchdog()
        assert receiver.drain() == sent
        assert notifier.watchdog()
        assert receiver.receive().assignments == ["WATCHDOG=1"]
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    assert "delivered again" in caplog.text


def test_sending_after_close_is_a_no_op(receiver: NotifyReceiver) -> None:
    notifier = _notifier(receiver.name)
    notifier.close()
    assert not notifier.enabled
    assert not notifier.ready()


# --- WATCHDOG_USEC and WATCHDOG_PID ------------------------------------------------------


@pytest.mark.parametrize(
    ("env", "expected_s"),
    [
        ({}, None),
        ({WATCHDOG_USEC_ENV: "2000000"}, 2.0),
        ({WATCHDOG_USEC_ENV: "250000", WATCHDOG_PID_ENV: "4242"}, 0.25),
        ({WATCHDOG_USEC_ENV: "2000000", WATCHDOG_PID_ENV: "4243"}, None),
        ({WATCHDOG_USEC_ENV: "2000000", WATCHDOG_PID_ENV: "me"}, None),
        ({WATCHDOG_USEC_ENV: "0"}, None),
        ({WATCHDOG_USEC_ENV: "-5"}, None),
        ({WATCHDOG_USEC_ENV: "2s"}, None),
        ({WATCHDOG_USEC_ENV: ""}, None),
    ],
)
def test_watchdog_timeout_from_the_environment(
    env: dict[str, str], expected_s: float | None, tmp_path: Path
) -> None:
    with Notifier({NOTIFY_SOCKET_ENV: str(tmp_path / "notify"), **env}, pid=4242) as notifier:
        assert notifier.watchdog_timeout_s == expected_s


# --- the watchdog decision ---------------------------------------------------------------

WATCHDOG_SEC = 2.0
LOOP_PERIOD_S = 0.1
# Float noise in the simulated clock (k * 0.1 is not exact).
TIME_TOL_S = 1e-9


def _run_loop(
    policy: WatchdogPolicy,
    start_s: float,
    end_s: float,
    period_s: float = LOOP_PERIOD_S,
    healthy: bool = True,
) -> list[float]:
    """Call the policy once per loop turn from start_s to end_s; the times it said ping."""
    pings = []
    turns = round((end_s - start_s) / period_s)
    for k in range(turns):
        now = start_s + k * period_s
        if policy.should_ping(now, healthy):
            pings.append(now)
    return pings


def _gaps(pings: list[float], end_s: float) -> list[float]:
    """Intervals systemd would time: between pings, and from the last ping to end_s."""
    return [b - a for a, b in zip(pings, [*pings[1:], end_s], strict=True)]


def test_a_disabled_policy_never_pings() -> None:
    policy = WatchdogPolicy(None)
    assert not policy.enabled
    assert _run_loop(policy, 0.0, 10.0) == []


@pytest.mark.parametrize("timeout_s", [0.0, -1.0, float("nan"), float("inf")])
def test_a_nonsense_timeout_is_refused(timeout_s: float) -> None:
    with pytest.raises(ValueError, match="watchdog timeout"):
        WatchdogPolicy(timeout_s)


def test_a_healthy_loop_pings_at_half_the_timeout() -> None:
    policy = WatchdogPolicy(WATCHDOG_SEC)
    assert policy.interval_s == WATCHDOG_SEC / 2
    pings = _run_loop(policy, 0.0, 60.0)
    assert pings[0] == 0.0
    for gap in _gaps(pings, 60.0)[:-1]:
        assert WATCHDOG_SEC / 2 - TIME_TOL_S <= gap <= WATCHDOG_SEC / 2 + LOOP_PERIOD_S + TIME_TOL_S


def test_a_jittery_healthy_loop_never_lets_the_watchdog_fire() -> None:
    rng = random.Random(6)
    policy = WatchdogPolicy(WATCHDOG_SEC)
    now, pings = 0.0, []
    while now < 600.0:
        if policy.should_ping(now, healthy=True):
            pings.append(now)
        now += rng.uniform(0.5 * LOOP_PERIOD_S, 1.5 * LOOP_PERIOD_S)
    assert max(_gaps(pings, now)) < WATCHDOG_SEC
    assert min(_gaps(pings, now)[:-1]) >= WATCHDOG_SEC / 2


def test_an_unhealthy_loop_sends_no_pings_and_the_watchdog_fires() -> None:
    policy = WatchdogPolicy(WATCHDOG_SEC)
    before = _run_loop(policy, 0.0, 10.0)
    during = _run_loop(policy, 10.0, 10.0 + 2 * WATCHDOG_SEC, healthy=False)
    after = _run_loop(policy, 10.0 + 2 * WATCHDOG_SEC, 20.0)
    assert during == []
    assert after[0] - before[-1] > WATCHDOG_SEC
    # Healthy again: the ping that is overdue goes on the first healthy turn.
    assert after[0] == pytest.approx(10.0 + 2 * WATCHDOG_SEC)


def test_a_stalled_loop_sends_no_pings_and_the_watchdog_fires() -> None:
    policy = WatchdogPolicy(WATCHDOG_SEC)
    before = _run_loop(policy, 0.0, 10.0)
    # The loop is stuck from 10 s to 13 s: nobody calls should_ping, so nothing is sent.
    after = _run_loop(policy, 13.0, 20.0)
    assert after[0] - before[-1] > WATCHDOG_SEC


def test_a_short_unhealthy_spell_is_tolerated() -> None:
    # Unhealthy for less than WatchdogSec minus the ping interval: the next healthy turn's
    # ping still beats the timeout.
    policy = WatchdogPolicy(WATCHDOG_SEC)
    spell_s = WATCHDOG_SEC / 2 - 2 * LOOP_PERIOD_S
    pings = _run_loop(policy, 0.0, 10.0)
    pings += _run_loop(policy, 10.0, 10.0 + spell_s, healthy=False)
    pings += _run_loop(policy, 10.0 + spell_s, 20.0)
    assert max(_gaps(pings, 20.0)) < WATCHDOG_SEC


def test_a_clock_that_goes_backwards_still_pings() -> None:
    policy = WatchdogPolicy(WATCHDOG_SEC)
    assert policy.should_ping(100.0, healthy=True)
    assert policy.should_ping(5.0, healthy=True)
    assert not policy.should_ping(5.1, healthy=True)


# --- across processes --------------------------------------------------------------------

CHILD = textwrap.dedent(
    """
    import sys, time
    from autopilot.service.sdnotify import Notifier, WatchdogPolicy

    notifier = Notifier()
    policy = WatchdogPolicy(notifier.watchdog_timeout_s)
    period_s, phase_s = float(sys.argv[1]), float(sys.argv[2])
    notifier.ready(f"timeout={notifier.watchdog_timeout_s}")

    def loop(healthy: bool) -> None:
        end = time.monotonic() + phase_s
        while (now := time.monotonic()) < end:
            if policy.should_ping(now, healthy):
                notifier.watchdog()
            time.sleep(period_s)  # the rest of a control-loop turn

    for phase in ("healthy", "unhealthy", "healthy", "stalled", "healthy"):
        notifier.status(f"begin {phase}")
        if phase == "stalled":
            time.sleep(phase_s)  # stuck inside one turn: should_ping is not called
        else:
            loop(phase == "healthy")
        notifier.status(f"end {phase}")
    notifier.stopping()
    """
)


def test_a_child_process_notifies_and_its_pings_stop_when_its_loop_does(
    receiver: NotifyReceiver,
) -> None:
    watchdog_usec = 200_000
    period_s, phase_s = 0.01, 0.3
    env = {
        **os.environ,
        NOTIFY_SOCKET_ENV: receiver.name,
        WATCHDOG_USEC_ENV: str(watchdog_usec),
        "PYTHONPATH": str(ROOT),
    }
    env.pop(WATCHDOG_PID_ENV, None)
    with subprocess.Popen(
        [sys.executable, "-c", CHILD, str(period_s), str(phase_s)], env=env
    ) as child:
        ready = receiver.receive()
        assert ready.pid == child.pid
        assert ready.assignments == ["READY=1", f"STATUS=timeout={watchdog_usec / US_PER_S}"]
        datagrams = receiver.receive_until("STOPPING=1")
        assert child.wait(timeout=RECEIVE_TIMEOUT_S) == 0

    phases: list[tuple[str, int]] = []
    for assignments in datagrams:
        if assignments[0].startswith("STATUS=begin "):
            phases.append((assignments[0].removeprefix("STATUS=begin "), 0))
        elif assignments == ["WATCHDOG=1"]:
            name, count = phases[-1]
            phases[-1] = (name, count + 1)
    assert [name for name, _ in phases] == ["healthy", "unhealthy", "healthy", "stalled", "healthy"]
    # Each healthy phase lasts phase_s: a ping at its start at least, and pings at least half
    # a timeout apart, so no more than ceil(phase_s / interval) of them. Unhealthy and
    # stalled phases send none at all.
    most = math.ceil(phase_s / (watchdog_usec / US_PER_S / 2))
    for name, count in phases:
        if name == "healthy":
            assert 1 <= count <= most, (name, count)
        else:
            assert count == 0, (name, count)


def test_a_child_ignores_a_watchdog_meant_for_its_parent(receiver: NotifyReceiver) -> None:
    # What a process started by the daemon would see: the daemon's variables, inherited.
    env = {
        **os.environ,
        NOTIFY_SOCKET_ENV: receiver.name,
        WATCHDOG_USEC_ENV: "2000000",
        WATCHDOG_PID_ENV: str(os.getpid()),
        "PYTHONPATH": str(ROOT),
    }
    child_code = (
        "from autopilot.service.sdnotify import Notifier\n"
        "n = Notifier()\n"
        "n.status(f'timeout={n.watchdog_timeout_s}')\n"
    )
    done = subprocess.run([sys.executable, "-c", child_code], env=env, timeout=60, check=True)
    assert done.returncode == 0
    assert receiver.receive().assignments == ["STATUS=timeout=None"]


# --- the unit files ----------------------------------------------------------------------

UNIT_DIR = ROOT / "systemd"
INSTALL_BIN = "/opt/delphin-autopilot/current/.venv/bin"
"""Through the ``current`` symlink to the release in force (docs/deploy.md, "Rollback")."""
UNITS = {
    "autopilot.service": f"{INSTALL_BIN}/autopilot",
    "autopilot-sitl.service": f"{INSTALL_BIN}/autopilot-sitl",
}
# The bound on `systemd-analyze security` (0 = fully locked down, 10 = exposed).
MAX_EXPOSURE = 2.0
# A ping interval (half of WatchdogSec) must span this many control samples, so that one
# late sample cannot make the service miss its watchdog.
MIN_SAMPLES_PER_PING = 5
PEAK_RESIDENT_BYTES = 81 << 20
"""The daemon's peak resident memory flying depth hold through tuning changes (docs/deploy.md)."""
MEMORY_MARGIN = 3.0
"""MemoryMax must leave the service this many times its peak."""
MEMORY_SIZE = re.compile(r"(\d+)([KMG])")
EXPOSURE = re.compile(r"Overall exposure level for (\S+): (\d+(?:\.\d+)?)")
ANSI = re.compile(r"\x1b\[[0-9;]*m")

SYSTEMD_ANALYZE = shutil.which("systemd-analyze") or next(
    (p for p in ("/usr/bin/systemd-analyze", "/bin/systemd-analyze") if os.access(p, os.X_OK)),
    None,
)
needs_systemd_analyze = pytest.mark.skipif(
    SYSTEMD_ANALYZE is None,
    reason="systemd-analyze is not installed (Debian package systemd): unit files not checked",
)


def _analyze(*args: str) -> str:
    """systemd-analyze's stdout and stderr together, without colours."""
    assert SYSTEMD_ANALYZE is not None
    env = {**os.environ, "SYSTEMD_COLORS": "0", "SYSTEMD_LOG_COLOR": "0", "SYSTEMD_PAGER": ""}
    done = subprocess.run(
        [SYSTEMD_ANALYZE, "--no-pager", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    return ANSI.sub("", done.stdout + done.stderr)


def _complaints(output: str) -> list[str]:
    """What `systemd-analyze verify` said, less the one thing a bench machine must lack.

    It exits 0 on warnings and 1 on a missing executable alike, so only its words count.
    """
    allowed = {
        f"{unit}: Command {exe} is not executable: No such file or directory"
        for unit, exe in UNITS.items()
        if not os.access(exe, os.X_OK)
    }
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    return [line for line in lines if line not in allowed]


def _unit_copy(tmp_path: Path, unit: str, executable: str, extra: str = "") -> Path:
    """The unit with its program replaced by ``executable``, and ``extra`` appended."""
    text = (UNIT_DIR / unit).read_text()
    copy = re.sub(r"(?m)^ExecStart=\S+", f"ExecStart={executable}", text) + extra
    path = tmp_path / unit
    path.write_text(copy)
    return path


@needs_systemd_analyze
@pytest.mark.parametrize("unit", sorted(UNITS))
def test_verify_finds_nothing_but_the_missing_executable(unit: str) -> None:
    output = _analyze("verify", str(UNIT_DIR / unit))
    assert _complaints(output) == [], output


@needs_systemd_analyze
@pytest.mark.parametrize("unit", sorted(UNITS))
def test_verify_finds_nothing_at_all_once_the_executable_exists(unit: str, tmp_path: Path) -> None:
    output = _analyze("verify", str(_unit_copy(tmp_path, unit, sys.executable)))
    assert output.strip() == ""


@needs_systemd_analyze
def test_verify_output_is_read_not_its_exit_status(tmp_path: Path) -> None:
    # The oracle for the two tests above: a misspelt directive is a warning, exit status 0,
    # and it must still fail the check.
    broken = _unit_copy(tmp_path, "autopilot.service", sys.executable, "WatchdogSecs=2s\n")
    output = _analyze("verify", str(broken))
    assert any("WatchdogSecs" in line for line in _complaints(output)), output


@needs_systemd_analyze
@pytest.mark.parametrize("unit", sorted(UNITS))
def test_security_exposure_is_low(unit: str) -> None:
    output = _analyze("security", "--offline=yes", str(UNIT_DIR / unit))
    found = EXPOSURE.search(output)
    assert found is not None, output
    assert found.group(1) == unit
    assert float(found.group(2)) <= MAX_EXPOSURE, output


def _directives(unit: str) -> dict[tuple[str, str], list[str]]:
    """(section, key) → values in file order; systemd allows a key more than once."""
    found: dict[tuple[str, str], list[str]] = {}
    section = ""
    for raw in (UNIT_DIR / unit).read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        key, _, value = line.partition("=")
        found.setdefault((section, key.strip()), []).append(value.strip())
    return found


def _seconds(span: str) -> float:
    """A systemd time span of one number and unit, as the units here write them."""
    found = re.fullmatch(r"(\d+(?:\.\d+)?)(ms|s|min)?", span)
    if found is None:
        pytest.fail(f"time span {span!r} is not of the form these tests read")
    scale = {"ms": 1e-3, "s": 1.0, None: 1.0, "min": 60.0}[found.group(2)]
    return float(found.group(1)) * scale


def test_the_autopilot_unit_runs_the_daemon_locked_down(config: VehicleConfig) -> None:
    d = _directives("autopilot.service")
    assert d[("Service", "Type")] == ["notify"]
    assert d[("Service", "NotifyAccess")] == ["main"]
    assert d[("Service", "Restart")] == ["on-failure"]
    assert (
        d[("Service", "StateDirectory")] == d[("Service", "LogsDirectory")] == ["delphin-autopilot"]
    )
    (exec_start,) = d[("Service", "ExecStart")]
    assert shlex.split(exec_start) == [
        UNITS["autopilot.service"],
        "--config",
        "${AUTOPILOT_CONFIG}",
        "--state-dir",
        "${STATE_DIRECTORY}",
        "--log-dir",
        "${LOGS_DIRECTORY}",
        "$AUTOPILOT_ARGS",
    ]
    (watchdog,) = d[("Service", "WatchdogSec")]
    ping_interval_s = _seconds(watchdog) / 2
    assert ping_interval_s >= MIN_SAMPLES_PER_PING * config.controller.sample_time_s
    (memory_max,) = d[("Service", "MemoryMax")]
    size = MEMORY_SIZE.fullmatch(memory_max)
    assert size is not None, f"MemoryMax={memory_max} is not of the form these tests read"
    limit = int(size.group(1)) << {"K": 10, "M": 20, "G": 30}[size.group(2)]
    assert limit >= MEMORY_MARGIN * PEAK_RESIDENT_BYTES, "room for the service's own peak"
    assert d[("Service", "MemorySwapMax")] == ["0"]


# --- the vehicle's settings: an environment file, not a second ExecStart -----------------

ENV_FILE = "/etc/delphin-autopilot/autopilot.env"
SYSTEMD_DIRECTORIES = {
    "STATE_DIRECTORY": "/var/lib/delphin-autopilot",
    "LOGS_DIRECTORY": "/var/log/delphin-autopilot",
}
DOCS_ENV_FILE = re.compile(r"cat > " + re.escape(ENV_FILE) + r" <<'EOF'\n(.*?)\nEOF\n", re.S)


def _environment_file(text: str) -> dict[str, str]:
    """NAME=value lines as systemd reads an EnvironmentFile=: comments and blank lines
    skipped, one pair of enclosing quotes removed."""
    values = {}
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        name, _, value = line.partition("=")
        value = value.strip()
        if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
            value = value[1:-1]
        values[name.strip()] = value
    return values


def _expand(exec_start: str, env: dict[str, str]) -> list[str]:
    """systemd.service(5), "Command lines": ``${NAME}`` is always one argument, its value
    whole; ``$NAME`` as a word of its own is the value split at whitespace, zero or more."""
    argv: list[str] = []
    for word in shlex.split(exec_start):
        alone = re.fullmatch(r"\$(\w+)", word)
        if alone is not None:
            argv.extend(env.get(alone.group(1), "").split())
        else:
            argv.append(re.sub(r"\$\{(\w+)\}", lambda m: env.get(m.group(1), ""), word))
    return argv


def _unit_environment(unit: str, env_file: str | None) -> dict[str, str]:
    """Environment= defaults, then the file's values over them (as systemd orders the two)."""
    d = _directives(unit)
    env = dict(SYSTEMD_DIRECTORIES)
    for assignment in d[("Service", "Environment")]:
        name, _, value = assignment.partition("=")
        env[name] = value
    if env_file is not None:
        env.update(_environment_file(env_file))
    return env


def test_the_vehicles_settings_come_from_an_environment_file_that_may_be_missing() -> None:
    d = _directives("autopilot.service")
    assert d[("Service", "EnvironmentFile")] == [f"-{ENV_FILE}"], "optional: '-' before the path"
    (exec_start,) = d[("Service", "ExecStart")]
    argv = _expand(exec_start, _unit_environment("autopilot.service", None))
    assert argv == [
        UNITS["autopilot.service"],
        "--config",
        "/etc/delphin-autopilot/delphin2.yaml",
        "--state-dir",
        "/var/lib/delphin-autopilot",
        "--log-dir",
        "/var/log/delphin-autopilot",
    ], "without the file: the shipped config and its links, as before"


def test_the_environment_file_deploy_md_shows_gives_the_daemon_arguments_it_accepts() -> None:
    found = DOCS_ENV_FILE.search((ROOT / "docs" / "deploy.md").read_text())
    assert found is not None, f"docs/deploy.md shows no {ENV_FILE}"
    example = found.group(1)
    assert "ExecStart" not in example
    (exec_start,) = _directives("autopilot.service")[("Service", "ExecStart")]
    argv = _expand(exec_start, _unit_environment("autopilot.service", example))
    assert argv[0] == UNITS["autopilot.service"]
    args = build_parser().parse_args(argv[1:])
    assert args.vehicle.startswith("serial:") and args.gcs, args
    for url in [args.vehicle, *args.gcs]:
        parse_url(url)
    assert args.state_dir == SYSTEMD_DIRECTORIES["STATE_DIRECTORY"]
    assert args.log_dir == SYSTEMD_DIRECTORIES["LOGS_DIRECTORY"]


def test_the_expansion_these_tests_use_is_systemds() -> None:
    # The oracle for the two tests above, from systemd.service(5)'s own example: "$ONE" is one
    # word here, "${TWO}" keeps its spaces, "$TWO" alone splits.
    env = {"ONE": "one", "TWO": "two two", "NONE": ""}
    assert _expand("/bin/echo $ONE $TWO ${TWO} x${ONE}y $NONE", env) == [
        "/bin/echo",
        "one",
        "two",
        "two",
        "two two",
        "xoney",
    ]
