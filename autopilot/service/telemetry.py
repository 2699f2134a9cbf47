"""Builders of the MAVLink messages the service sends ground stations: pure functions of a snapshot.

Depth is reported the way ArduSub does, so existing ground stations show it: altitude is
negative depth (GLOBAL_POSITION_INT.relative_alt = −depth in mm, VFR_HUD.alt = −depth in m,
climb = −heave rate). VFR_HUD's airspeed and groundspeed are both the surge speed estimate
through the water (the vehicle has no velocity over the ground: in still water they are the
same), its heading 0 (the board reports no yaw), its throttle the propeller's share of its
maximum, or, on a vehicle without a propeller, the vertical thrusters' (ArduSub's throttle is
its vertical thrust too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.core.vehicle.modes import Mode
from autopilot.mavlink.dialect import delphin as mavlink2

UINT16_MAX = 65535
INT32_MAX = 2**31 - 1


@dataclass(frozen=True)
class Snapshot:
    """What the vehicle knows about itself at one moment, for telemetry."""

    time_boot_ms: int
    armed: bool
    mode: Mode
    system_status: int
    depth_m: float
    heave_m_s: float
    pitch_rad: float
    pitch_rate_rad_s: float
    thrust_n: tuple[float, float]
    max_thrust_n: float
    sensors_healthy: bool
    surge_m_s: float = 0.0
    """The surge speed estimate (:attr:`autopilot.core.vehicle.sample.LoopState.surge_m_s`)."""
    propeller_share: float | None = None
    """The propeller's set-point as a share of its largest (what controls[2] carries), 0…1;
    None: the vehicle has none."""
    logging_ok: bool = True
    prearm_ok: bool = True
    """The pre-arm checks pass now (MAV_CMD_RUN_PREARM_CHECKS would find nothing)."""


def heartbeat(s: Snapshot) -> mavlink2.MAVLink_heartbeat_message:
    base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if s.armed:
        base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    if s.mode in (Mode.DEPTH_HOLD, Mode.AUTO, Mode.SURFACE):
        base |= mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
    if s.mode is Mode.AUTO:
        base |= mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_SUBMARINE,
        mavlink2.MAV_AUTOPILOT_GENERIC,
        base,
        int(s.mode),
        s.system_status,
        3,
    )


def attitude(s: Snapshot) -> mavlink2.MAVLink_attitude_message:
    return mavlink2.MAVLink_attitude_message(
        s.time_boot_ms, 0.0, s.pitch_rad, 0.0, 0.0, s.pitch_rate_rad_s, 0.0
    )


def global_position(s: Snapshot) -> mavlink2.MAVLink_global_position_int_message:
    # A broken pressure sensor can report any finite depth; the field is an int32 of mm.
    alt_mm = round(max(-INT32_MAX, min(INT32_MAX, -s.depth_m * 1000.0)))
    vz_cm_s = round(max(-32767.0, min(32767.0, s.heave_m_s * 100.0)))
    return mavlink2.MAVLink_global_position_int_message(
        s.time_boot_ms, 0, 0, alt_mm, alt_mm, 0, 0, vz_cm_s, UINT16_MAX
    )


def vfr_hud(s: Snapshot) -> mavlink2.MAVLink_vfr_hud_message:
    if s.propeller_share is not None:
        throttle = round(100.0 * finite_or(s.propeller_share, 0.0))
    else:
        throttle = round(100.0 * max(s.thrust_n) / s.max_thrust_n) if s.max_thrust_n > 0 else 0
    speed = finite_or(s.surge_m_s, 0.0)
    return mavlink2.MAVLink_vfr_hud_message(
        speed, speed, 0, max(0, min(100, throttle)), -s.depth_m, -s.heave_m_s
    )


def sys_status(s: Snapshot, load_permille: int = 0) -> mavlink2.MAVLink_sys_status_message:
    sensors = (
        mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | mavlink2.MAV_SYS_STATUS_LOGGING
        | mavlink2.MAV_SYS_STATUS_PREARM_CHECK
    )
    health = sensors
    if not s.sensors_healthy:
        health &= ~(
            mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
        )
    if not s.logging_ok:
        health &= ~mavlink2.MAV_SYS_STATUS_LOGGING
    if not (s.prearm_ok or s.armed):  # as the common set has it: healthy while armed
        health &= ~mavlink2.MAV_SYS_STATUS_PREARM_CHECK
    # No geofence here, so none is breached: ground stations that assume a fence (MAVProxy's
    # fence module) otherwise announce a "fence breach" on the first SYS_STATUS.
    health |= mavlink2.MAV_SYS_STATUS_GEOFENCE
    return mavlink2.MAVLink_sys_status_message(
        sensors, sensors, health, max(0, min(1000, load_permille)), 0, -1, -1, 0, 0, 0, 0, 0, 0
    )


def autopilot_version(
    system_id: int, software_version: tuple[int, int, int]
) -> mavlink2.MAVLink_autopilot_version_message:
    capabilities = (
        mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mavlink2.MAV_PROTOCOL_CAPABILITY_FTP
    )
    major, minor, patch = software_version
    flight_sw = (major << 24) | (minor << 16) | (patch << 8) | 255  # FIRMWARE_VERSION_TYPE_OFFICIAL
    return mavlink2.MAVLink_autopilot_version_message(
        capabilities, flight_sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, system_id, [0] * 18
    )


def finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


STANDARD_MODES = {
    Mode.STANDBY: mavlink2.MAV_STANDARD_MODE_NON_STANDARD,
    Mode.DEPTH_HOLD: mavlink2.MAV_STANDARD_MODE_ALTITUDE_HOLD,
    Mode.AUTO: mavlink2.MAV_STANDARD_MODE_MISSION,
    Mode.SURFACE: mavlink2.MAV_STANDARD_MODE_SAFE_RECOVERY,
}
"""The standard mode each of the vehicle's modes is (MAV_STANDARD_MODE): depth hold is the
altitude hold of a submarine, SURFACE its safe recovery."""
MODES = tuple(Mode)


def available_modes(index: int) -> list[mavlink2.MAVLink_available_modes_message]:
    """AVAILABLE_MODES: each of the vehicle's modes with its own name (index 0: every one, else
    the one at that 1-based index; none for an index beyond them)."""
    chosen = range(1, len(MODES) + 1) if index == 0 else [index] if index <= len(MODES) else []
    return [
        mavlink2.MAVLink_available_modes_message(
            len(MODES),
            i,
            STANDARD_MODES[MODES[i - 1]],
            int(MODES[i - 1]),
            0,
            MODES[i - 1].name.encode("ascii"),
        )
        for i in chosen
    ]


def current_mode(s: Snapshot) -> mavlink2.MAVLink_current_mode_message:
    """CURRENT_MODE (the intended mode unknown: 0, as the standard allows)."""
    return mavlink2.MAVLink_current_mode_message(STANDARD_MODES[s.mode], int(s.mode), 0)
