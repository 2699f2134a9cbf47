"""``autopilot-mission``: a ground station for scripts and pre-dive checks.

    autopilot-mission [--link URL] upload FILE|NAME       YAML, .waypoints, .plan, or a packaged
                                                          mission by name (tank_test)
    autopilot-mission [--link URL] download [--out FILE]  print the stored mission, or write it
                                                          as .yaml, .plan or .waypoints
    autopilot-mission [--link URL] clear
    autopilot-mission [--link URL] start [--first SEQ] [--follow]   arm and start the mission
    autopilot-mission [--link URL] status                 mode, depth, mission, pre-arm checks
    autopilot-mission [--link URL] arm
    autopilot-mission [--link URL] disarm [--force]
    autopilot-mission [--link URL] mode NAME|NUMBER       STANDBY, DEPTH_HOLD, AUTO, SURFACE
    autopilot-mission [--link URL] param get NAME | param set NAME VALUE | param list

It is a ground station while it runs: from the moment it can reach the vehicle it sends a
HEARTBEAT (MAV_TYPE_GCS) every second, which the vehicle's GCS failsafe counts, so the vehicle
never sees a ground station vanish in the middle of a command. When the tool exits its
heartbeats stop like any ground station's: an armed vehicle whose FS_GCS_ACTION is hold or
surface acts on the loss FS_GCS_TOUT later, unless another ground station is connected
(``start`` says so); ``start --follow`` stays connected until the mission completes.

``--link`` defaults to udpin:0.0.0.0:14550, where the autopilot sends by default
(``service.gcs_links``). One program at a time can listen on a UDP port; beside MAVProxy (or
QGroundControl) on 14550, either let MAVProxy pass the link on,

    mavproxy.py --master=udpin:127.0.0.1:14550 --out udp:127.0.0.1:14551
    autopilot-mission --link udpin:127.0.0.1:14551 status

or give the autopilot a second ground-station link (``--gcs`` is repeatable; or list both in
``service.gcs_links``):

    autopilot --gcs udpout:127.0.0.1:14550 --gcs udpout:127.0.0.1:14551
    autopilot-mission --link udpin:127.0.0.1:14551 status

A refused command prints the MAVLink result and the reason the vehicle gave in its STATUSTEXT
(``start refused: DENIED: AUTO refused: failsafe gcs is latched``). ``status`` runs the
vehicle's pre-arm checks (MAV_CMD_RUN_PREARM_CHECKS) and prints every reason arming would be
refused, latched failsafes first.

Exit status: 0 done; 1 the vehicle refused or did not answer, or its mission cannot be written
as asked (none stored, or the format cannot carry it: the message names the one reason);
2 bad input — a bad file, name, value or option, or a link that cannot be opened (its port
taken) — named in the message with the file and line or field, before any link opens.

``upload`` checks the whole file first. A file with no mission items (a waypoint file with only
its header or its home line, a .plan with no items, a YAML file with no set-points) is refused
rather than sent: uploading nothing would clear the stored mission, which is what ``clear`` is
for.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink import mavutil

from autopilot import cli
from autopilot.config import load_config
from autopilot.config.failsafe import GCS_ACTIONS
from autopilot.core.vehicle.modes import Mode
from autopilot.errors import ConfigError, MissionError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import (
    MAV_CMD_NAV_IDENTIFY,
    MAV_MISSION_ACCEPTED,
    MissionItem,
    float32,
    is_home,
    setpoints,
)
from autopilot.resources import DEFAULT_CONFIG, resolve_mission
from autopilot_tools.ground.gcs import (
    Answer,
    GcsError,
    GroundStation,
    NoHeartbeatError,
    PortTakenError,
    udp_listen_address,
)
from autopilot_tools.ground.missionfile import load_mission, output_format, write_mission
from autopilot_tools.ground.missionfile.numbertext import float_text

DEFAULT_LINK = "udpin:0.0.0.0:14550"
HEARTBEAT_TIMEOUT_S = 10.0
HEARTBEAT_PERIOD_S = 1.0
"""The rate the MAVLink heartbeat protocol asks of every component (1 Hz)."""
FORCE_MAGIC = 21196
"""param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces it (common.xml)."""
FOLLOW_EVERY_S = 10.0
"""Vehicle seconds between ``start --follow``'s progress lines."""
EXIT_DONE, EXIT_REFUSED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
PARAM_ID_LEN = 16
MISSION_RESULTS = {k: v.name for k, v in mavlink2.enums["MAV_MISSION_RESULT"].items()}
STATES = {
    k: v.name.removeprefix("MISSION_STATE_") for k, v in mavlink2.enums["MISSION_STATE"].items()
}
NO_MISSION_TOTAL = 65535
"""MISSION_CURRENT.total when no mission is stored (common.xml: UINT16_MAX)."""
CLEAR_HINT = (
    "to clear a latched failsafe: autopilot-mission disarm, then autopilot-mission mode STANDBY"
)

