"""The identification manoeuvre (pure): thrust steps around hover on the sum and the difference.

Frame: z positive down, θ positive nose-up, thrust positive pushing the vehicle down.

The mission item MAV_CMD_NAV_IDENTIFY (:mod:`autopilot.core.vehicle.mission`) flies, at its depth z
and inside its band b, what the fit of docs/identification.md needs and a depth-and-pitch
mission does not give: steps on the sum of the two thrusts (heave: m_z, B − W, C_Dw of (2)) and
on their difference (pitch: I_y, z_g·W, C_Dq of (1)), held long enough for the drag to show.

1. **Settle** (the sequencer, :func:`autopilot.core.vehicle.mission.advance`): the MPC holds z
   until the depth has stayed within :data:`SETTLE_BAND_M` (or b, if narrower) for
   :data:`SETTLE_S`. The mean of its thrust over the last :data:`HOVER_S` of that is the hover
   thrust u_h (front, rear): B − W, shared between the thrusters so that their moments cancel, as
   the vehicle itself finds it (the MPC's integrator of (6)–(9) leaves no steady error).
2. **Excite** for the item's duration: u = u_h + ΔS·s + ΔD·d, where s = (−x_r, x_f)/(x_f − x_r)
   is the moment-free share of a change of the sum and d = (−½, ½) a nose-up change of the
   difference T_r − T_f that leaves the sum alone; ΔS = ±A_S and ΔD = ±A_D follow two maximal-length
   pseudo-random binary sequences (:func:`level`), held :data:`SUM_DWELL_S` and
   :data:`DIFFERENCE_DWELL_S` per value. The command is clipped to (17) and slewed within (18) from
   u(k−1) by the rule the safe thrust follows (:func:`autopilot.core.control.limits.toward`), and
   the controller is told what was applied, so its observer (19) follows and the MPC can take over
   at any sample from where the steps left the thrusters.
3. **Guards on the depth error** e = depth − z: beyond b/2 the sum's step is the one that pushes
   back toward z (the steps stay ±A_S; they only stop wandering off with the sequence's running
   sum); beyond 0.7 b (:data:`TAKEOVER_FRACTION`) the MPC flies z again, until the depth is
   back within b/2, then the steps resume where the schedule has got to. The schedule runs on
   the item's clock, so the item ends :data:`SETTLE_S` plus its duration after the vehicle
   first settled, whatever the guards did.

Nothing here changes the failsafes: the control sample still judges every sample, stepped or
not, by the same rules (the DISTURBANCE test sees the applied thrust and the error against b).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

from autopilot.config.control import Limits
from autopilot.config.vehicle import VehicleParams
from autopilot.core.control.limits import toward

SETTLE_S = 20.0
"""How long the depth must stay in the settle band before the steps start."""
SETTLE_BAND_M = 0.2
"""Section 4's ±0.2 m: the MPC has settled, its thrust is the hover thrust."""
HOVER_S = 10.0
"""The hover thrust is the MPC's mean thrust over the last this-many seconds of the settle."""
SUM_DWELL_S = 5.0
DIFFERENCE_DWELL_S = 7.0
"""How long each step is held: docs/identification.md found at least 5 s on the sum and 7 s on
the difference necessary for the drags; the two clocks are coprime, so the steps on the sum and
on the difference change together only every 35 s."""
PUSH_BACK_FRACTION = 0.5
"""Beyond this fraction of the band the sum's step pushes back toward the item's depth."""
TAKEOVER_FRACTION = 0.7
"""Beyond this fraction of the band the MPC flies the item's depth instead of the steps, so that
its braking stays inside the band: taking over at the band's edge, the MPC carried the heavier,
stiffer, less draggy test vehicle 0.08 m past it; at 0.7 the four SITL vehicles stay within
1.59-2.48 m of a 1.5-2.5 m band and step 126-155 s (tests/e2e/test_identify_mission.py)."""
RESUME_FRACTION = 0.5
"""After the MPC took over at the band's edge, the steps resume within this fraction of it."""
DEFAULT_BAND_M = 0.5
"""The band of an item whose band param is 0."""
MAX_DURATION_S = 3600.0
MAX_AMPLITUDE_N = 5.0
"""A step beyond this is taken as a typing error (the limits (17) are ±4.65 N about the
Delphin2's hover)."""
SURFACE_CLEARANCE_M = 0.3
"""The band must stay this far below the surface: nearer, the hull feels the surface and the
fit leaves the data out (docs/identification.md)."""

_PRBS_BITS = 9
_PRBS_PERIOD = (1 << _PRBS_BITS) - 1
"""x⁹ + x⁵ + 1 (ITU-T O.150's PRBS9): a maximal-length sequence of 511 values."""


@dataclass(frozen=True)
class Excitation:
    """An identification item's steps (its depth and band are the set-point's)."""

    duration_s: float
    """How long the steps go on after the settle."""
    sum_n: float
    """A_S, the step on T_f + T_r about hover, N."""
    difference_n: float
    """A_D, the step on T_r − T_f about hover, N (positive: nose-up)."""
    seed: int
    """Selects where in the sequences the steps start (the item's seq)."""

    @property
    def item_s(self) -> float:
        """The item's time once the vehicle has first settled: the settle and the steps."""
        return SETTLE_S + self.duration_s


