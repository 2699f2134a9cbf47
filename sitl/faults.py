"""Faults the SITL board can be told to have, as ArduPilot's SIM_* parameters inject them.

One mechanism for every fault: ``--fault KIND[@WHEN]`` (repeatable), WHEN being a time in
seconds of simulated time (default 0, from the start) or ``SIGUSR1`` (when the process receives
that signal, a bench switch). The older spelling ``--sensor-fault KIND:WHEN`` means the same.
How big a fault is comes from the config's ``simulator.faults``.

Sensor faults (the board keeps running, one stream goes bad):

  depth-stop         SCALED_PRESSURE2 is no longer sent
  depth-nan          press_abs is NaN
  attitude-stop      ATTITUDE is no longer sent
  attitude-nan       pitch is NaN
  stuck-pressure     press_abs keeps the value it had at WHEN, its time_boot_ms keeps advancing
  stuck-attitude     ATTITUDE keeps the pitch and pitch rate it had at WHEN, stamps advancing
  glitch             every glitch_period_s one press_abs jumps by glitch_m of depth, deeper and
                     shallower in turn, and the next is right again
  board-silent       no sensor samples at all (heartbeats go on)

Vehicle faults (the physics; the board reports what its sensors see):

  leak                     the leak detector trips; water comes in at leak_n_per_s (to leak_max_n)
  heavy                    B − W falls by heavy_n at once (as --buoyancy-step WHEN:-heavy_n)
  battery-sag              the battery's open-circuit voltage falls at battery_sag_v_per_s
  temperature              overheat_w of heat inside the hull: its temperature runs away
  thruster-stall-front     that thruster stops dead: 0 rpm (and no current) while commanded
  thruster-stall-rear
  thruster-reversed-front  that thruster spins against its command
  thruster-reversed-rear

Board faults (what a conformance check must catch, see docs/board.md):

  slow-rate          one sample in two is sent: half the configured rate
  frozen-timestamp   every message keeps the time_boot_ms (time_usec) it had at WHEN
  clock-jump         time_boot_ms jumps forward by clock_jump_s at WHEN and stays ahead
  clock-spike        the sample at WHEN is stamped clock_spike_s ahead, the next ones are right
  clock-back         time_boot_ms steps back by clock_back_s at WHEN
  reboot             time_boot_ms starts again from reboot_boot_s and the ESCs forget the command
  reorder            samples arrive in swapped pairs: each odd one before the even one before it
  no-esc-timeout     the ESCs keep the last command for ever when commands stop
  no-battery         no BATTERY_STATUS
  no-leak-report     SYS_STATUS without its leak detector (a board that does not report one)
  no-hull-report     no SCALED_PRESSURE (the hull's temperature and pressure)

This module is pure: parsing, and what each fault means at a given time; sitl/board.py and
sitl/vehicle.py apply them.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any, TypeVar

from autopilot.config import VehicleConfig
from autopilot.config.simulator import BuoyancyStep, SimFaultParams
from sitl.vehicle import Delphin2, VehicleFaults

FAULT_KINDS: dict[str, str] = {
    "depth-stop": "no SCALED_PRESSURE2",
    "depth-nan": "press_abs NaN",
    "attitude-stop": "no ATTITUDE",
    "attitude-nan": "pitch NaN",
    "stuck-pressure": "press_abs frozen, stamps advancing",
    "stuck-attitude": "pitch and pitch rate frozen, stamps advancing",
    "glitch": "a press_abs jumps now and then",
    "board-silent": "nothing sent",
    "leak": "leak detected, water coming in",
    "heavy": "B − W falls at once",
    "battery-sag": "battery voltage falling fast",
    "temperature": "hull temperature running away",
    "thruster-stall-front": "front thruster stopped",
    "thruster-stall-rear": "rear thruster stopped",
    "thruster-reversed-front": "front thruster spinning against its command",
    "thruster-reversed-rear": "rear thruster spinning against its command",
    "slow-rate": "half the sample rate",
    "frozen-timestamp": "time_boot_ms frozen",
    "clock-jump": "time_boot_ms jumps forward",
    "clock-spike": "one sample stamped far ahead",
    "clock-back": "time_boot_ms steps back",
    "reboot": "the board restarts its clock and ESCs",
    "reorder": "samples in swapped pairs",
    "no-esc-timeout": "ESCs hold the last command for ever",
    "no-battery": "no BATTERY_STATUS",
    "no-leak-report": "no leak detector in SYS_STATUS",
    "no-hull-report": "no SCALED_PRESSURE",
}
ON_SIGNAL = "SIGUSR1"
"""A fault given as ``KIND@SIGUSR1`` starts when the process receives SIGUSR1."""
TIME_TOL_S = 1e-9
"""Simulated time is a running sum of samples; a fault due at T is on from the sample at T."""
THRUSTERS = ("front", "rear")

T = TypeVar("T")


def describe(kind: str, sizes: SimFaultParams) -> str:
    """What ``kind`` does, with the sizes the config gives it: for the SITL's log."""
    s = sizes
    detail = {
        "leak": f"{s.leak_n_per_s:g} N/s up to {s.leak_max_n:g} N",
        "heavy": f"by {s.heavy_n:g} N",
        "battery-sag": f"{s.battery_sag_v_per_s:g} V/s, by up to {s.battery_sag_max_v:g} V",
        "temperature": f"{s.overheat_w:g} W inside the hull",
        "glitch": f"±{s.glitch_m:g} m of depth, every {s.glitch_period_s:g} s",
        "clock-jump": f"by {s.clock_jump_s:g} s",
        "clock-spike": f"by {s.clock_spike_s:g} s",
        "clock-back": f"by {s.clock_back_s:g} s",
        "reboot": f"from {s.reboot_boot_s:g} s",
    }.get(kind)
    return FAULT_KINDS[kind] + (f" ({detail})" if detail else "")


