"""A UDP relay between the SITL board and the daemon that can mix extra datagrams into the wire.

    python -m tests.support.relay --sitl PORT

The daemon's vehicle link is ``udpout:127.0.0.1:AP`` to the relay, which forwards both ways to
the SITL's ``udpin`` port. Every datagram sent to the relay's INJECT port is passed on to the
daemon from the AP socket, so the daemon sees it come from its board's address, interleaved
with the genuine sensor stream: a noisy or hostile wire, not a second peer. Prints
``relay ready: ap=AP inject=INJECT`` once bound; SIGTERM stops it and prints its counts.

A separate process, so the lockstep loop never waits for the test's own Python to get the GIL.
"""

from __future__ import annotations

import argparse
import selectors
import signal
import socket
import sys

HOST = "127.0.0.1"
MAX_DATAGRAM = 65536


def _bound() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.setblocking(False)
    return sock


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sitl", type=int, required=True, help="the SITL's udpin port")
    args = parser.parse_args()
    sitl_address = (HOST, args.sitl)
    to_sitl, to_ap, inject = _bound(), _bound(), _bound()
    selector = selectors.DefaultSelector()
    for sock in (to_sitl, to_ap, inject):
        selector.register(sock, selectors.EVENT_READ)
    running = True

    def stop(_signum: int, _frame: object) -> None:
        nonlocal running
        running = False

    signal.signal(signal.SIGTERM, stop)
    print(f"relay ready: ap={to_ap.getsockname()[1]} inject={inject.getsockname()[1]}", flush=True)
    daemon: tuple[str, int] | None = None
    counts = {"to_daemon": 0, "to_sitl": 0, "injected": 0, "not_sent": 0}
    while running:
        for key, _ in selector.select(timeout=0.2):
            sock = key.fileobj
            assert isinstance(sock, socket.socket)
            try:
                data, source = sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                continue
            try:
                if sock is to_ap:
                    daemon = source
                    to_sitl.sendto(data, sitl_address)
                    counts["to_sitl"] += 1
                elif daemon is None:
                    counts["not_sent"] += 1
                elif sock is to_sitl:
                    to_ap.sendto(data, daemon)
                    counts["to_daemon"] += 1
                else:
                    to_ap.sendto(data, daemon)
                    counts["injected"] += 1
            except OSError:
                counts["not_sent"] += 1
    print(f"relay stopped: {counts}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
