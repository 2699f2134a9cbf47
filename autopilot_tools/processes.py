"""Starting the SITL and the daemon as child processes on free loopback ports, and stopping them.

The one process harness of the project: the main job (``autopilot-demo``), the benchmarks and
the end-to-end tests all start the real processes here. Everything binds ephemeral ports on
127.0.0.1: the SITL binds first (port 0) and prints ``SITL ready: udpin:127.0.0.1:PORT …``; the
daemon is then told where the board and the ground station are. A child's stderr goes to its
log file; its stdout is read line by line with a timeout, or drained in the background.
Stopping is SIGTERM, then SIGKILL after a grace period.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from autopilot.errors import AutopilotError
from autopilot.resources import DEFAULT_CONFIG

SITL_READY = re.compile(r"SITL ready: \w+:[\d.]+:(\d+)")
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 15.0
MEMORY_CAP_BYTES = 3 << 30
"""An address-space cap for a child fed hostile input: a read without a bound passes it in
seconds and the child dies of MemoryError instead of starving the machine."""


class ProcessError(AutopilotError):
    """A child process did not start as it should."""


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a child: ours, unbuffered, with ``extra`` on top."""
    return dict(os.environ, PYTHONUNBUFFERED="1", **(extra or {}))


def capped(args: Sequence[str], cap_bytes: int = MEMORY_CAP_BYTES) -> list[str]:
    """``args`` (a Python command, the interpreter first) under an address-space cap, which the
    child sets on itself before it runs the command (no preexec_fn in this process)."""
    code = (
        "import os, resource, sys; "
        f"resource.setrlimit(resource.RLIMIT_AS, ({cap_bytes}, {cap_bytes})); "
        "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])"
    )
    return [args[0], "-c", code, *args[1:]]


