"""``python -m autopilot_tools.bench.flood``: flood a ground-station port while the SITL flies.

    python -m autopilot_tools.bench.flood [--seconds 10] [--rate 20000] [--scenario NAME ...]
    python -m autopilot_tools.bench.flood flood --target HOST:PORT --rate R --seconds S
                                          [--sources N] [--kind KIND]

For each scenario: the real-time SITL, the daemon, and a listening ground-station socket start;
after the daemon is flying (calibrated, samples flowing) a separate flooder process sends
datagrams at the daemon's ground-station port for ``--seconds``; then everything stops and
the figures are printed: datagrams/s the flooder achieved, what the daemon parsed, dropped and
rejected (its link counters), what the kernel dropped at the daemon's socket, the latency from
the board publishing a sample to the daemon's command for it (SITL, wall clock: p50, p99, max),
samples the board saw unanswered, and samples missing from the daemon's run log.

Kinds: ``heartbeat`` (a valid GCS heartbeat), ``param-list`` (PARAM_REQUEST_LIST: each asks for
every parameter back, the amplifier), ``packed`` (as many PARAM_REQUEST_LIST frames as fit in
one datagram), ``noise`` (random bytes). ``--sources`` spreads the flood over that many source
ports (what spoofed addresses look like to the daemon).
"""

from __future__ import annotations

import argparse
import itertools
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.runlog import read_run_log
from autopilot_tools.processes import start_daemon, start_sitl, stop

KINDS = ("heartbeat", "param-list", "packed", "noise")
SCENARIOS = {
    "none": ("heartbeat", 1, 0.0),
    "heartbeat-1": ("heartbeat", 1, 1.0),
    "param-list-1": ("param-list", 1, 1.0),
    "param-list-64": ("param-list", 64, 1.0),
    "packed-64": ("packed", 64, 1.0),
    "noise-64": ("noise", 64, 1.0),
}
"""name → (kind, sources, share of --rate)."""
SAMPLE_S = 0.1
STAMP_TOL_S = 1e-6
SETTLE_TIMEOUT_S = 30.0
BATCH = 64
SITL_TIMING = re.compile(
    r"command latency over (\d+) answered samples: p50 ([\d.]+) ms, p99 ([\d.]+) ms, "
    r"max ([\d.]+) ms; (\d+) unanswered"
)
LINK_CLOSED = re.compile(
    r"gcs0 link closed: in (\d+) messages \((\d+) bytes\), (\d+) dropped, (\d+) bad, "
    r"(\d+) refused"
)


