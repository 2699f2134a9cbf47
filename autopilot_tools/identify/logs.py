"""Logged runs as the fit needs them: one row per board sample, from a run log or a tlog.

Frame: z (depth) positive down, θ positive nose-up, thrust and rpm positive pushing down.

*Run log* (CSV, :mod:`autopilot.runlog`, written by the service and the offline loop): the
measured depth and pitch of each control sample and the thrust command sent for it; its
``rpm_*`` columns are the *commanded* speeds (eq. (3) of ``u``), not the ESCs' feedback, and it
has no pitch rate.

*Telemetry log* (``.tlog``, as the service writes it): every frame of the board link. The board
is whoever sends SCALED_PRESSURE2; its ATTITUDE (pitch, pitch rate), ESC_STATUS (measured rpm)
and pressure are matched by ``time_boot_ms``, and each sample's command is the
SET_ACTUATOR_CONTROL_TARGET whose ``time_usec`` answers it (or the last before it). Depth
comes from pressure with the config's surface pressure, or, when the config leaves it to
calibration (null), the mean of the log's first ``service.calibration_samples`` readings (a
run that starts at the surface). A constant depth offset does not matter to the fit (each
segment's initial depth is fitted); only the surface margin reads absolute depth. A board
restart (time going back) starts a new run.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from autopilot.config import VehicleConfig
from autopilot.core.vehicle.sensing import depth_from_pressure
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.runlog import read_run_log
from autopilot_tools.identify import IdentifyError

Array = npt.NDArray[np.float64]

TLOG_STAMP_BYTES = 8
MAVLINK2_MAGIC = 0xFD
MAVLINK1_MAGIC = 0xFE
MAVLINK2_OVERHEAD = 12
"""Header (10) and CRC (2) around a MAVLink 2 payload; a signature adds 13."""
MAVLINK1_OVERHEAD = 8
SIGNATURE_BYTES = 13
MIN_SAMPLES = 20


@dataclass(frozen=True)
class Run:
    """One logged run on the board's sample instants (arrays of equal length)."""

    name: str
    t_s: Array
    depth_m: Array
    pitch_rad: Array
    pitch_rate_rad_s: Array
    """NaN where the log has none (a run log never has)."""
    command_rpm: Array
    """(n, 2) front and rear speed set-points sent for each sample, held until the next."""
    measured_rpm: Array | None
    """(n, 2) the ESCs' reported speeds at each sample (ESC_STATUS), if logged."""
    ballast_n: float = 0.0
    """How much larger B − W was in this run than in the runs without a ballast change (N)."""

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for name in ("depth_m", "pitch_rad", "pitch_rate_rad_s"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} rows, t_s {n}")
        if self.command_rpm.shape != (n, 2):
            raise ValueError(f"command_rpm has shape {self.command_rpm.shape}, need ({n}, 2)")
        if self.measured_rpm is not None and self.measured_rpm.shape != (n, 2):
            raise ValueError(f"measured_rpm has shape {self.measured_rpm.shape}")

    @property
    def has_pitch_rate(self) -> bool:
        return bool(np.any(np.isfinite(self.pitch_rate_rad_s)))


def read_csv_run(path: Path) -> Run:
    try:
        rows = list(read_run_log(path))
    except (OSError, UnicodeDecodeError) as exc:
        raise IdentifyError(f"{path}: cannot read: {exc}") from None
    except (ValueError, TypeError, KeyError) as exc:
        raise IdentifyError(f"{path}: not a run log: {exc}") from None
    if len(rows) < MIN_SAMPLES:
        raise IdentifyError(f"{path}: {len(rows)} samples; the fit needs at least {MIN_SAMPLES}")

    def column(name: str) -> Array:
        return np.array([getattr(r, name) for r in rows], dtype=float)

    return Run(
        name=str(path),
        t_s=column("t_s"),
        depth_m=column("depth_m"),
        pitch_rad=column("pitch_rad"),
        pitch_rate_rad_s=np.full(len(rows), math.nan),
        command_rpm=np.column_stack([column("rpm_front"), column("rpm_rear")]),
        measured_rpm=None,
    )


def tlog_frames(data: bytes) -> Iterator[bytes]:
    """The MAVLink frames of a tlog (8-byte stamp, frame), up to a truncated or foreign tail."""
    i = 0
    while i + TLOG_STAMP_BYTES + 2 <= len(data):
        start = i + TLOG_STAMP_BYTES
        magic, length = data[start], data[start + 1]
        if magic == MAVLINK2_MAGIC:
            signed = start + 2 < len(data) and data[start + 2] & 0x01
            size = MAVLINK2_OVERHEAD + length + (SIGNATURE_BYTES if signed else 0)
        elif magic == MAVLINK1_MAGIC:
            size = MAVLINK1_OVERHEAD + length
        else:
            return
        if start + size > len(data):
            return
        yield data[start : start + size]
        i = start + size