Command = Callable[[GroundStation, argparse.Namespace, Any], int]


def _refused(what: str, answer: Answer) -> int:
    """Print a refusal with the vehicle's reasons; the exit status for it."""
    reasons = "; ".join(answer.texts)
    print(f"{what} refused: {answer.result_name}" + (f": {reasons}" if reasons else ""))
    if "latched" in reasons:
        print(f"  {CLEAR_HINT}")
    return EXIT_REFUSED


def _mission_refused(what: str, result: int, texts: Sequence[str]) -> int:
    reasons = "; ".join(texts)
    name = MISSION_RESULTS.get(result, str(result))
    print(f"{what} refused: {name}" + (f": {reasons}" if reasons else ""))
    return EXIT_REFUSED


# ---- missions ---------------------------------------------------------------------------
def upload(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    items: tuple[MissionItem, ...] = args.items
    mark = len(gcs.statustexts)
    result = gcs.upload(items)
    if result != MAV_MISSION_ACCEPTED:
        gcs.wait_text(len(gcs.statustexts))
        return _mission_refused("upload", result, gcs.statustexts[mark:])
    flown = setpoints(items)
    print(f"uploaded {len(items)} items ({len(flown)} set-points) from {args.source}")
    return EXIT_DONE


def _describe(item: MissionItem) -> str:
    if is_home(item):
        return "home (not flown)"
    band = f"band ±{float_text(item.param2)} m" if item.param2 > 0 else "band default"
    if item.command == MAV_CMD_NAV_IDENTIFY:
        return (
            f"identify at {-item.z:.2f} m: steps ±{float_text(item.param3)} N sum, "
            f"±{float_text(item.param4)} N difference for {item.param1:g} s  {band}"
        )
    return f"depth {-item.z:.2f} m  hold {item.param1:g} s  {band}"


def download(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    items = gcs.download()
    if args.out is None:
        for item in items:
            print(f"{item.seq:3d}  {_describe(item)}")
        return EXIT_DONE
    if not items:
        print(f"the vehicle has no mission: nothing written to {args.out}")
        return EXIT_REFUSED
    try:
        out = write_mission(args.out, items)
    except MissionError as exc:
        print(f"cannot write {args.out}: {exc}")
        return EXIT_REFUSED
    print(f"downloaded {len(items)} items to {out}")
    return EXIT_DONE


def clear(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    mark = len(gcs.statustexts)
    result = gcs.clear()
    if result != MAV_MISSION_ACCEPTED:
        gcs.wait_text(len(gcs.statustexts))
        return _mission_refused("clear", result, gcs.statustexts[mark:])
    print("cleared")
    return EXIT_DONE


# ---- flying -----------------------------------------------------------------------------
def start(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    armed = gcs.ask(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    if not armed.accepted:
        return _refused("arm", armed)
    started = gcs.ask(mavlink2.MAV_CMD_MISSION_START, float(args.first), 0.0)
    if not started.accepted:
        return _refused("start", started)
    said = [t for t in started.texts if t.startswith("mission started")]
    print("armed; " + (said[-1] if said else f"mission started at item {args.first}"))
    if args.follow:
        return follow(gcs)
    _warn_about_leaving(gcs)
    return EXIT_DONE


def _warn_about_leaving(gcs: GroundStation) -> None:
    """Say what the vehicle's GCS failsafe will do when this station's heartbeats stop."""
    try:
        action, timeout_s = gcs.param("FS_GCS_ACTION"), gcs.param("FS_GCS_TOUT")
    except GcsError:
        return  # no answer: the note is a courtesy, the command itself is done
    if action is None or timeout_s is None or not 0 <= int(action) < len(GCS_ACTIONS):
        return
    name = GCS_ACTIONS[int(action)]
    if name in ("hold", "surface"):
        print(
            "note: this tool's heartbeats stop when it exits: unless another ground station is\n"
            f"  connected, the vehicle's GCS failsafe ({name}) acts {timeout_s:g} s later "
            "(FS_GCS_ACTION, FS_GCS_TOUT);\n  autopilot-mission start --follow stays connected"
        )


def follow(gcs: GroundStation) -> int:
    """Stay connected, printing what the vehicle says and where it is, until the mission
    completes (0), or the vehicle disarms or surfaces (1)."""
    seen = len(gcs.statustexts)
    item: int | None = None
    next_line_ms: int | None = None
    try:
        while True:
            msg = gcs.recv(1.0)
            for text in gcs.statustexts[seen:]:
                print(f"  vehicle: {text}")
            seen = len(gcs.statustexts)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "MISSION_CURRENT":
                if msg.mission_state == mavlink2.MISSION_STATE_COMPLETE:
                    print("mission complete; the vehicle holds its depth")
                    _warn_about_leaving(gcs)
                    return EXIT_DONE
                item = int(msg.seq)
            elif kind == "HEARTBEAT" and msg.type == mavlink2.MAV_TYPE_SUBMARINE:
                stopped = _stopped(msg)
                if stopped is not None:
                    print(stopped)
                    return EXIT_REFUSED
            elif kind == "GLOBAL_POSITION_INT" and (
                next_line_ms is None or msg.time_boot_ms >= next_line_ms
            ):
                next_line_ms = msg.time_boot_ms + int(FOLLOW_EVERY_S * 1000)
                where = f"item {item}, " if item is not None else ""
                print(f"  {where}depth {_depth_m(msg):.2f} m")
    except KeyboardInterrupt:
        print("\nleft the mission flying")
        _warn_about_leaving(gcs)
        return EXIT_INTERRUPTED


def _stopped(hb: Any) -> str | None:
    """Why the vehicle's heartbeat says the mission is over before it completed, or None."""
    if not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED:
        return "the vehicle disarmed before the mission completed"
    if hb.custom_mode == Mode.SURFACE:
        return f"the vehicle is in {Mode.SURFACE.shown}: the mission stopped"
    return None


def arm(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    answer = gcs.ask(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    if not answer.accepted:
        return _refused("arm", answer)
    print("armed")
    return EXIT_DONE


def disarm(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    force = float(FORCE_MAGIC) if args.force else 0.0
    answer = gcs.ask(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, force)
    if not answer.accepted:
        return _refused("disarm", answer)
    print("disarmed")
    return EXIT_DONE


def known_mode(number: int) -> Mode | None:
    try:
        return Mode(number)
    except ValueError:
        return None


def parse_mode(text: str) -> Mode | None:
    """A mode by name (the vehicle's or ArduSub's, :meth:`Mode.from_name`) or by number."""
    return known_mode(int(text)) if text.isdigit() else Mode.from_name(text)


def mode(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    wanted: Mode = args.mode_value
    answer = gcs.ask(
        mavlink2.MAV_CMD_DO_SET_MODE,
        float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
        float(wanted.value),
    )
    if not answer.accepted:
        return _refused(f"mode {wanted.shown}", answer)
    for text in answer.texts:
        if text != f"mode {wanted.shown}":
            print(f"  vehicle: {text}")
    print(f"mode {wanted.shown}")
    return EXIT_DONE


# ---- parameters -------------------------------------------------------------------------
def param(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    if args.action == "list":
        for name, value in gcs.params().items():
            print(f"{name:16} {float_text(value)}")
        return EXIT_DONE
    before = gcs.param(args.name)
    if before is None:
        print(f"the vehicle has no parameter {args.name}")
        return EXIT_REFUSED
    if args.action == "get":
        print(f"{args.name} = {float_text(before)}")
        return EXIT_DONE
    mark = len(gcs.statustexts)
    now = gcs.set_param(args.name, args.value)
    if now != float32(args.value):
        gcs.wait_text(len(gcs.statustexts))
        reasons = "; ".join(gcs.statustexts[mark:])
        print(
            f"param set refused: {args.name} stays {float_text(now)}"
            + (f": {reasons}" if reasons else "")
        )
        return EXIT_REFUSED
    print(f"{args.name} = {float_text(now)} (was {float_text(before)})")
    return EXIT_DONE


# ---- status -----------------------------------------------------------------------------
def _depth_m(position: Any) -> float:
    """GLOBAL_POSITION_INT's depth (ArduSub's altitude = −depth), as it prints (no −0.00)."""
    return float(round(-position.relative_alt / 1000, 2)) + 0.0


def _mode_text(hb: Any) -> str:
    known = known_mode(hb.custom_mode)
    if known is not None:
        return known.shown
    return f"{mavutil.mode_string_v10(hb)} ({hb.custom_mode})"


def status(gcs: GroundStation, args: argparse.Namespace, hb: Any) -> int:
    before = len(gcs.statustexts)
    armed = "armed" if hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
    state = mavlink2.enums["MAV_STATE"][hb.system_status].name.removeprefix("MAV_STATE_")
    print(f"vehicle {gcs.target_system}: {_mode_text(hb)}, {armed}, {state}")
    position = gcs.request(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    if position is not None:
        print(f"depth {_depth_m(position):.2f} m")
    current = gcs.request(mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT)
    if current is not None:
        if current.total == NO_MISSION_TOTAL or current.mission_state == (
            mavlink2.MISSION_STATE_NO_MISSION
        ):
            print("mission: none stored")
        else:
            phase = STATES.get(current.mission_state, str(current.mission_state)).lower()
            print(f"mission: item {current.seq} of {current.total}, {phase.replace('_', ' ')}")
    others = gcs.statustexts[before:]
    checks = gcs.ask(mavlink2.MAV_CMD_RUN_PREARM_CHECKS, settle=False)  # texts, then the ACK
    prearm = [t for t in checks.texts if t.startswith("PreArm:")]
    others += [t for t in checks.texts if not t.startswith("PreArm:")]
    if not checks.accepted:
        print(f"pre-arm checks: not run by the vehicle ({checks.result_name})")
    elif prearm == ["PreArm: checks passed"]:
        print(
            "arming: ready (PreArm: checks passed)"
            if armed == "disarmed"
            else ("pre-arm checks: passed")
        )
    else:
        print("arming would be refused:" if armed == "disarmed" else "pre-arm checks:")
        latched = [t for t in prearm if t.startswith("PreArm: failsafe")]
        for text in [*latched, *(t for t in prearm if t not in latched)]:
            print(f"  {text}")
        if latched:
            print(f"  {CLEAR_HINT}")
    for text in others:
        print(f"  vehicle: {text}")
    return EXIT_DONE


COMMANDS: dict[str, Command] = {
    "upload": upload,
    "download": download,
    "clear": clear,
    "start": start,
    "status": status,
    "arm": arm,
    "disarm": disarm,
    "mode": mode,
    "param": param,
}


def build_parser() -> argparse.ArgumentParser:
    parser = cli.parser("autopilot-mission", __doc__, details=True)
    parser.add_argument(
        "--link",
        default=DEFAULT_LINK,
        help="MAVLink URL of the vehicle: udpin:HOST:PORT (listen), udpout:HOST:PORT, "
        "tcp:HOST:PORT or serial:DEVICE:BAUD",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=HEARTBEAT_TIMEOUT_S,
        help="seconds to wait for the vehicle's first heartbeat",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    up = cli.subcommand(sub, "upload", "upload a mission file or a packaged mission")
    up.add_argument(
        "file", metavar="FILE|NAME", help="YAML, .waypoints or .plan; or a packaged mission's name"
    )
    down = cli.subcommand(sub, "download", "print the stored mission, or write it to a file")
    down.add_argument(
        "--out", help="file to write: .yaml (or .yml), .plan or .waypoints (default: print)"
    )
    cli.subcommand(sub, "clear", "clear the stored mission (an upload never does)")
    go = cli.subcommand(sub, "start", "arm and start the mission")
    go.add_argument("--first", type=int, default=0, help="item to start at")
    go.add_argument(
        "--follow",
        action="store_true",
        help="stay connected, printing what the vehicle says, until the mission completes",
    )
    cli.subcommand(sub, "status", "mode, arming, depth, mission progress and pre-arm checks")
    cli.subcommand(sub, "arm", "arm the thrusters")
    off = cli.subcommand(sub, "disarm", "disarm (STANDBY)")
    off.add_argument(
        "--force", action="store_true", help="force it (param2 = 21196, MAVLink's magic number)"
    )
    change = cli.subcommand(sub, "mode", "change the flight mode")
    change.add_argument(
        "mode",
        metavar="NAME|NUMBER",
        help="STANDBY, DEPTH_HOLD, AUTO or SURFACE, ArduSub's STABILIZE, MANUAL or ALT_HOLD, "
        "or the custom mode number",
    )
    params = cli.subcommand(sub, "param", "read or change parameters")
    actions = params.add_subparsers(dest="action", required=True, metavar="ACTION")
    get = cli.subcommand(actions, "get", "print one parameter")
    get.add_argument("name", metavar="NAME", help="parameter name, e.g. MPC_RW")
    put = cli.subcommand(actions, "set", "change one parameter")
    put.add_argument("name", metavar="NAME", help="parameter name, e.g. MPC_RW")
    put.add_argument("value", metavar="VALUE", help="new value")
    cli.subcommand(actions, "list", "print every parameter")
    return parser


def prepare(args: argparse.Namespace) -> str | None:
    """Check and convert the arguments before any link opens; the reason they are bad, or None."""
    if args.command == "upload":
        try:
            path = resolve_mission(args.file)
            args.items = load_mission(path)
        except (MissionError, ConfigError) as exc:
            return str(exc)
        args.source = args.file if str(path) == args.file else f"{args.file} ({path})"
    if args.command == "download" and args.out is not None:
        try:
            output_format(args.out)
        except MissionError as exc:
            return str(exc)
    if args.command == "mode":
        args.mode_value = parse_mode(args.mode)
        if args.mode_value is None:
            names = ", ".join(m.shown for m in Mode)
            return f"unknown mode {args.mode!r}; the modes are {names}, or their numbers"
    if args.command == "param" and args.action != "list":
        name = args.name
        if not (0 < len(name) <= PARAM_ID_LEN and name.isascii() and name.isprintable()):
            return f"{name!r} is not a parameter name (1 to {PARAM_ID_LEN} ASCII characters)"
        if args.action == "set":
            try:
                args.value = float(args.value)
            except ValueError:
                return f"{args.value!r} is not a number"
            if not math.isfinite(args.value):
                return f"{args.value} is not a finite number"
    return None


def _link_hints(url: str) -> list[str]:
    """What to check when no heartbeat came on ``url``."""
    listen = udp_listen_address(url)
    if listen is None:
        return [f"is the autopilot reachable on {url}, with a ground-station link there?"]
    try:
        sends_to = ", ".join(load_config(DEFAULT_CONFIG).service.gcs_links)
    except ConfigError:
        sends_to = "udpout:127.0.0.1:14550"
    return [
        f"the autopilot sends to {sends_to} unless its --gcs or service.gcs_links say otherwise: "
        f"is it running, and sending to UDP port {listen[1]}?",
        "another program that listens on the same port (a ground station such as MAVProxy or "
        "QGroundControl) takes the vehicle's messages: see autopilot-mission --help, "
        '"beside MAVProxy"',
    ]


def _port_taken(exc: PortTakenError) -> str:
    return (
        f"{exc}, probably a ground station such as MAVProxy or QGroundControl (the autopilot "
        "sends to 127.0.0.1:14550 by default, where they listen). Close it, or work beside it:"
        "\n  mavproxy.py ... --out udp:127.0.0.1:14551, and here --link udpin:127.0.0.1:14551;"
        "\n  or a second link of the autopilot, autopilot ... --gcs udpout:127.0.0.1:14550 "
        "--gcs udpout:127.0.0.1:14551, and here --link udpin:127.0.0.1:14551."
        '\n  (autopilot-mission --help, README "Running it by hand")'
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    problem = prepare(args)
    if problem is not None:
        print(f"autopilot-mission: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        gcs = GroundStation(args.link, heartbeat_period_s=HEARTBEAT_PERIOD_S)
    except PortTakenError as exc:
        print(f"autopilot-mission: {args.link}: {_port_taken(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (OSError, ValueError) as exc:
        print(f"autopilot-mission: cannot open {args.link}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        hb = gcs.wait_heartbeat(args.timeout)
        return COMMANDS[args.command](gcs, args, hb)
    except NoHeartbeatError as exc:
        hints = "".join(f"\n  {hint}" for hint in _link_hints(exc.url))
        print(f"autopilot-mission: {exc}{hints}", file=sys.stderr)
        return EXIT_REFUSED
    except GcsError as exc:
        print(f"autopilot-mission: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        gcs.close()


if __name__ == "__main__":
    raise SystemExit(main())
