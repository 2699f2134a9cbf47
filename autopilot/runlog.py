"""The run log: one CSV row per control sample, written by the offline loop and the service alike.

Columns (units in the names; angles in rad, thrust in N, speeds in rev/min):

    t_s, depth_m, pitch_rad, depth_ref_m, pitch_ref_rad, u_front_n, u_rear_n, du_front_n,
    du_rear_n, rpm_front, rpm_rear, solve_us, solver_status, mission_seq, iterations, step_us,
    mode, true_depth_m, true_pitch_rad, buoyancy_surplus_n, tuning, pitch_rate_rad_s,
    esc_rpm_front, esc_rpm_rear, speed_ref_m_s, surge_m_s, fin_angle_rad, propeller_thrust_n

``depth_m``, ``pitch_rad`` and ``pitch_rate_rad_s`` are what the controller measured (the
board's ATTITUDE); ``rpm_*`` are the speeds commanded for ``u`` by eq. (3), ``esc_rpm_*`` the
speeds the ESCs reported (ESC_STATUS), empty until a report came; ``true_*`` and
``buoyancy_surplus_n`` are the simulator's truth, empty when the run is on a real board.
``solver_status`` is OSQP's status, ``excitation`` where an identification item stepped the
thrust itself (autopilot/core/vehicle/excitation.py), ``idle`` without a set-point.
``tuning`` names the controller that flew the sample (its Np, Nc and r_w), so a parameter
change shows at the sample where it took effect.
``solve_us`` is OSQP's own solve time; ``step_us`` the wall time of the whole controller step
(observer, QP, eq. (3)), empty where no clock was used. ``mission_seq`` is the index of the
mission item being flown, −1 outside a mission. ``speed_ref_m_s`` is the forward speed through
the water the set-point asks (a mission's MAV_CMD_DO_CHANGE_SPEED or the command's; 0 in hover,
empty without a set-point), ``surge_m_s`` the controller's estimate of the surge speed (0 on a
vehicle that only hovers). ``fin_angle_rad`` is the sternplanes' commanded angle (positive
lifting the stern) and ``propeller_thrust_n`` the propeller's thrust the controller expects of
its set-point, both empty where the controller flies the thrusters alone.

The last seven columns came later: a log written before them reads with them empty (NaN).
"""

from __future__ import annotations

import csv
import math
import operator
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import IO


@dataclass(frozen=True)
class Sample:
    t_s: float
    depth_m: float
    pitch_rad: float
    depth_ref_m: float
    pitch_ref_rad: float
    u_front_n: float
    u_rear_n: float
    du_front_n: float
    du_rear_n: float
    rpm_front: float
    rpm_rear: float
    solve_us: float
    solver_status: str
    mission_seq: int
    iterations: int = 0
    step_us: float = math.nan
    mode: str = "AUTO"
    true_depth_m: float = math.nan
    true_pitch_rad: float = math.nan
    buoyancy_surplus_n: float = math.nan
    tuning: str = ""
    pitch_rate_rad_s: float = math.nan
    esc_rpm_front: float = math.nan
    esc_rpm_rear: float = math.nan
    speed_ref_m_s: float = math.nan
    surge_m_s: float = math.nan
    fin_angle_rad: float = math.nan
    propeller_thrust_n: float = math.nan


COLUMNS = tuple(f.name for f in fields(Sample))
_values = operator.attrgetter(*COLUMNS)
"""The row of a Sample, fast (dataclasses.astuple deep-copies: 100 µs a row)."""
_TYPES = {f.name: f.type for f in fields(Sample)}
LATER_COLUMNS = (
    "pitch_rate_rad_s",
    "esc_rpm_front",
    "esc_rpm_rear",
    "speed_ref_m_s",
    "surge_m_s",
    "fin_angle_rad",
    "propeller_thrust_n",
)
"""Columns an older run log lacks; read as NaN there."""


def _cell(value: object) -> str:
    # float() first: a numpy float64 is a float too, and its repr is "np.float64(…)" (numpy ≥ 2).
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(float(value))
    return str(value)


class RunLogWriter:
    """Writes samples to an open text stream with a header; flushes on request."""

    def __init__(self, stream: IO[str]) -> None:
        self._stream = stream
        self._writer = csv.writer(stream, lineterminator="\n")
        self._writer.writerow(COLUMNS)

    def write(self, sample: Sample) -> None:
        self._writer.writerow([_cell(v) for v in _values(sample)])

    def flush(self) -> None:
        self._stream.flush()


def write_run_log(path: str | Path, samples: Iterable[Sample]) -> int:
    """Write all samples to ``path``; returns how many."""
    count = 0
    with open(path, "w", encoding="utf-8", newline="") as stream:
        writer = RunLogWriter(stream)
        for sample in samples:
            writer.write(sample)
            count += 1
    return count


def _parse(name: str, text: str) -> object:
    kind = _TYPES[name]
    if kind in ("float", float):
        return math.nan if text == "" else float(text)
    if kind in ("int", int):
        return int(text)
    return text


def read_run_log(path: str | Path) -> Iterator[Sample]:
    """Read a run log written by :class:`RunLogWriter` (unknown extra columns are ignored, and
    an older log's missing :data:`LATER_COLUMNS` are NaN).

    Only a regular file: a device or a pipe (``/dev/zero``) would be read for ever."""
    if Path(path).exists() and not Path(path).is_file():  # a missing file: open says so
        raise ValueError(f"{path}: not a regular file")
    with open(path, encoding="utf-8", newline="") as stream:
        reader = csv.DictReader(stream)
        have = set(reader.fieldnames or [])
        missing = [c for c in COLUMNS if c not in have and c not in LATER_COLUMNS]
        if missing:
            raise ValueError(f"{path}: run log lacks columns {', '.join(missing)}")
        names = [c for c in COLUMNS if c in have]
        for row in reader:
            yield Sample(**{name: _parse(name, row[name]) for name in names})  # type: ignore[arg-type]
