"""One sample of the SITL board as the MAVLink messages docs/board.md specifies: pure builders.

In the order they go out in the sample's datagram, SCALED_PRESSURE2 last: ATTITUDE, ESC_STATUS
(signed rpm, and each thruster's voltage and current), SCALED_PRESSURE (the hull's air: its
temperature), BATTERY_STATUS, SYS_STATUS (the leak detector, in the extended sensor bits that
ArduSub reads a remote leak detector from), SIM_STATE (the simulator's truth, which a real board
never sends) and SCALED_PRESSURE2. :mod:`sitl.board` decides what is sent and how it is
stamped (faults included); this module only encodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.config.simulator import SimFaultParams
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.peers import Message
from sitl.faults import FaultSet
from sitl.sensors import HealthReading, Reading
from sitl.vehicle import VehicleState

UINT16_MAX = 65535
"""BATTERY_STATUS.voltages: a cell not measured; SYS_STATUS.voltage_battery: not sent."""
INT16_MAX = 32767
"""BATTERY_STATUS.temperature: not measured."""
BATTERY_ID = 0
LEAK = mavlink2.MAV_SYS_STATUS_SENSOR_LEAK
"""In SYS_STATUS's extended bits: present and enabled, a detector is fitted and working;
healthy, it is dry."""


@dataclass(frozen=True)
class Sample:
    """What goes into one sample's messages, already faulted where a fault says so."""

    t_ms: int
    """The stamp every message of the sample carries."""
    pitch_rad: float
    pitch_rate_rad_s: float
    rpm: tuple[float, float]
    press_hpa: float
    water_temp_c: float
    health: HealthReading
    leak: bool
    attitude: bool = True
    pressure: bool = True
    battery: bool = True
    leak_detector: bool = True
    hull: bool = True


def cdeg(temp_c: float) -> int:
    """A temperature as SCALED_PRESSURE carries it: int16 hundredths of a degree."""
    return max(-INT16_MAX, min(INT16_MAX, round(100.0 * temp_c)))


def reported(
    reading: Reading,
    health: HealthReading,
    faults: FaultSet,
    t_s: float,
    sample_s: float,
    sizes: SimFaultParams,
    hpa_per_m: float,
    water_temp_c: float,
) -> Sample:
    """The instant ``t_s`` as the board reports it, with the faults on then."""
    stamp = reading.time_boot_ms + faults.stamp_offset_ms(t_s, sample_s, sizes)
    t_ms = faults.hold("frozen-timestamp", t_s, max(0, stamp))
    pitch, pitch_rate = faults.hold(
        "stuck-attitude", t_s, (reading.pitch_rad, reading.pitch_rate_rad_s)
    )
    if faults.active("attitude-nan", t_s):
        pitch = math.nan
    glitch_hpa = hpa_per_m * faults.glitch_m(t_s, sample_s, sizes)
    pressure = faults.hold("stuck-pressure", t_s, reading.press_abs_hpa + glitch_hpa)
    if faults.active("depth-nan", t_s):
        pressure = math.nan
    return Sample(
        t_ms=t_ms,
        pitch_rad=pitch,
        pitch_rate_rad_s=pitch_rate,
        rpm=reading.rpm,
        press_hpa=pressure,
        water_temp_c=water_temp_c,
        health=health,
        leak=faults.active("leak", t_s),
        attitude=not faults.active("attitude-stop", t_s),
        pressure=not faults.active("depth-stop", t_s),
        battery=not faults.active("no-battery", t_s),
        leak_detector=not faults.active("no-leak-report", t_s),
        hull=not faults.active("no-hull-report", t_s),
    )


def battery_status(health: HealthReading) -> Message:
    """The pack as one battery: its total voltage in the first cell, per MAVLink's rule for a
    pack whose cells are not measured one by one."""
    millivolts = min(UINT16_MAX - 1, max(0, round(1000.0 * health.voltage_v)))
    centiamps = min(INT16_MAX, max(0, round(100.0 * health.current_a)))
    return mavlink2.MAVLink_battery_status_message(
        BATTERY_ID,
        mavlink2.MAV_BATTERY_FUNCTION_ALL,
        mavlink2.MAV_BATTERY_TYPE_UNKNOWN,
        INT16_MAX,
        [millivolts] + [UINT16_MAX] * 9,
        centiamps,
        round(health.consumed_mah),
        round(health.energy_hj),
        round(100.0 * health.remaining),
    )


def sys_status(leak_detector: bool, leak: bool) -> Message:
    """The board's SYS_STATUS: only the leak detector (the battery is in BATTERY_STATUS, so its
    fields here say "not sent")."""
    present = mavlink2.MAV_SYS_STATUS_EXTENSION_USED if leak_detector else 0
    fitted = LEAK if leak_detector else 0
    dry = 0 if leak else fitted
    return mavlink2.MAVLink_sys_status_message(
        present, 0, 0, 0, UINT16_MAX, -1, -1, 0, 0, 0, 0, 0, 0, fitted, fitted, dry
    )


def messages(s: Sample, truth: VehicleState) -> tuple[Message, ...]:
    """The sample's messages, in the order they are sent."""
    out: list[Message] = []
    if s.attitude:
        out.append(
            mavlink2.MAVLink_attitude_message(
                s.t_ms, 0.0, s.pitch_rad, 0.0, 0.0, s.pitch_rate_rad_s, 0.0
            )
        )
    h = s.health
    out.append(
        mavlink2.MAVLink_esc_status_message(
            0,
            s.t_ms * 1000,
            [round(s.rpm[0]), round(s.rpm[1]), 0, 0],
            [h.voltage_v, h.voltage_v, 0.0, 0.0],
            [h.thruster_current_a[0], h.thruster_current_a[1], 0.0, 0.0],
        )
    )
    if s.hull:
        out.append(
            mavlink2.MAVLink_scaled_pressure_message(
                s.t_ms, h.hull_press_hpa, 0.0, cdeg(h.hull_temp_c)
            )
        )
    if s.battery:
        out.append(battery_status(h))
    out.append(sys_status(s.leak_detector, s.leak))
    body = truth.body
    out.append(
        mavlink2.MAVLink_sim_state_message(
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            body.pitch_rad,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            body.pitch_rate_rad_s,
            0.0,
            0.0,
            0.0,
            -body.depth_m,
            0.0,
            0.0,
            0.0,
            0.0,
            body.heave_m_s,
        )
    )
    if s.pressure:
        out.append(
            mavlink2.MAVLink_scaled_pressure2_message(
                s.t_ms, s.press_hpa, 0.0, cdeg(s.water_temp_c)
            )
        )
    return tuple(out)