class Process:
    """A child process: stderr to ``log_path`` (or nowhere), stdout read by line or drained."""

    def __init__(
        self,
        args: Sequence[str],
        log_path: Path | None = None,
        env: dict[str, str] | None = None,
        cwd: Path | None = None,
    ) -> None:
        self.args = list(args)
        self.log_path = log_path
        self._log: IO[str] | None = None
        if log_path is not None:
            self._log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            self.args,
            stdout=subprocess.PIPE,
            stderr=self._log if self._log is not None else subprocess.DEVNULL,
            text=True,
            env=child_env(env),
            cwd=cwd,
        )
        self.stdout_lines: list[str] = []
        self._reader: threading.Thread | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def name(self) -> str:
        """What the child runs: ``sitl`` or ``autopilot`` for ``python -m NAME``."""
        return self.args[2] if len(self.args) > 2 and self.args[1] == "-m" else self.args[0]

    def read_line(self, timeout_s: float = START_TIMEOUT_S) -> str:
        """The next line of stdout; TimeoutError naming the log when none comes in time."""
        result: list[str] = []
        stdout = self.proc.stdout
        reader = threading.Thread(target=lambda: result.append(stdout.readline() if stdout else ""))
        reader.start()
        reader.join(timeout_s)
        if not result:
            raise TimeoutError(f"{self.name} printed nothing in {timeout_s} s; log: {self.log()}")
        self.stdout_lines.append(result[0])
        return result[0]

    def drain_stdout(self) -> None:
        """Collect stdout in the background from now on (a full pipe would block the child)."""

        def pump() -> None:
            if self.proc.stdout is not None:
                for line in self.proc.stdout:
                    self.stdout_lines.append(line)

        self._reader = threading.Thread(target=pump, daemon=True)
        self._reader.start()

    def log(self) -> str:
        """What the child wrote to stderr so far."""
        if self.log_path is None:
            return ""
        if self._log is not None and not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = STOP_TIMEOUT_S) -> int:
        """``sig`` (SIGTERM) and wait; SIGKILL if it does not stop in time. The exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._log is not None:
            self._log.close()
        return int(self.proc.returncode)


def sitl_args(*extra: str, lockstep: bool = True, config: Path | str = DEFAULT_CONFIG) -> list[str]:
    """``autopilot-sitl run`` on a free port (``--lockstep`` unless ``lockstep`` is False)."""
    args = [sys.executable, "-m", "sitl", "run", "--config", str(config)]
    args += ["--link", "udpin:127.0.0.1:0"]
    return [*args, *(["--lockstep"] if lockstep else []), *extra]


def daemon_args(
    board_port: int, gcs_port: int, work: Path, *extra: str, config: Path | str = DEFAULT_CONFIG
) -> list[str]:
    """``autopilot`` for the board at ``board_port`` and a ground station at ``gcs_port``, its
    logs and state under ``work``."""
    args = [sys.executable, "-m", "autopilot", "--config", str(config)]
    args += ["--vehicle", f"udpout:127.0.0.1:{board_port}"]
    args += ["--gcs", f"udpout:127.0.0.1:{gcs_port}"]
    args += ["--log-dir", str(work / "logs"), "--state-dir", str(work / "state")]
    return [*args, *extra]


def start_sitl(
    *extra: str,
    config: Path | str = DEFAULT_CONFIG,
    log: Path | None = None,
    lockstep: bool = True,
) -> tuple[Process, int]:
    """The SITL on a free port, once it says it is ready; the process and its port."""
    proc = Process(sitl_args(*extra, lockstep=lockstep, config=config), log)
    try:
        line = proc.read_line()
    except TimeoutError:
        proc.stop()
        raise ProcessError("the SITL did not start" + (f" (see {log})" if log else "")) from None
    match = SITL_READY.search(line)
    if match is None:
        proc.stop()
        raise ProcessError(f"unexpected SITL output {line!r}" + (f" (see {log})" if log else ""))
    proc.drain_stdout()
    return proc, int(match.group(1))


def start_daemon(
    board_port: int,
    gcs_port: int,
    work: Path,
    *extra: str,
    config: Path | str = DEFAULT_CONFIG,
    log: Path | None = None,
    env: dict[str, str] | None = None,
    memory_capped: bool = False,
) -> Process:
    """The daemon talking to the board at ``board_port`` and a ground station at ``gcs_port``
    (under :func:`capped` when ``memory_capped``)."""
    args = daemon_args(board_port, gcs_port, work, *extra, config=config)
    proc = Process(capped(args) if memory_capped else args, log, env)
    proc.drain_stdout()
    return proc


def stop(proc: Process, timeout_s: float = STOP_TIMEOUT_S) -> int:
    """SIGTERM and wait; SIGKILL if it does not stop in time. Returns the exit status."""
    return proc.stop(signal.SIGTERM, timeout_s)


def stop_cleanly(proc: Process) -> None:
    """SIGTERM, and the child must exit 0 (ProcessError with its log otherwise)."""
    code = proc.stop(signal.SIGTERM)
    if code != 0:
        raise ProcessError(f"{proc.name} exited {code}; log:\n{proc.log()}")


@contextmanager
def running_sitl(
    work: Path, *extra: str, lockstep: bool = True, config: Path | str = DEFAULT_CONFIG
) -> Iterator[tuple[Process, int]]:
    """The SITL for the length of a ``with``, its log ``work/sitl.log``."""
    proc, port = start_sitl(*extra, config=config, log=work / "sitl.log", lockstep=lockstep)
    try:
        yield proc, port
    finally:
        proc.stop()


@contextmanager
def running_daemon(
    board_port: int,
    gcs_port: int,
    work: Path,
    *extra: str,
    config: Path | str = DEFAULT_CONFIG,
    env: dict[str, str] | None = None,
    memory_capped: bool = False,
) -> Iterator[Process]:
    """The daemon for the length of a ``with``, its log ``work/daemon.log``."""
    proc = start_daemon(
        board_port,
        gcs_port,
        work,
        *extra,
        config=config,
        log=work / "daemon.log",
        env=env,
        memory_capped=memory_capped,
    )
    try:
        yield proc
    finally:
        proc.stop()