@dataclass(frozen=True)
class Fault:
    """From ``time_s`` of simulated time on, the board misbehaves in the way ``kind`` says.

    ``time_s`` is infinite for a fault that waits for SIGUSR1.
    """

    kind: str
    time_s: float


def _fault(kind: str, when: str, text: str, separator: str) -> Fault:
    if when == ON_SIGNAL:
        time_s = math.inf
    else:
        try:
            time_s = float(when)
        except ValueError:
            time_s = math.nan
    if kind not in FAULT_KINDS or not (time_s >= 0.0):  # NaN fails too
        raise argparse.ArgumentTypeError(
            f"expected KIND, KIND{separator}TIME_S or KIND{separator}{ON_SIGNAL} with KIND one "
            f"of {', '.join(FAULT_KINDS)}, got {text!r}"
        )
    return Fault(kind, time_s)


def parse_fault(text: str) -> Fault:
    """``--fault KIND[@WHEN]``: ``slow-rate``, ``stuck-pressure@30``, ``depth-nan@SIGUSR1``."""
    kind, sep, when = text.partition("@")
    return _fault(kind, when if sep else "0", text, "@")


def parse_sensor_fault(text: str) -> Fault:
    """The older ``--sensor-fault KIND:WHEN`` (WHEN required), e.g. ``depth-stop:30``."""
    kind, sep, when = text.partition(":")
    return _fault(kind, when if sep else "", text, ":")


def add_fault_arguments(parser: argparse.ArgumentParser) -> None:
    """``--fault`` and its older spelling ``--sensor-fault``, both into ``args.fault``."""
    kinds = ", ".join(FAULT_KINDS)
    parser.add_argument(
        "--fault",
        type=parse_fault,
        action="append",
        default=[],
        metavar="KIND[@T]",
        help=f"from T s of simulated time (default 0; or @{ON_SIGNAL}): {kinds} (repeatable)",
    )
    parser.add_argument(
        "--sensor-fault",
        dest="fault",
        type=parse_sensor_fault,
        action="append",
        metavar="KIND:T",
        help="the same as --fault KIND@T",
    )