@dataclass
class _Sample:
    t_ms: int
    press_hpa: float
    pitch: float = math.nan
    pitch_rate: float = math.nan
    rpm: tuple[float, float] = (math.nan, math.nan)


@dataclass
class _Part:
    """The board's streams between two restarts."""

    samples: dict[int, _Sample] = field(default_factory=dict)
    """By time_boot_ms, in arrival order."""
    attitude: dict[int, tuple[float, float]] = field(default_factory=dict)
    esc: dict[int, tuple[float, float]] = field(default_factory=dict)
    commands: list[tuple[int, float, float]] = field(default_factory=list)
    """(time_usec, front, rear) of each SET_ACTUATOR_CONTROL_TARGET."""
    last_ms: int = -1


def read_tlog_runs(path: Path, config: VehicleConfig) -> list[Run]:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise IdentifyError(f"{path}: cannot read: {exc}") from None
    decoder = mavlink2.MAVLink(None)
    board: tuple[int, int] | None = None
    parts = [_Part()]
    frames = bad = 0
    for frame in tlog_frames(data):
        frames += 1
        try:
            msg = decoder.decode(bytearray(frame))
        except (mavlink2.MAVError, struct.error, IndexError, KeyError):
            bad += 1
            continue
        kind = msg.get_type()
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        part = parts[-1]
        if kind == "SCALED_PRESSURE2":
            board = board or source
            if source != board:
                continue
            t_ms = int(msg.time_boot_ms)
            if t_ms < part.last_ms:  # the board restarted: a new run
                part = _Part()
                parts.append(part)
            part.last_ms = t_ms
            part.samples.setdefault(t_ms, _Sample(t_ms, float(msg.press_abs)))
        elif kind == "ATTITUDE" and source == board:
            part.attitude[int(msg.time_boot_ms)] = (float(msg.pitch), float(msg.pitchspeed))
        elif kind == "ESC_STATUS" and source == board:
            part.esc[int(msg.time_usec) // 1000] = (float(msg.rpm[0]), float(msg.rpm[1]))
        elif kind == "SET_ACTUATOR_CONTROL_TARGET":
            part.commands.append(
                (int(msg.time_usec), float(msg.controls[0]), float(msg.controls[1]))
            )
    if board is None:
        raise IdentifyError(
            f"{path}: no SCALED_PRESSURE2 in {frames} frames ({bad} undecodable): "
            "not a tlog of the board link"
        )
    runs = []
    for index, part in enumerate(parts):
        if len(part.samples) < MIN_SAMPLES:
            continue
        for t_ms, s in part.samples.items():
            s.pitch, s.pitch_rate = part.attitude.get(t_ms, (math.nan, math.nan))
            s.rpm = part.esc.get(t_ms, (math.nan, math.nan))
        name = str(path) if index == 0 else f"{path}#{index + 1}"
        runs.append(_tlog_run(name, list(part.samples.values()), part.commands, config))
    if not runs:
        raise IdentifyError(f"{path}: fewer than {MIN_SAMPLES} board samples")
    return runs


def _tlog_run(
    name: str,
    samples: list[_Sample],
    commands: list[tuple[int, float, float]],
    config: VehicleConfig,
) -> Run:
    svc = config.service
    press = np.array([s.press_hpa for s in samples])
    surface = svc.surface_pressure_hpa
    if surface is None:
        first = press[np.isfinite(press)][: svc.calibration_samples]
        surface = float(np.mean(first)) if len(first) else math.nan
    rho = config.vehicle.rho_kg_m3
    depth = np.array([depth_from_pressure(p, surface, rho, svc.gravity_m_s2) for p in press])
    # The command in force from each sample on: the one answering it, else the last one before.
    commands.sort(key=lambda c: c[0])
    stamps = np.array([c[0] for c in commands], dtype=float)
    t_us = np.array([s.t_ms * 1000.0 for s in samples])
    latest = np.searchsorted(stamps, t_us, side="right") - 1
    scale = config.thrusters.max_rpm
    command = np.full((len(samples), 2), math.nan)
    have = latest >= 0
    if commands:
        controls = np.array([(c[1], c[2]) for c in commands]) * scale
        command[have] = controls[latest[have]]
    measured = np.array([s.rpm for s in samples], dtype=float)
    return Run(
        name=name,
        t_s=np.array([s.t_ms / 1000.0 for s in samples]),
        depth_m=depth,
        pitch_rad=np.array([s.pitch for s in samples]),
        pitch_rate_rad_s=np.array([s.pitch_rate for s in samples]),
        command_rpm=command,
        measured_rpm=measured if np.any(np.isfinite(measured)) else None,
    )


def read_runs(path: Path, config: VehicleConfig) -> list[Run]:
    """The runs in one log file: a run log (``.csv``) or a telemetry log (``.tlog``)."""
    if not path.is_file():
        raise IdentifyError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return [read_csv_run(path)]
    if suffix == ".tlog":
        return read_tlog_runs(path, config)
    raise IdentifyError(f"{path}: expected a run log (.csv) or a telemetry log (.tlog)")