@lru_cache(maxsize=16)
def _prbs(state: int) -> tuple[float, ...]:
    """One period of PRBS9 from a non-zero 9-bit ``state``, as ±1."""
    out = []
    for _ in range(_PRBS_PERIOD):
        bit = ((state >> (_PRBS_BITS - 1)) ^ (state >> 4)) & 1
        state = ((state << 1) | bit) & _PRBS_PERIOD
        out.append(1.0 if bit else -1.0)
    return tuple(out)


def level(seed: int, dwell_s: float, t_s: float) -> float:
    """The sequence ``seed`` at ``t_s`` after its start, each value held ``dwell_s``: ±1."""
    index = math.floor(t_s / dwell_s + 1e-9)  # board time is whole milliseconds
    return _prbs(seed % _PRBS_PERIOD + 1)[index % _PRBS_PERIOD]


def steps(excitation: Excitation, t_s: float) -> tuple[float, float]:
    """(ΔS, ΔD) of the schedule ``t_s`` after the steps started, N, before any guard."""
    s = level(2 * excitation.seed, SUM_DWELL_S, t_s)
    d = level(2 * excitation.seed + 1, DIFFERENCE_DWELL_S, t_s)
    return s * excitation.sum_n, d * excitation.difference_n


@dataclass(frozen=True)
class Geometry:
    """How a change of the sum and of the difference split onto (front, rear)."""

    sum_share: tuple[float, float]
    difference_share: tuple[float, float] = (-0.5, 0.5)

    @classmethod
    def of(cls, vehicle: VehicleParams) -> Geometry:
        span = vehicle.x_front_m - vehicle.x_rear_m
        return cls((-vehicle.x_rear_m / span, vehicle.x_front_m / span))


@dataclass(frozen=True)
class Manoeuvre:
    """What one identification item carries from sample to sample."""

    seq: int
    since_s: float
    """The settle window (the sequencer's in-band-since) the sums below belong to, or, once the
    steps run, when they started."""
    total_n: tuple[float, float] = (0.0, 0.0)
    count: int = 0
    hover_n: tuple[float, float] | None = None
    """u_h, fixed when the steps start."""
    guarded: bool = False
    """The MPC flies: the depth left the band and is not back within half of it yet."""


def settling(
    m: Manoeuvre | None, seq: int, inside_since_s: float | None, t_s: float, u: tuple[float, float]
) -> Manoeuvre | None:
    """The settle: the MPC's thrust ``u`` at ``t_s`` counted into the hover mean if it is in the
    last :data:`HOVER_S` of an unbroken stay in the band (since ``inside_since_s``)."""
    if inside_since_s is None:
        return None
    if m is None or m.seq != seq or m.since_s != inside_since_s or m.hover_n is not None:
        m = Manoeuvre(seq, inside_since_s)
    if t_s - inside_since_s < SETTLE_S - HOVER_S:
        return m
    total = (m.total_n[0] + u[0], m.total_n[1] + u[1])
    return Manoeuvre(seq, inside_since_s, total, m.count + 1)


def command(
    m: Manoeuvre | None,
    excitation: Excitation,
    seq: int,
    since_s: float,
    t_s: float,
    error_m: float,
    band_m: float,
    u_prev: tuple[float, float],
    limits: Limits,
    geometry: Geometry,
) -> tuple[tuple[float, float] | None, Manoeuvre]:
    """The stepped thrust at ``t_s`` (steps started at ``since_s``; depth error ``error_m``, m,
    positive too deep), or None where the MPC must fly (guard 3 of the module docstring)."""
    if m is None or m.seq != seq or m.hover_n is None or m.since_s != since_s:
        have = m is not None and m.seq == seq and m.count > 0
        # Without a settle behind it (never in practice: the sequencer settles first) the thrust
        # already applied is the best guess of hover.
        hover = (m.total_n[0] / m.count, m.total_n[1] / m.count) if have and m else u_prev
        m = Manoeuvre(seq, since_s, hover_n=hover)
    guarded = m.guarded
    if guarded and abs(error_m) <= RESUME_FRACTION * band_m:
        guarded = False
    elif not guarded and abs(error_m) > TAKEOVER_FRACTION * band_m:
        guarded = True
    if guarded != m.guarded:
        m = Manoeuvre(m.seq, m.since_s, m.total_n, m.count, m.hover_n, guarded)
    if guarded:
        return None, m
    d_sum, d_difference = steps(excitation, t_s - since_s)
    if abs(error_m) > PUSH_BACK_FRACTION * band_m:
        d_sum = -math.copysign(excitation.sum_n, error_m)  # too deep: less downward thrust
    hover = m.hover_n if m.hover_n is not None else u_prev
    s, d = geometry.sum_share, geometry.difference_share
    goal = (
        hover[0] + d_sum * s[0] + d_difference * d[0],
        hover[1] + d_sum * s[1] + d_difference * d[1],
    )
    return toward(u_prev, goal, limits), m