@dataclass
class FaultSet:
    """The faults of one board, and the values the stuck ones hold."""

    faults: tuple[Fault, ...] = ()
    _held: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.faults = tuple(self.faults)

    def active(self, kind: str, t_s: float) -> bool:
        return any(f.kind == kind and t_s >= f.time_s - TIME_TOL_S for f in self.faults)

    def hold(self, kind: str, t_s: float, value: T) -> T:
        """``value``, or while ``kind`` is on the value it had when it came on."""
        if not self.active(kind, t_s):
            return value
        held: T = self._held.setdefault(kind, value)  # only ever stored from a T of this kind
        return held

    def on_signal(self, now_s: float) -> FaultSet:
        """The faults with the ones waiting for SIGUSR1 started at ``now_s``."""
        started = (Fault(f.kind, now_s) if math.isinf(f.time_s) else f for f in self.faults)
        return FaultSet(tuple(started), dict(self._held))

    def kinds(self) -> Iterable[str]:
        return (f.kind for f in self.faults)

    def onset(self, kind: str) -> float:
        """When ``kind`` first comes on (inf: it is not given, or waits for SIGUSR1)."""
        return min((f.time_s for f in self.faults if f.kind == kind), default=math.inf)

    def vehicle(self) -> VehicleFaults:
        """The faults of the physics, for :class:`sitl.vehicle.Delphin2`."""

        def each(kind: str) -> tuple[float, float]:
            front, rear = (self.onset(f"{kind}-{name}") for name in THRUSTERS)
            return front, rear

        return VehicleFaults(
            leak_s=self.onset("leak"),
            battery_sag_s=self.onset("battery-sag"),
            overheat_s=self.onset("temperature"),
            stall_s=each("thruster-stall"),
            reversed_s=each("thruster-reversed"),
        )

    def buoyancy_steps(self, sizes: SimFaultParams) -> tuple[BuoyancyStep, ...]:
        """``heavy`` as the buoyancy step it is (one per ``heavy`` given, once started)."""
        return tuple(
            BuoyancyStep(f.time_s, -sizes.heavy_n)
            for f in self.faults
            if f.kind == "heavy" and math.isfinite(f.time_s)
        )

    def stamp_offset_ms(self, t_s: float, sample_s: float, sizes: SimFaultParams) -> int:
        """What the clock faults add to the ``time_boot_ms`` of the sample at ``t_s``."""
        offset = 0
        if self.active("clock-jump", t_s):
            offset += round(1000.0 * sizes.clock_jump_s)
        spike = self.onset("clock-spike")
        if spike - TIME_TOL_S <= t_s < spike + sample_s - TIME_TOL_S:
            offset += round(1000.0 * sizes.clock_spike_s)
        if self.active("clock-back", t_s):
            offset -= round(1000.0 * sizes.clock_back_s)
        if self.active("reboot", t_s):
            offset += round(1000.0 * sizes.reboot_boot_s) - round(1000.0 * self.onset("reboot"))
        return offset

    def glitch_m(self, t_s: float, sample_s: float, sizes: SimFaultParams) -> float:
        """The depth the ``glitch`` fault adds to the pressure sample at ``t_s`` (0: none)."""
        if not self.active("glitch", t_s):
            return 0.0
        since_s = t_s - self.onset("glitch")
        k = round(since_s / sizes.glitch_period_s)
        if abs(since_s - k * sizes.glitch_period_s) >= 0.5 * sample_s:
            return 0.0
        return sizes.glitch_m if k % 2 == 0 else -sizes.glitch_m


LINK_KINDS = frozenset(
    {"slow-rate", "reorder", "board-silent", "depth-stop", "attitude-stop", "no-esc-timeout"}
)
"""Faults of what the link carries and when: the SITL process has them, the offline loop (one
reading per control sample, no link) has not."""


def physics(
    config: VehicleConfig, faults: FaultSet, extra_steps: Iterable[BuoyancyStep] = ()
) -> Delphin2:
    """The vehicle with the faults' onsets and the buoyancy steps: the config's, ``heavy``
    faults' and ``extra_steps`` (those SIGUSR1 applied)."""
    sim = config.simulator
    steps = sorted(
        (*sim.buoyancy_steps, *faults.buoyancy_steps(sim.faults), *extra_steps),
        key=lambda step: step.time_s,
    )
    sim = replace(sim, buoyancy_steps=tuple(steps))
    return Delphin2(config.vehicle, config.thrusters, sim, faults.vehicle(), config.vertical_plane)
