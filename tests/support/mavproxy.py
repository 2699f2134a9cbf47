"""Driving the real MAVProxy (the PyPI package) headless: commands on stdin, output on stdout."""

from __future__ import annotations

import queue
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

MODULES = "wp,param,mode,arm,cmdlong,misc,link,signing,ftp,log"
"""MAVProxy modules the tests need (no map, console or fence GUI); ``ftp`` makes MAVProxy fetch
the parameters over MAVLink FTP first, as it does by default."""


def mavproxy_executable() -> str:
    beside = Path(sys.executable).with_name("mavproxy.py")
    found = str(beside) if beside.exists() else shutil.which("mavproxy.py")
    if found is None:
        raise RuntimeError("mavproxy.py not found: install the test extra (MAVProxy)")
    return found


class MAVProxy:
    """A MAVProxy process whose master is ``udpin:127.0.0.1:PORT`` (the autopilot's GCS link)."""

    def __init__(self, port: int, log_path: Path, outputs: tuple[str, ...] = ()) -> None:
        """``outputs``: MAVProxy's ``--out`` links, which it passes the vehicle's link on to."""
        self.log_path = log_path
        self.proc = subprocess.Popen(
            [
                mavproxy_executable(),
                f"--master=udpin:127.0.0.1:{port}",
                "--no-state",
                "--mav20",
                f"--default-modules={MODULES}",
                "--source-system=255",
                *(f"--out={url}" for url in outputs),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.transcript: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        with open(self.log_path, "w", encoding="utf-8") as log:
            for line in self.proc.stdout:
                log.write(line)
                log.flush()
                self.lines.put(line)

    def send(self, command: str) -> int:
        """Send a command line; returns the transcript position to look for its answer from."""
        self._drain()
        mark = len(self.transcript)
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return mark

    def _drain(self) -> None:
        while True:
            try:
                self.transcript.append(self.lines.get_nowait())
            except queue.Empty:
                return

    def expect(self, pattern: str, timeout_s: float = 20.0, since: int = 0) -> re.Match[str]:
        """Wait for an output line matching ``pattern`` (a regex), printed at or after ``since``.

        MAVProxy prints asynchronously (a mode shows when the next HEARTBEAT arrives, which in
        lockstep can be after the mission it started has flown), so lines are not consumed.
        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        checked = since
        while True:
            self._drain()
            for line in self.transcript[checked:]:
                if (match := regex.search(line)) is not None:
                    return match
            checked = max(checked, len(self.transcript))
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                self.transcript.append(self.lines.get(timeout=min(left, 0.2)))
            except queue.Empty:
                continue
        raise AssertionError(
            f"MAVProxy never printed /{pattern}/; it printed:\n{''.join(self.transcript[-40:])}"
        )

    def parameters_held(self, timeout_s: float = 30.0) -> int:
        """Until MAVProxy holds every parameter of the vehicle (``param status``); their number.

        Its "Received N parameters" is no such sign: MAVProxy fetches once for the target system
        it has before the first HEARTBEAT (0) and again for the vehicle's, into another store.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            held = self.expect(r"Have (\d+)/(\d+) params", since=self.send("param status"))
            if held.group(1) == held.group(2) != "0":
                return int(held.group(1))
            if time.monotonic() > deadline:
                raise AssertionError(f"MAVProxy still has {held.group(0)} after {timeout_s} s")

    def printed(self) -> list[str]:
        """Every line printed so far."""
        self._drain()
        return self.transcript

    def close(self) -> None:
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            self.proc.stdin.close()
        try:
            self.proc.terminate()
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def heard_on(port: int, timeout_s: float = 30.0) -> None:
    """Until something sends to 127.0.0.1:``port`` (the daemon's first datagram), then free it."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", port))
        probe.settimeout(timeout_s)
        try:
            probe.recv(1)
        except TimeoutError as exc:
            raise AssertionError(f"nothing sent to port {port} within {timeout_s} s") from exc


@contextmanager
def mavproxy_beside(port: int, log_path: Path) -> Iterator[MAVProxy]:
    """MAVProxy started once the daemon sends to ``port``, closed at the end.

    Started before, it asks for the parameters over FTP before any vehicle is there, and if the
    daemon takes longer to start than that request's ten retries (a loaded machine), it prints
    ``FTP: request timed out`` for a vehicle that was not yet running.
    """
    heard_on(port)
    mavproxy = MAVProxy(port, log_path)
    try:
        yield mavproxy
    finally:
        mavproxy.close()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])
