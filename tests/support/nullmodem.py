"""A null-modem cable between two pseudo-terminals, as socat's ``pty,link=…`` pair makes one.

    python -m tests.support.nullmodem LINK_A LINK_B

Creates two pseudo-terminal pairs, sets both lines raw, makes LINK_A and LINK_B symlinks to
their terminal ends, prints ``nullmodem ready``, and copies bytes between the two master ends.
SIGTERM (or SIGKILL) is the cable pulled out: the masters close and both ends see the hang-up.
Started again with the same names, it is the cable plugged back in (new terminals, same links).
"""

from __future__ import annotations

import contextlib
import os
import re
import selectors
import signal
import sys
import tty
from dataclasses import dataclass
from pathlib import Path

from autopilot_tools.processes import Process

CHUNK = 4096


def main() -> int:
    links = [Path(arg) for arg in sys.argv[1:3]]
    pairs = [os.openpty() for _ in links]
    for (_, terminal), link in zip(pairs, links, strict=True):
        tty.setraw(terminal)
        with contextlib.suppress(FileNotFoundError):
            link.unlink()
        link.symlink_to(os.ttyname(terminal))
    masters = [master for master, _ in pairs]
    for master in masters:
        os.set_blocking(master, False)
    other = {masters[0]: masters[1], masters[1]: masters[0]}
    selector = selectors.DefaultSelector()
    for master in masters:
        selector.register(master, selectors.EVENT_READ)
    running = True

    def stop(_signum: int, _frame: object) -> None:
        nonlocal running
        running = False

    signal.signal(signal.SIGTERM, stop)
    print("nullmodem ready", flush=True)
    while running:
        for key, _ in selector.select(timeout=0.2):
            master = int(key.fd)  # type: ignore[arg-type]
            try:
                data = os.read(master, CHUNK)
            except BlockingIOError:
                continue
            except OSError:  # nobody holds that end open right now
                continue
            with contextlib.suppress(BlockingIOError, OSError):
                os.write(other[master], data)
    for link in links:
        with contextlib.suppress(FileNotFoundError):
            link.unlink()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


BAUD = 115200


SITL_READY = re.compile(r"SITL ready: serial:")


@dataclass
class Cable:
    """The null modem between the SITL's and the daemon's terminal links."""

    tmp_path: Path
    board: Path
    autopilot: Path
    proc: Process | None = None

    def plug(self) -> None:
        self.proc = Process(
            [sys.executable, "-m", "tests.support.nullmodem", str(self.board), str(self.autopilot)],
            self.tmp_path / "nullmodem.log",
        )
        assert "nullmodem ready" in self.proc.read_line(), self.proc.log()
        self.proc.drain_stdout()

    def pull(self) -> None:
        if self.proc is not None:
            self.proc.stop(signal.SIGTERM)
            self.proc = None
