"""``autopilot``: start the onboard service.

    autopilot --config configs/delphin2.yaml [--vehicle URL] [--gcs URL ...]
              [--log-dir DIR] [--state-dir DIR] [--gcs-signing unsigned|required]

A bad config, link URL or signing key, or a state directory that is not a directory and cannot
be made one, stops the program before any link opens, naming file, line, key (or path) and
reason (exit status 2, which systemd does not retry). A state directory that exists but cannot
be written is reported and the service runs: it flies with the stored mission and parameters,
and says so when a change cannot be saved. SIGTERM or SIGINT stops the thrusters, flushes the
logs and exits 0.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import signal
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from autopilot import cli
from autopilot.config import load_config
from autopilot.config.service import SIGNING_MODES
from autopilot.core.control.drag_aware import kernels
from autopilot.errors import AutopilotError, ConfigError, LinkError
from autopilot.linkurl import parse_url
from autopilot.resources import DEFAULT_CONFIG
from autopilot.service.daemon import Autopilot

log = logging.getLogger("autopilot")


def build_parser() -> argparse.ArgumentParser:
    parser = cli.parser("autopilot", __doc__, details=True)
    parser.add_argument(
        "--config",
        default=str(DEFAULT_CONFIG),
        help="vehicle config (YAML)",
    )
    parser.add_argument("--vehicle", help="board link URL (default: service.vehicle_link)")
    parser.add_argument(
        "--gcs",
        action="append",
        help="ground-station link URL, repeatable: one link each, such as udpout:127.0.0.1:14550 "
        "for MAVProxy and udpout:127.0.0.1:14551 for autopilot-mission beside it (default: "
        "service.gcs_links)",
    )
    parser.add_argument("--log-dir", default="runs/logs", help="run log and tlog directory")
    parser.add_argument("--state-dir", default="runs/state", help="mission and parameter store")
    parser.add_argument(
        "--gcs-signing",
        choices=SIGNING_MODES,
        help="MAVLink 2 signing on ground-station links (default: service.gcs_signing)",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return parser


def state_dir_problem(path: Path) -> tuple[str | None, str | None]:
    """(why ``path`` cannot be the state directory, why it is read-only); None where it is fine.

    It is created if missing. It must be a directory the service can list and read: the stored
    mission, parameters and signing key are in it.
    """
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        return "exists and is not a directory", None
    except OSError as exc:
        return f"does not exist and cannot be created: {exc.strerror or exc}", None
    if not path.is_dir():
        return "is not a directory", None
    try:
        os.listdir(path)
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}", None
    try:
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        return None, str(exc.strerror or exc)
    return None, None


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s autopilot %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        config = load_config(args.config)
        for url in [args.vehicle, *(args.gcs or [])]:
            if url is not None:
                parse_url(url)
    except ConfigError as exc:
        print(f"autopilot: {exc}", file=sys.stderr)
        return 2
    except LinkError as exc:
        print(f"autopilot: {exc}", file=sys.stderr)
        return 2
    state_dir = Path(args.state_dir)
    unusable, read_only = state_dir_problem(state_dir)
    if unusable is not None:
        print(f"autopilot: --state-dir {state_dir}: {unusable}", file=sys.stderr)
        return 2
    if read_only is not None:
        log.warning(
            "state directory %s cannot be written (%s): missions and parameters changed now "
            "will not be kept",
            state_dir,
            read_only,
        )
    try:
        service = Autopilot(
            config,
            vehicle_url=args.vehicle,
            gcs_urls=tuple(args.gcs) if args.gcs else None,
            log_dir=Path(args.log_dir),
            state_dir=state_dir,
            gcs_signing=args.gcs_signing,
        )
    except LinkError as exc:  # the signing key: missing, unreadable, malformed, too open
        print(f"autopilot: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the state directory changed since it was checked
        print(f"autopilot: --state-dir {state_dir}: {exc}", file=sys.stderr)
        return 2
    log.info("drag-aware kernels: %s", kernels.IMPLEMENTATION)
    try:
        asyncio.run(_serve(service))
    except AutopilotError as exc:
        log.error("%s", exc)
        return 1
    return 0


async def _serve(service: Autopilot) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    await service.run(stop)


if __name__ == "__main__":
    raise SystemExit(main())
