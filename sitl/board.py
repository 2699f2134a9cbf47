"""The SITL vehicle process: the nonlinear Delphin2 behind the MAVLink a real board speaks.

Out (MAVLink 2, to every peer that has sent it anything):
  HEARTBEAT at 1 Hz (wall clock); per sample, at ``simulator.sensors.rate_hz`` of simulated
  time (or ``--rate-hz``) and in one datagram: ATTITUDE, ESC_STATUS (rpm, voltage, current),
  SCALED_PRESSURE (the hull's temperature), BATTERY_STATUS, SYS_STATUS (the leak detector),
  SIM_STATE with the simulator's truth (as ArduPilot's SITL sends SIMSTATE; an autopilot may log
  it but must not control on it), and SCALED_PRESSURE2 (press_abs, hPa) last, all stamped with
  the simulated ``time_boot_ms`` (:mod:`sitl.wire`).
In: SET_ACTUATOR_CONTROL_TARGET, controls[0] = front, controls[1] = rear, each the signed rpm
  set-point divided by ``thrusters.max_rpm``; controls[7] above 0.5 releases the drop-weight,
  for good; ``time_usec`` names the sample it answers.

Fault injection (``--fault KIND[@T]``, as ArduPilot's SIM_* parameters do; :mod:`sitl.faults`):
from T s of simulated time, the sensors (stop, NaN, freeze, glitch), the vehicle (a leak, a
loss of buoyancy, a failing battery, an overheating hull, a stalled or reversed thruster) or
the board itself (its rate, its clock, its ESC timeout, the reports it omits) misbehave;
``KIND@SIGUSR1`` starts the fault when the process receives SIGUSR1.

Clock modes:
  real time  one sensor sample every 1/(rate·speed) wall seconds;
  lockstep   simulated time advances one sample only when the command for the current sample
             has arrived (time_usec ≥ the sample's stamp, or 0) or after ``--lockstep-timeout``
             of wall time, so a run is deterministic and as fast as the controller allows.
             Time does not start until a peer has been heard. The board waits only on the
             samples the autopilot controls on, as the autopilot's own
             :class:`~autopilot.core.vehicle.board.BoardReadings` picks them from the stamps
             sent: not on those a faster board's decimation skips, nor on a reordered or
             clock-jumped sample the autopilot drops or waits to judge.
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
from autopilot.core.vehicle.board import BoardReadings
from autopilot.errors import AutopilotError, ConfigError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import Message, Peer
from autopilot.resources import DEFAULT_CONFIG
from sitl import wire
from sitl.args import add_buoyancy_step_argument, positive_float, with_overrides
from sitl.faults import FaultSet, add_fault_arguments, describe, physics
from sitl.sensors import Sensors
from sitl.vehicle import NO_COMMAND, Command, Delphin2, VehicleState, command_from_controls

log = logging.getLogger(__name__)

DEFAULT_LINK = "udpin:127.0.0.1:14560"
"""Paired with the autopilot's default vehicle link, udpout:127.0.0.1:14560."""
BOARD_COMPONENT_ID = mavlink2.MAV_COMP_ID_PERIPHERAL
DROP_WEIGHT_CONTROL = 7
"""SET_ACTUATOR_CONTROL_TARGET.controls entry of the drop-weight (docs/board.md): the last, so
that entries 2–6 stay free for more actuators."""
PROPELLER_CONTROL = 2
STERNPLANE_CONTROL = 3
"""SET_ACTUATOR_CONTROL_TARGET.controls entries of the propeller and the sternplanes."""
MAX_RATE_HZ = 1000.0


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
    parser.add_argument(
        "--rate-hz",
        type=positive_float,
        metavar="HZ",
        help="the board's sample rate (default: the config's simulator.sensors.rate_hz); the "
        "physics keeps its own step",
    )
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
        rate_hz: float | None = None,
    ) -> None:
        self.config = config
        self._faults = FaultSet()
        self._signalled: tuple[BuoyancyStep, ...] = ()
        """Buoyancy changes SIGUSR1 has applied."""
        self.vehicle = self._build_vehicle()
        self.sensors = Sensors(config.simulator.sensors, config.vehicle.rho_kg_m3, seed)
        self.state: VehicleState = self.vehicle.initial_state()
        self.command: Command = NO_COMMAND
        self.lockstep = lockstep
        self.speed = speed
        self.lockstep_timeout_s = lockstep_timeout_s
        self.sample_s = 1.0 / (rate_hz or config.simulator.sensors.rate_hz)
        self.instants = BoardReadings(config.controller.sample_time_s)
        """The autopilot's choice of the samples it controls on, fed the stamps sent."""
        self.samples = 0
        self.link = Link("board", link_url, system_id, component_id, self._on_message)
        self._commanded = asyncio.Event()
        self._peer_seen = asyncio.Event()
        self.commands_received = 0
        self.signal_steps: tuple[float, ...] = ()
        """Buoyancy changes (N) that SIGUSR1 applies."""
        self.timing = CommandTiming()
        self._answer_from_ms = 0
        """The lowest stamp of the samples just sent: a command at or after it answers them."""
        self._held: tuple[tuple[Message, ...], wire.Sample] | None = None
        """``reorder``: a sample held back to go out after the next one."""
        self._announced: set[str] = set()

    @property
    def faults(self) -> FaultSet:
        return self._faults

    @faults.setter
    def faults(self, faults: FaultSet) -> None:
        self._faults = faults
        self.vehicle = self._build_vehicle()

    def _build_vehicle(self) -> Delphin2:
        return physics(self.config, self._faults, self._signalled)

    @property
    def stamp_ms(self) -> int:
        return round(self.samples * self.sample_s * 1000.0)

    def _on_message(self, link: Link, peer: Peer, msg: Message) -> None:
        self._peer_seen.set()
        if msg.get_type() != "SET_ACTUATOR_CONTROL_TARGET":
            return
        controls = msg.controls
        plane = self.config.vertical_plane
        command = command_from_controls(
            float(controls[0]),
            float(controls[1]),
            self.config.thrusters.max_rpm,
            self.state.t_s,
            float(controls[DROP_WEIGHT_CONTROL]),
            float(controls[PROPELLER_CONTROL]),
            float(controls[STERNPLANE_CONTROL]),
            plane.propeller.max_setpoint if plane is not None else 0.0,
        )
        if command is None:
            return  # a board ignores a malformed set-point and keeps the last good one
        if math.isinf(self.command.release_s) and math.isfinite(command.release_s):
            log.info("t=%.1f s: drop-weight release commanded", self.state.t_s)
        self.command = command.after(self.command)
        self.commands_received += 1
        if msg.time_usec == 0 or msg.time_usec >= self._answer_from_ms * 1000:
            self._commanded.set()
            timing = self.timing
            if not timing.answered and timing.published_at is not None:
                timing.answered = True
                timing.latencies_s.append(time.monotonic() - timing.published_at)

    def trigger_faults(self) -> None:
        """SIGUSR1: faults and buoyancy steps waiting for the signal start now."""
        now = self.state.t_s
        self._signalled += tuple(BuoyancyStep(now, change) for change in self.signal_steps)
        self.signal_steps = ()
        self.faults = self.faults.on_signal(now)
        log.info("SIGUSR1 at %.1f s: faults %s", now, ", ".join(self.faults.kinds()) or "none")

    def _faulty(self, kind: str) -> bool:
        return self.faults.active(kind, self.state.t_s)

    def _announce(self) -> None:
        """Say when each fault comes on; a reboot makes the ESCs forget their command."""
        for kind in self.faults.kinds():
            if kind not in self._announced and self._faulty(kind):
                self._announced.add(kind)
                sizes = self.config.simulator.faults
                log.info("t=%.1f s: fault %s: %s", self.state.t_s, kind, describe(kind, sizes))
                if kind == "reboot":
                    self.command = NO_COMMAND

    def publish(self) -> bool:
        """Send the sample of the current instant; True when the autopilot is to answer what went
        out (lockstep waits for that), False when it will not: ``slow-rate`` skipped the sample,
        ``reorder`` held it back, or the autopilot skips or drops it (:attr:`instants`)."""
        self._announce()
        if self._faulty("slow-rate") and self.samples % 2 == 1:
            return False
        if not self.lockstep:
            if not self.timing.answered and self.timing.latencies_s:
                self.timing.unanswered += 1  # counted once the autopilot has answered at all
            self.timing.published_at = time.monotonic()
            self.timing.answered = False
        if self._faulty("board-silent"):
            return True  # a silent board is waited for like any other
        sample = self._sample()
        # One sample is one datagram, the pressure last: an autopilot that runs its control
        # sample on the pressure reading then has the attitude and rpm of the same instant.
        out = [(wire.messages(sample, self.state), sample)]
        if self._faulty("reorder"):
            if self._held is None:
                self._held = out[0]
                return False
            out.append(self._held)
            self._held = None
        for messages, _ in out:
            self.link.send_together(messages)
        self._answer_from_ms = min(s.t_ms for _, s in out)
        stamped = [s for _, s in out if s.pressure]
        if not stamped:
            return True  # no pressure, no control sample: waited for like a silent board
        controlled = [self.instants.pressure(s.t_ms, s.press_hpa) is not None for s in stamped]
        self.instants.notes.clear()
        return any(controlled)

    def _sample(self) -> wire.Sample:
        """The current instant as the board reports it, with its faults."""
        sim = self.config.simulator
        return wire.reported(
            self.sensors.read(self.state),
            self.sensors.read_health(self.state, self.vehicle.power),
            self.faults,
            self.state.t_s,
            self.sample_s,
            sim.faults,
            self.sensors.hpa_per_m,
            sim.hull.water_temperature_c,
        )

    def advance(self) -> None:
        if self._faulty("no-esc-timeout"):
            # The ESCs treat the last command as fresh, however old it is.
            self.command = replace(self.command, received_s=self.state.t_s)
        dropped = self.state.weight_dropped
        self.state = self.vehicle.step(self.state, self.command, self.sample_s)
        if self.state.weight_dropped and not dropped:
            log.info("t=%.1f s: drop-weight released", self.state.t_s)
        self.samples += 1

    def health_summary(self) -> str:
        """The vehicle's truth at the end of a run: battery, hull, buoyancy, drop-weight."""
        s = self.state
        power = s.power if s.power is not None else self.vehicle.power.initial()
        return (
            f"battery {power.voltage_v:.2f} V, {power.charge_used_ah:.3f} Ah used; "
            f"hull {power.hull_temp_c:.1f} °C; B − W {s.buoyancy_surplus_n:+.2f} N"
            + (f" ({s.flooded_n:.1f} N of water in)" if s.flooded_n else "")
            + ("; drop-weight released" if s.weight_dropped else "")
        )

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
                # Skipped, held back, or a sample the autopilot skips: nothing to wait for.
                self.advance()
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
        rate = f" {1.0 / self.sample_s:g} Hz"
        print(f"SITL ready: {self.link.url.kind}:{host}:{port} {mode}{rate}", flush=True)
        if self.faults.faults:
            log.info(
                "faults: %s",
                ", ".join(
                    f"{f.kind} {'on SIGUSR1' if math.isinf(f.time_s) else f'from {f.time_s:g} s'}"
                    for f in self.faults.faults
                ),
            )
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
    if args.rate_hz is not None and args.rate_hz > MAX_RATE_HZ:
        print(f"autopilot-sitl: --rate-hz must be at most {MAX_RATE_HZ:g}", file=sys.stderr)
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
            rate_hz=args.rate_hz,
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
        "stopped after %d samples (%.1f s simulated); %s; %s",
        board.samples,
        board.state.t_s,
        board.timing.summary(),
        board.health_summary(),
    )
