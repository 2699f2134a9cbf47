"""The SITL vehicle process: the nonlinear Delphin2 behind the MAVLink a real board speaks.

Out (MAVLink 2, to every peer that has sent it anything):
  HEARTBEAT at 1 Hz (wall clock); per sample, at ``simulator.sensors.rate_hz`` of simulated
  time and in one datagram: ATTITUDE, ESC_STATUS (rpm), SIM_STATE with the simulator's truth
  (as ArduPilot's SITL sends SIMSTATE; an autopilot may log it but must not control on it), and
  SCALED_PRESSURE2 (press_abs, hPa) last, all stamped with the simulated ``time_boot_ms``.
In: SET_ACTUATOR_CONTROL_TARGET, controls[0] = front, controls[1] = rear, each the signed rpm
  set-point divided by ``thrusters.max_rpm``; ``time_usec`` names the sample it answers.

Fault injection (``--fault KIND[@T]``, as ArduPilot's SIM_* parameters do; :mod:`sitl.faults`):
from T s of simulated time, stop, corrupt (NaN) or freeze the depth or attitude stream, fall
silent altogether, send at half the rate, freeze the timestamps, or keep the ESCs running when
commands stop; ``KIND@SIGUSR1`` starts the fault when the process receives SIGUSR1.

Clock modes:
  real time  one sensor sample every 1/(rate·speed) wall seconds;
  lockstep   simulated time advances one sample only when the command for the current sample
             has arrived (time_usec ≥ the sample's stamp, or 0) or after ``--lockstep-timeout``
             of wall time, so a run is deterministic and as fast as the controller allows.
             Time does not start until a peer has been heard.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import signal
import statistics
import sys
import time
from dataclasses import dataclass, field, replace

from autopilot.aio import serve_until
from autopilot.config import VehicleConfig, load_config
from autopilot.config.simulator import BuoyancyStep
from autopilot.errors import AutopilotError, ConfigError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.dialect.delphin import MAVLink_esc_status_message
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import Message, Peer
from autopilot.resources import DEFAULT_CONFIG
from sitl.args import add_buoyancy_step_argument, with_overrides
from sitl.faults import FaultSet, add_fault_arguments
from sitl.sensors import Sensors
from sitl.vehicle import NO_COMMAND, Command, Delphin2, VehicleState, command_from_controls

log = logging.getLogger(__name__)

DEFAULT_LINK = "udpin:127.0.0.1:14560"
"""Paired with the autopilot's default vehicle link, udpout:127.0.0.1:14560."""
BOARD_COMPONENT_ID = mavlink2.MAV_COMP_ID_PERIPHERAL


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="vehicle config (YAML)")
    parser.add_argument(
        "--link", default=DEFAULT_LINK, help=f"MAVLink URL (default {DEFAULT_LINK})"
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="advance only on each command")
    mode.add_argument("--realtime", action="store_true", help="real time (the default)")
    parser.add_argument("--speed", type=float, default=1.0, help="real-time speed factor")
    parser.add_argument(
        "--lockstep-timeout", type=float, default=1.0, help="wall seconds to wait for a command"
    )
    parser.add_argument("--seed", type=int, help="sensor noise seed (default: from the config)")
    add_buoyancy_step_argument(parser)
    add_fault_arguments(parser)
    parser.add_argument(
        "--signal-buoyancy-step",
        type=float,
        action="append",
        default=[],
        metavar="DN",
        help="on SIGUSR1 change B − W by DN N (repeatable), for a disturbance on cue",
    )
    parser.add_argument(
        "--system-id", type=_mavlink_id, default=1, help="MAVLink system id, 1-255 (default 1)"
    )
    parser.add_argument(
        "--component-id",
        type=_mavlink_id,
        default=BOARD_COMPONENT_ID,
        help=f"MAVLink component id, 1-255 (default {BOARD_COMPONENT_ID})",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def _mavlink_id(text: str) -> int:
    """A MAVLink system or component id: 1-255 (0 is the broadcast address, not an id)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"{value} is outside 1-255")
    return value


@dataclass
class CommandTiming:
    """How the autopilot kept up, seen from the board: what a bench needs to judge a run.

    Lockstep: a sample whose command did not come within the timeout is advanced anyway and
    counted. Real time: the wall time from publishing a sample to the command that answers it,
    and the samples that got no answer before the next one was due.
    """

    lockstep_timeouts: int = 0
    first_timeout_s: float | None = None
    """Simulated time of the first sample that timed out."""
    latencies_s: list[float] = field(default_factory=list)
    unanswered: int = 0
    published_at: float | None = None
    answered: bool = True

    def summary(self) -> str:
        text = f"{self.lockstep_timeouts} lockstep timeouts"
        if self.first_timeout_s is not None:
            text += f" (first at t={self.first_timeout_s:.1f} s)"
        if self.latencies_s:
            ms = sorted(1000.0 * x for x in self.latencies_s)
            p99 = ms[min(len(ms) - 1, round(0.99 * (len(ms) - 1)))]
            text += (
                f"; command latency over {len(ms)} answered samples: "
                f"p50 {statistics.median(ms):.2f} ms, p99 {p99:.2f} ms, max {ms[-1]:.2f} ms; "
                f"{self.unanswered} unanswered"
            )
        return text


class SitlBoard:
    """The simulated board: vehicle state, sensors, and the MAVLink link that carries them."""

    def __init__(
        self,
        config: VehicleConfig,
        link_url: str,
        lockstep: bool,
        speed: float = 1.0,
        lockstep_timeout_s: float = 1.0,
        seed: int | None = None,
        system_id: int = 1,
        component_id: int = BOARD_COMPONENT_ID,
    ) -> None:
        self.config = config
        self.vehicle = Delphin2(config.vehicle, config.thrusters, config.simulator)
        self.sensors = Sensors(config.simulator.sensors, config.vehicle.rho_kg_m3, seed)
        self.state: VehicleState = self.vehicle.initial_state()
        self.command: Command = NO_COMMAND
        self.lockstep = lockstep
        self.speed = speed
        self.lockstep_timeout_s = lockstep_timeout_s
        self.sample_s = 1.0 / config.simulator.sensors.rate_hz
        self.samples = 0
        self.link = Link("board", link_url, system_id, component_id, self._on_message)
        self._commanded = asyncio.Event()
        self._peer_seen = asyncio.Event()
        self.commands_received = 0
        self.faults = FaultSet()
        self.signal_steps: tuple[float, ...] = ()
        """Buoyancy changes (N) that SIGUSR1 applies."""
        self.timing = CommandTiming()

    @property
    def stamp_ms(self) -> int:
        return round(self.samples * self.sample_s * 1000.0)

    def _on_message(self, link: Link, peer: Peer, msg: Message) -> None:
        self._peer_seen.set()
        if msg.get_type() != "SET_ACTUATOR_CONTROL_TARGET":
            return
        controls = msg.controls
        command = command_from_controls(
            float(controls[0]), float(controls[1]), self.config.thrusters.max_rpm, self.state.t_s
        )
        if command is None:
            return  # a board ignores a malformed set-point and keeps the last good one
        self.command = command
        self.commands_received += 1
        if msg.time_usec == 0 or msg.time_usec >= self.stamp_ms * 1000:
            self._commanded.set()
            timing = self.timing
            if not timing.answered and timing.published_at is not None:
                timing.answered = True
                timing.latencies_s.append(time.monotonic() - timing.published_at)

    def trigger_faults(self) -> None:
        """SIGUSR1: faults and buoyancy steps waiting for the signal start now."""
        now = self.state.t_s
        self.faults = self.faults.on_signal(now)
        if self.signal_steps:
            sim = self.config.simulator
            steps = sorted(
                (*sim.buoyancy_steps, *(BuoyancyStep(now, change) for change in self.signal_steps)),
                key=lambda step: step.time_s,
            )
            self.vehicle = Delphin2(
                self.config.vehicle,
                self.config.thrusters,
                replace(sim, buoyancy_steps=tuple(steps)),
            )
            self.signal_steps = ()
        log.info("SIGUSR1 at %.1f s: faults %s", now, ", ".join(self.faults.kinds()) or "none")

    def _faulty(self, kind: str) -> bool:
        return self.faults.active(kind, self.state.t_s)

    def publish(self) -> bool:
        """Send the sample of the current instant; False when the slow-rate fault skips it."""
        if self._faulty("slow-rate") and self.samples % 2 == 1:
            return False
        if not self.lockstep:
            if not self.timing.answered and self.timing.latencies_s:
                self.timing.unanswered += 1  # counted once the autopilot has answered at all
            self.timing.published_at = time.monotonic()
            self.timing.answered = False
        if self._faulty("board-silent"):
            return True  # a silent board is waited for like any other
        reading = self.sensors.read(self.state)
        now = self.state.t_s
        t_ms = self.faults.hold("frozen-timestamp", now, reading.time_boot_ms)
        # One sample is one datagram, the pressure last: an autopilot that runs its control
        # sample on the pressure reading then has the attitude and rpm of the same instant.
        messages = []
        pitch, pitch_rate = self.faults.hold(
            "stuck-attitude", now, (reading.pitch_rad, reading.pitch_rate_rad_s)
        )
        if self._faulty("attitude-nan"):
            pitch = math.nan
        if not self._faulty("attitude-stop"):
            messages.append(
                mavlink2.MAVLink_attitude_message(t_ms, 0.0, pitch, 0.0, 0.0, pitch_rate, 0.0)
            )
        rpm = [round(reading.rpm[0]), round(reading.rpm[1]), 0, 0]
        messages.append(MAVLink_esc_status_message(0, t_ms * 1000, rpm, [0.0] * 4, [0.0] * 4))
        body = self.state.body
        messages.append(
            mavlink2.MAVLink_sim_state_message(
                1.0, 0.0, 0.0, 0.0, 0.0, body.pitch_rad, 0.0,
                0.0, 0.0, 0.0, 0.0, body.pitch_rate_rad_s, 0.0,
                0.0, 0.0, -body.depth_m, 0.0, 0.0, 0.0, 0.0, body.heave_m_s,
            )
        )  # fmt: skip
        pressure = self.faults.hold("stuck-pressure", now, reading.press_abs_hpa)
        if self._faulty("depth-nan"):
            pressure = math.nan
        if not self._faulty("depth-stop"):
            messages.append(mavlink2.MAVLink_scaled_pressure2_message(t_ms, pressure, 0.0, 1500))
        self.link.send_together(tuple(messages))
        return True

    def advance(self) -> None:
        if self._faulty("no-esc-timeout"):
            # The ESCs treat the last command as fresh, however old it is.
            self.command = replace(self.command, received_s=self.state.t_s)
        self.state = self.vehicle.step(self.state, self.command, self.sample_s)
        self.samples += 1

    async def heartbeats(self) -> None:
        while True:
            self.link.send(
                mavlink2.MAVLink_heartbeat_message(
                    mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink2.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink2.MAV_STATE_ACTIVE,
                    3,
                )
            )
            await asyncio.sleep(1.0)

    async def run_lockstep(self) -> None:
        await self._peer_seen.wait()
        while True:
            self._commanded.clear()
            if not self.publish():
                self.advance()  # a skipped sample: nothing to answer, nothing to wait for
                await asyncio.sleep(0)
                continue
            # asyncio.timeout, not wait_for: in Python 3.11 wait_for swallows a cancellation that
            # arrives as the command does (the autopilot's last command at its shutdown), and
            # the loop would run on, cancelled, for ever.
            try:
                async with asyncio.timeout(self.lockstep_timeout_s):
                    await self._commanded.wait()
            except TimeoutError:
                self.timing.lockstep_timeouts += 1
                if self.timing.first_timeout_s is None:
                    self.timing.first_timeout_s = self.state.t_s
            self.advance()

    async def run_realtime(self) -> None:
        loop = asyncio.get_running_loop()
        period = self.sample_s / self.speed
        deadline = loop.time()
        while True:
            self.publish()
            deadline += period
            await asyncio.sleep(max(0.0, deadline - loop.time()))
            self.advance()

    async def run(self, stop: asyncio.Event) -> None:
        await self.link.open()
        host, port = self.link.local_address or (self.link.url.host, self.link.url.port)
        mode = "lockstep" if self.lockstep else f"realtime x{self.speed:g}"
        print(f"SITL ready: {self.link.url.kind}:{host}:{port} {mode}", flush=True)
        try:
            await serve_until(
                stop,
                self.heartbeats(),
                self.run_lockstep() if self.lockstep else self.run_realtime(),
            )
        finally:
            await self.link.aclose()


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s autopilot-sitl %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"autopilot-sitl: {exc}", file=sys.stderr)
        return 2
    config = with_overrides(config, None, args.buoyancy_step)
    if not (args.speed > 0 and math.isfinite(args.speed)):
        print("autopilot-sitl: --speed must be positive", file=sys.stderr)
        return 2
    try:
        board = SitlBoard(
            config,
            args.link,
            lockstep=args.lockstep,
            speed=args.speed,
            lockstep_timeout_s=args.lockstep_timeout,
            seed=args.seed,
            system_id=args.system_id,
            component_id=args.component_id,
        )
        board.faults = FaultSet(tuple(args.fault))
        board.signal_steps = tuple(args.signal_buoyancy_step)
        asyncio.run(_main(board))
    except AutopilotError as exc:
        print(f"autopilot-sitl: {exc}", file=sys.stderr)
        return 2
    return 0


async def _main(board: SitlBoard) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    loop.add_signal_handler(signal.SIGUSR1, board.trigger_faults)
    await board.run(stop)
    log.info(
        "stopped after %d samples (%.1f s simulated); %s",
        board.samples,
        board.state.t_s,
        board.timing.summary(),
    )
