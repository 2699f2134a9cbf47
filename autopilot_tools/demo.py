"""``autopilot-demo``: the main job — the paper's tank test flown end to end over MAVLink.

Starts the lockstep SITL vehicle and the onboard daemon as separate processes on free UDP
ports, then acts as a ground station: uploads ``configs/missions/tank_test.yaml`` over the
MAVLink mission protocol, arms, starts the mission and follows it to completion, showing
progress. Then it stops both processes (SIGTERM: thrusters to the safe command, logs flushed),
prints the per-set-point summary beside the paper's figures, draws Figs. 4–6 and says where
everything is. Nothing to configure; the options only change what is flown.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from autopilot import cli
from autopilot.config import VehicleConfig, load_config
from autopilot.core.vehicle.mission import Setpoint
from autopilot.errors import AutopilotError, ConfigError, MissionError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED, MissionItem, setpoints
from autopilot.resources import DEFAULT_CONFIG, resolve_mission
from autopilot.runlog import read_run_log
from autopilot_tools.analysis.summary import format_summary, summarise
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.processes import Process, start_daemon, start_sitl, stop

START_TIMEOUT_S = 60.0
MISSION_TIMEOUT_S = 600.0
PROGRESS_EVERY_S = 15.0
"""Simulated seconds between progress lines."""


class DemoError(AutopilotError):
    pass


class Progress:
    """Prints what the ground station hears once the mission runs: events, and the state."""

    def __init__(self, depths: dict[int, float]) -> None:
        self.depths = depths
        self.started_ms: int | None = None
        self.next_print_ms = 0
        self.current_seq = min(depths, default=0)
        self.reached: list[int] = []
        self.complete = False
        self.last_ms = 0

    def __call__(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            print(f"  vehicle: {msg.text}")
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append(int(msg.seq))
            later = [seq for seq in self.depths if seq > msg.seq]
            self.current_seq = min(later) if later else self.current_seq
        elif kind == "MISSION_CURRENT":
            self.complete = self.complete or msg.mission_state == mavlink2.MISSION_STATE_COMPLETE
        elif kind == "GLOBAL_POSITION_INT" and self.started_ms is not None:
            self.last_ms = msg.time_boot_ms
            if msg.time_boot_ms >= self.next_print_ms:
                self.next_print_ms = msg.time_boot_ms + int(PROGRESS_EVERY_S * 1000)
                target = self.depths.get(self.current_seq, float("nan"))
                print(
                    f"  t = {(msg.time_boot_ms - self.started_ms) / 1000:6.1f} s"
                    f"   item {self.current_seq}   depth {-msg.relative_alt / 1000:5.2f} m"
                    f" → {target:.2f} m"
                )

    def start(self, msg: Any | None) -> None:
        self.started_ms = msg.time_boot_ms if msg is not None else 0


class Processes:
    """The SITL and the daemon as child processes, with their logs in the run directory."""

    def __init__(self, config: Path, out: Path) -> None:
        self.config = config
        self.out = out
        self.children: list[tuple[str, Process]] = []

    def start_sitl(self) -> int:
        proc, port = start_sitl(config=self.config, log=self.out / "sitl.log")
        self.children.append(("SITL", proc))
        return port

    def start_daemon(self, board_port: int, gcs_port: int) -> None:
        proc = start_daemon(
            board_port, gcs_port, self.out, config=self.config, log=self.out / "daemon.log"
        )
        self.children.append(("autopilot", proc))

    def stop(self) -> dict[str, int]:
        """SIGTERM, daemon first (it stops the thrusters), then the SITL."""
        codes = {}
        for name, proc in reversed(self.children):
            codes[name] = stop(proc)
            if codes[name] == -signal.SIGKILL:
                print(f"  {name} did not stop on SIGTERM and was killed")
        return codes


def fly(gcs: GroundStation, items: tuple[MissionItem, ...], tuning_index: int | None) -> float:
    """Upload, arm, start and follow the mission; returns the wall time it took."""
    if tuning_index is not None:
        gcs.set_param("MPC_TUNING", float(tuning_index))
    result = gcs.upload(items)
    if result != MAV_MISSION_ACCEPTED:
        raise DemoError(f"mission upload refused: MAV_MISSION_RESULT {result}")
    print(f"  {len(items)} items accepted; arming and starting the mission")
    armed = gcs.ask(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    if not armed.accepted:
        raise DemoError(f"arming refused: {armed.result_name}: " + "; ".join(armed.texts))
    progress = gcs.on_message
    if not isinstance(progress, Progress):
        raise DemoError("the ground station has no progress display")
    started = time.monotonic()
    go = gcs.ask(mavlink2.MAV_CMD_MISSION_START, 0.0, 0.0)
    if not go.accepted:
        raise DemoError(f"mission start refused: {go.result_name}: " + "; ".join(go.texts))
    progress.start(gcs.wait("GLOBAL_POSITION_INT", 5.0))
    deadline = started + MISSION_TIMEOUT_S
    while not progress.complete and time.monotonic() < deadline:
        gcs.heartbeat()
        gcs.wait("MISSION_CURRENT", 1.0)
    if not progress.complete:
        raise DemoError(f"the mission did not complete within {MISSION_TIMEOUT_S:.0f} s")
    wall_s = time.monotonic() - started
    gcs.arm(False)
    return wall_s


def report(
    out: Path,
    config: VehicleConfig,
    tuning: str,
    plan: tuple[Setpoint, ...],
    wall_s: float,
    mission: str = "tank_test",
) -> None:
    run_logs = sorted((out / "logs").glob("run-*.csv"))
    if not run_logs:
        raise DemoError(f"the autopilot wrote no run log in {out / 'logs'}")
    flown = [s for s in read_run_log(run_logs[-1]) if s.mission_seq >= 0]
    if not flown:
        raise DemoError("the run log has no mission samples")
    start = flown[0].t_s
    samples = [replace(s, t_s=s.t_s - start) for s in flown]
    print(f"\nmission complete: {samples[-1].t_s:.0f} s simulated in {wall_s:.1f} s of wall time\n")
    summary = summarise(samples, config.limits, {sp.seq: sp.band_m for sp in plan})
    print(format_summary(summary, tuning, config.controller.tunings[tuning]))
    from autopilot_tools.analysis.plot import write_png  # noqa: PLC0415 - matplotlib is the plot extra

    what = "the tank test" if mission == "tank_test" else f"the {mission} mission"
    title = f"{tuning}: {what} over MAVLink (time from mission start)"
    figure = write_png(samples, out / f"{mission}.png", config.limits, title)
    print(f"\nplot:        {figure}")
    print(f"run log:     {run_logs[-1]}")
    for tlog in sorted((out / "logs").glob("flight-*.tlog"))[-1:]:
        print(f"tlog:        {tlog}  (mavlogdump.py --dialect delphin: README, Reading a tlog)")
    print(f"service log: {out / 'daemon.log'}")
    print(f"SITL log:    {out / 'sitl.log'}")


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    mission = resolve_mission(args.mission)
    items = load_mission(mission)
    plan = setpoints(items)
    tuning = args.tuning or config.controller.tuning
    names = list(config.controller.tunings)
    if tuning not in names:
        raise DemoError(f"unknown tuning {tuning!r} (defined: {', '.join(names)})")
    out = Path(args.out_dir or f"runs/demo-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    (out / "logs").mkdir(parents=True, exist_ok=True)
    print(f"delphin-autopilot demo: {mission.name}, {tuning} tuning, in {out}")
    processes = Processes(Path(args.config), out)
    gcs = GroundStation(on_message=Progress({sp.seq: sp.depth_m for sp in plan}))
    try:
        port = processes.start_sitl()
        print(f"  SITL vehicle up (lockstep) on udp 127.0.0.1:{port}")
        processes.start_daemon(port, gcs.port)
        gcs.wait_heartbeat(START_TIMEOUT_S)
        ready = gcs.wait(
            "HEARTBEAT", START_TIMEOUT_S, lambda m: m.system_status == mavlink2.MAV_STATE_STANDBY
        )
        if ready is None:
            raise DemoError(f"the autopilot did not become ready (see {out / 'daemon.log'})")
        print("  autopilot ready; uploading the mission with the MAVLink mission protocol")
        index = names.index(tuning) if tuning != config.controller.tuning else None
        wall_s = fly(gcs, items, index)
    finally:
        codes = processes.stop()
        gcs.close()
    print("  stopped: " + ", ".join(f"{name} exit {code}" for name, code in codes.items()))
    report(out, config, tuning, plan, wall_s, Path(mission.name).stem)
    return 0 if all(code == 0 for code in codes.values()) else 1


def build_parser() -> argparse.ArgumentParser:
    parser = cli.parser("autopilot-demo", __doc__, details=True)
    parser.add_argument(
        "--config",
        default=str(DEFAULT_CONFIG),
        help="vehicle config (YAML)",
    )
    parser.add_argument(
        "--mission", default="tank_test", help="mission file to fly, or a packaged mission's name"
    )
    parser.add_argument("--tuning", help="tuning to fly (default: the config's active one)")
    parser.add_argument("--out-dir", help="where logs and the plot go (default: runs/demo-TIME)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if missing := cli.missing_extra("matplotlib", "plot", "autopilot-demo (its plot)"):
        print(f"autopilot-demo: {missing}", file=sys.stderr)
        return 2
    try:
        return run(args)
    except (ConfigError, MissionError) as exc:
        print(f"autopilot-demo: {exc}", file=sys.stderr)
        return 2
    except AutopilotError as exc:
        print(f"autopilot-demo: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