def payload(kind: str, seq: int, per_datagram: int | None = None) -> bytes:
    encoder = mavlink2.MAVLink(None, srcSystem=200 + seq % 50, srcComponent=190)
    encoder.seq = seq % 256
    if kind == "heartbeat":
        return bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(encoder))
    request = bytes(mavlink2.MAVLink_param_request_list_message(1, 1).pack(encoder))
    if kind == "param-list":
        return request
    if kind == "packed":
        return request * (per_datagram or 1400 // len(request))
    return os.urandom(64 + seq % 200)


def flood(
    target: tuple[str, int],
    rate: float,
    seconds: float,
    sources: int,
    kind: str,
    per_datagram: int | None = None,
) -> str:
    """Send ``rate`` datagrams/s for ``seconds``; returns the report line. ``per_datagram``:
    requests in a ``packed`` datagram (default: as many as fit in 1400 bytes). Small datagrams
    matter: the kernel admits a datagram while its size still fits the socket's buffer, so a
    flood of big ones leaves room for a small heartbeat and one of small ones does not."""
    socks = []
    for _ in range(sources):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        socks.append(sock)
    datagrams = [payload(kind, i, per_datagram) for i in range(256)]
    sent = refused = 0
    started = time.monotonic()
    end = started + seconds
    while (now := time.monotonic()) < end:
        due = int((now - started) * rate) - sent - refused
        if due <= 0:
            time.sleep(0.0005)  # pacing the flood to its rate, not waiting for an event
            continue
        for i in range(min(due, BATCH)):
            n = sent + refused + i
            try:
                socks[n % sources].sendto(datagrams[n % len(datagrams)], target)
                sent += 1
            except OSError:  # the kernel's send buffer is full: counted, not retried
                refused += 1
    elapsed = time.monotonic() - started
    for sock in socks:
        sock.close()
    return (
        f"flood sent {sent} datagrams in {elapsed:.2f} s ({sent / elapsed:.0f}/s), "
        f"{refused} refused"
    )


@dataclass
class Figures:
    scenario: str
    flood: str
    parsed: int
    dropped: int
    bad: int
    kernel_drops: int | None
    latency: str
    unanswered: int
    samples: int
    missed: int
    tracebacks: int

    def __str__(self) -> str:
        kernel = "?" if self.kernel_drops is None else str(self.kernel_drops)
        return (
            f"{self.scenario:14s} {self.flood}\n"
            f"{'':14s} daemon gcs0: {self.parsed} parsed, {self.dropped} dropped by the limits, "
            f"{self.bad} bad; kernel dropped {kernel}\n"
            f"{'':14s} board→command latency {self.latency}; {self.unanswered} unanswered; "
            f"run log {self.samples} samples, {self.missed} missed; tracebacks {self.tracebacks}"
        )


def _kernel_drops(port: int) -> int | None:
    """The drops column of /proc/net/udp, summed over the sockets bound to ``port`` (Linux; a
    udpout link has two, the shared one and the configured ground station's lane)."""
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return None
    drops = [int(f[-1]) for f in map(str.split, lines) if int(f[1].split(":")[1], 16) == port]
    return sum(drops) if drops else None


def run_scenario(name: str, rate: float, seconds: float, workdir: Path) -> Figures:
    kind, sources, share = SCENARIOS[name]
    workdir.mkdir(parents=True, exist_ok=True)
    python = sys.executable
    sitl, port = start_sitl(lockstep=False, log=workdir / "sitl.log")
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(SETTLE_TIMEOUT_S)
    daemon = None
    try:
        daemon = start_daemon(port, gcs.getsockname()[1], workdir, log=workdir / "daemon.log")
        target = _wait_flying(gcs)
        report = "no flood"
        if share > 0:
            flooder = subprocess.run(
                [
                    python,
                    "-m",
                    "autopilot_tools.bench.flood",
                    "flood",
                    "--target",
                    f"{target[0]}:{target[1]}",
                    "--rate",
                    str(rate * share),
                    "--seconds",
                    str(seconds),
                    "--sources",
                    str(sources),
                    "--kind",
                    kind,
                ],
                capture_output=True,
                text=True,
                check=True,
            )
            report = flooder.stdout.strip()
        else:
            time.sleep(seconds)  # the baseline: fly undisturbed for as long
        kernel = _kernel_drops(target[1])
    finally:
        gcs.close()
        stop(sitl)  # the board first: samples after the daemon stops are not its to answer
        if daemon is not None:
            stop(daemon)
    return figures_from_logs(name, report, kernel, workdir)


def _wait_flying(gcs: socket.socket) -> tuple[str, int]:
    """The daemon's ground-station address, once its heartbeat says STANDBY (flying)."""
    decoder = mavlink2.MAVLink(None)
    deadline = time.monotonic() + SETTLE_TIMEOUT_S
    while time.monotonic() < deadline:
        data, address = gcs.recvfrom(65536)
        for msg in decoder.parse_buffer(data) or []:
            if msg.get_type() == "HEARTBEAT" and msg.system_status == mavlink2.MAV_STATE_STANDBY:
                return address[0], int(address[1])
    raise RuntimeError("the daemon did not reach STANDBY")


def figures_from_logs(name: str, report: str, kernel: int | None, workdir: Path) -> Figures:
    daemon_log = (workdir / "daemon.log").read_text(errors="replace")
    sitl_log = (workdir / "sitl.log").read_text(errors="replace")
    link = LINK_CLOSED.search(daemon_log)
    timing = SITL_TIMING.search(sitl_log)
    runs = sorted((workdir / "logs").glob("run-*.csv"))
    stamps = [s.t_s for s in read_run_log(runs[-1])] if runs else []
    missed = sum(
        round((b - a) / SAMPLE_S) - 1
        for a, b in itertools.pairwise(stamps)
        if abs(b - a - SAMPLE_S) > STAMP_TOL_S
    )
    latency = (
        f"p50 {timing.group(2)} ms, p99 {timing.group(3)} ms, max {timing.group(4)} ms"
        if timing
        else "?"
    )
    return Figures(
        scenario=name,
        flood=report,
        parsed=int(link.group(1)) if link else -1,
        dropped=int(link.group(3)) if link else -1,
        bad=int(link.group(4)) if link else -1,
        kernel_drops=kernel,
        latency=latency,
        unanswered=int(timing.group(5)) if timing else -1,
        samples=len(stamps),
        missed=missed,
        tracebacks=daemon_log.count("Traceback"),
    )


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "flood":
        parser = argparse.ArgumentParser(prog="bench_flood flood")
        parser.add_argument("--target", required=True)
        parser.add_argument("--rate", type=float, required=True)
        parser.add_argument("--seconds", type=float, required=True)
        parser.add_argument("--sources", type=int, default=1)
        parser.add_argument("--kind", choices=KINDS, default="heartbeat")
        parser.add_argument("--per-datagram", type=int, help="requests per packed datagram")
        flood_args = parser.parse_args(args_list[1:])
        host, _, port = flood_args.target.rpartition(":")
        print(
            flood(
                (host, int(port)),
                flood_args.rate,
                flood_args.seconds,
                flood_args.sources,
                flood_args.kind,
                flood_args.per_datagram,
            ),
            flush=True,
        )
        return 0
    parser = argparse.ArgumentParser(prog="bench_flood", description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=20000.0, help="datagrams/s to attempt")
    parser.add_argument("--scenario", action="append", choices=sorted(SCENARIOS))
    parser.add_argument("--workdir", type=Path, help="keep the logs here (default: temporary)")
    args = parser.parse_args(args_list)
    with tempfile.TemporaryDirectory(prefix="bench-flood-") as temporary:
        root = args.workdir or Path(temporary)
        for name in args.scenario or list(SCENARIOS):
            print(run_scenario(name, args.rate, args.seconds, root / name), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
