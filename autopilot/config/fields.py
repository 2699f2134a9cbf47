"""How a config field declares its range and, if a ground station can set it live, its MAVLink
parameter (:func:`param`); and the ranges several sections share."""

from __future__ import annotations

from typing import Any

POSITIVE = {"gt": 0.0}
NON_NEGATIVE = {"ge": 0.0}

PARAM = "param"
"""Field metadata key: the MAVLink parameter name(s) that set this field live."""
PARAM_DOC = "param_doc"
ADVISED = "advised"
"""Field metadata key: (low, high, why) of the values the vehicle flies well with. A value
inside the range but outside these is accepted, with a warning that says why."""
PARAM_NAME_MAX = 16
"""MAVLink's param_id is 16 characters."""


def param(
    names: str | tuple[str, ...],
    doc: str,
    advised: tuple[float, float, str] | None = None,
    **checks: Any,
) -> dict[str, Any]:
    """Metadata of a field that is also a MAVLink parameter: its checks, name(s) and meaning.

    ``checks`` are the loader's (``gt``, ``ge``, ``lt``, ``le``, ``choices``); the parameter
    table takes its range from them. A pair names one parameter per entry, in order; a string
    with ``choices`` travels as the index of its choice. ``advised`` (low, high, why): see
    :data:`ADVISED`.
    """
    meta = {**checks, PARAM: names if isinstance(names, tuple) else (names,), PARAM_DOC: doc}
    if advised is not None:
        meta[ADVISED] = advised
    return meta


Pair = tuple[float, float]
"""(front, rear) thruster values, in that order everywhere."""


def plausible(low: float, high: float, *, low_open: bool = False) -> dict[str, float]:
    """Bounds no vehicle of this kind is outside: a value beyond them is a typing error, and
    would overflow the model (5) or the simulator before anything said so."""
    return {"gt" if low_open else "ge": low, "le": high}


GRAVITY_M_S2 = plausible(9.7, 9.9)
"""Earth's surface gravity is 9.76-9.84 m/s²: a slip (98.07) would make every depth measured
from pressure ten times too shallow, and the depth failsafe blind."""
SURFACE_PRESSURE_HPA = plausible(500.0, 1100.0)
"""Air pressure over water: 1100 hPa is above every sea-level record (1084), 500 hPa is a lake
at 5500 m."""
