"""``autopilot-mission``: a ground-station tool for scripts and pre-dive checks.

    autopilot-mission [--link URL] upload FILE      YAML, QGC WPL 110 (.waypoints) or .plan
    autopilot-mission [--link URL] download [--out FILE]
    autopilot-mission [--link URL] clear
    autopilot-mission [--link URL] start [--first SEQ]   arm and start the mission
    autopilot-mission [--link URL] status

``--link`` defaults to udpin:0.0.0.0:14550, where the autopilot sends to by default (its
``service.gcs_links``). Exit status: 0 done, 1 the vehicle refused or did not answer (or has no
mission to download into a file), 2 a bad file or argument (the message names the file and line
or field).

``upload`` checks the whole file before any link opens. A file with no mission items (a
waypoint file with only its header or its home line, a .plan with no items, a YAML file with
no set-points) is refused rather than sent: uploading nothing would clear the stored mission,
which is what ``clear`` is for.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from pymavlink import mavutil

from autopilot.errors import AutopilotError, MissionError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED, is_home, setpoints
from autopilot_tools.ground.gcs import GcsError, GroundStation
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.ground.missionfile.plan import write_plan
from autopilot_tools.ground.missionfile.wpl import write_waypoints
from autopilot_tools.ground.missionfile.yamlfile import write_yaml_mission

DEFAULT_LINK = "udpin:0.0.0.0:14550"
HEARTBEAT_TIMEOUT_S = 10.0
RESULT_NAMES = {k: v.name for k, v in mavlink2.enums["MAV_MISSION_RESULT"].items()}
COMMAND_RESULTS = {k: v.name for k, v in mavlink2.enums["MAV_RESULT"].items()}
STATES = {k: v.name for k, v in mavlink2.enums["MISSION_STATE"].items()}


def _result(code: int) -> str:
    return str(RESULT_NAMES.get(code, code))


def upload(gcs: GroundStation, args: argparse.Namespace) -> int:
    items = load_mission(args.file)
    result = gcs.upload(items)
    if result != MAV_MISSION_ACCEPTED:
        detail = "; ".join(gcs.statustexts[-2:])
        print(f"upload refused: {_result(result)}" + (f" ({detail})" if detail else ""))
        return 1
    flown = setpoints(items)
    print(f"uploaded {len(items)} items ({len(flown)} set-points) from {args.file}")
    return 0


def download(gcs: GroundStation, args: argparse.Namespace) -> int:
    items = gcs.download()
    if args.out and not items:
        print(f"the vehicle has no mission: nothing written to {args.out}")
        return 1
    if args.out:
        out = Path(args.out)
        if out.suffix in (".yaml", ".yml"):
            write_yaml_mission(out, items)
        elif out.suffix == ".plan":
            write_plan(out, items)
        else:
            write_waypoints(out, items)
        print(f"downloaded {len(items)} items to {out}")
        return 0
    for item in items:
        if is_home(item):
            print(f"{item.seq:3d}  home (not flown)")
        else:
            band = item.param2 if item.param2 > 0 else 0.2
            print(f"{item.seq:3d}  depth {-item.z:.2f} m  hold {item.param1:g} s  band ±{band:g} m")
    return 0


def clear(gcs: GroundStation, args: argparse.Namespace) -> int:
    result = gcs.clear()
    print("cleared" if result == MAV_MISSION_ACCEPTED else f"clear refused: {_result(result)}")
    return 0 if result == MAV_MISSION_ACCEPTED else 1


def start(gcs: GroundStation, args: argparse.Namespace) -> int:
    for what, result in (("arm", gcs.arm(True)), ("start", gcs.mission_start(args.first))):
        if result != mavlink2.MAV_RESULT_ACCEPTED:
            detail = "; ".join(gcs.statustexts[-2:])
            print(f"{what} refused: {COMMAND_RESULTS.get(result, result)} {detail}".rstrip())
            return 1
    print(f"armed; mission started at item {args.first}")
    return 0


def status(gcs: GroundStation, args: argparse.Namespace) -> int:
    hb = gcs.wait_heartbeat(HEARTBEAT_TIMEOUT_S)
    current = gcs.wait("MISSION_CURRENT", 3.0)
    position = gcs.wait("GLOBAL_POSITION_INT", 3.0)
    armed = "armed" if hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
    state = mavlink2.enums["MAV_STATE"][hb.system_status].name
    mode = mavutil.mode_string_v10(hb)
    print(f"vehicle {gcs.target_system}: {mode} ({hb.custom_mode}), {armed}, {state}")
    if position is not None:
        print(f"depth {-position.relative_alt / 1000:.2f} m")
    if current is not None:
        phase = STATES.get(current.mission_state, current.mission_state)
        print(f"mission item {current.seq} of {current.total}, {phase}")
    for text in gcs.statustexts[-5:]:
        print(f"  {text}")
    return 0


COMMANDS = {
    "upload": upload,
    "download": download,
    "clear": clear,
    "start": start,
    "status": status,
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="autopilot-mission", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--link", default=DEFAULT_LINK, help=f"MAVLink URL (default {DEFAULT_LINK})"
    )
    parser.add_argument(
        "--timeout", type=float, default=HEARTBEAT_TIMEOUT_S, help="seconds to wait for the vehicle"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    up = sub.add_parser("upload", help="upload a mission file")
    up.add_argument("file")
    down = sub.add_parser("download", help="print the stored mission or save it")
    down.add_argument("--out", help="file to write (.yaml, .plan or .waypoints)")
    sub.add_parser("clear", help="clear the stored mission (an upload never does)")
    go = sub.add_parser("start", help="arm and start the mission")
    go.add_argument("--first", type=int, default=0, help="item to start at")
    sub.add_parser("status", help="mode, arming, depth and mission progress")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "upload":
        try:
            load_mission(args.file)  # a bad file stops here, before any link opens
        except MissionError as exc:
            print(f"autopilot-mission: {exc}", file=sys.stderr)
            return 2
    try:
        gcs = GroundStation(args.link)
    except (OSError, ValueError) as exc:
        print(f"autopilot-mission: cannot open {args.link}: {exc}", file=sys.stderr)
        return 2
    try:
        gcs.wait_heartbeat(args.timeout)
        return COMMANDS[args.command](gcs, args)
    except GcsError as exc:
        print(f"autopilot-mission: {exc}", file=sys.stderr)
        return 1
    except AutopilotError as exc:
        print(f"autopilot-mission: {exc}", file=sys.stderr)
        return 2
    finally:
        gcs.close()


if __name__ == "__main__":
    raise SystemExit(main())
