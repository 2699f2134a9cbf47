"""The emergency ascent: SURFACE that works when the vehicle is heavy (pure).

SURFACE starts gently: the thrusters slew to the minimum thrust u_min (17) at the rate limit (18),
and a positively buoyant vehicle rises with them turning, ready to act. The ascent is watched, as
LSTS DUNE watches a vehicle after an abort: over every FS_ASC_TOUT of it, a mean ascent slower
than FS_ASC_RATE, deeper than FS_SURF_DEPTH, means the vehicle is not rising (a flooded
compartment, a leak that keeps adding weight, a vehicle trimmed neutral), and the ascent goes one
step further:

0. ``gentle``: u_min on each thruster (the paper's minimum, pushing down a little);
1. ``reverse``: up to FS_ASC_REV of upward thrust on each thruster (eq. (3) with its sign),
   slewed at the rate limit;
2. ``drop-weight``: as 1, and the drop-weight released (FS_ASC_DROP), for good.

A failsafe whose action is ``ascent`` (a critical battery) starts at step 1. A thruster known to
have failed is stopped, whatever the step: the other brings the vehicle up. Each step is
announced; so is reaching the surface. The steps never go back while the vehicle is in SURFACE:
a vehicle that needed reverse thrust to rise needs it to stay up.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.config.control import Limits
from autopilot.config.failsafe import FailsafeParams
from autopilot.core.control.limits import slew
from autopilot.core.vehicle.events import Say, Severity

GENTLE, REVERSE, DROP = 0, 1, 2
STEP_NAMES = ("gentle", "reverse", "drop-weight")


@dataclass(frozen=True)
class Ascent:
    """Where an emergency ascent stands."""

    step: int = GENTLE
    since_s: float | None = None
    """When the current step began (None: not started yet)."""
    window: tuple[tuple[float, float], ...] = ()
    """(time s, depth m) over the last FS_ASC_TOUT."""
    surfaced: bool = False
    """The surface was reached (and announced) in this ascent."""

    @property
    def drop_weight(self) -> bool:
        return self.step >= DROP


def start(step: int) -> Ascent:
    """A new ascent from ``step`` (GENTLE, or REVERSE for an ``ascent`` action)."""
    return Ascent(step=step)


def progress(
    ascent: Ascent, t_s: float, depth_m: float, settings: FailsafeParams
) -> tuple[Ascent, tuple[Say, ...]]:
    """One sample of the ascent at ``depth_m``: the next step if it is not rising."""
    since = ascent.since_s if ascent.since_s is not None else t_s
    kept = [(t, z) for t, z in ascent.window if t_s - t <= settings.ascent_window_s]
    window = (*kept, (t_s, depth_m))
    at_surface = depth_m <= settings.surface_depth_m
    if at_surface and not ascent.surfaced:
        said = Say(Severity.NOTICE, f"at the surface ({depth_m:.2f} m): holding it there")
        return Ascent(ascent.step, since, window, True), (said,)
    if at_surface or t_s - since < settings.ascent_window_s:
        return Ascent(ascent.step, since, window, ascent.surfaced), ()
    (t_old, z_old) = window[0]
    rate = (z_old - depth_m) / (t_s - t_old) if t_s > t_old else 0.0
    following = _next_step(ascent.step, settings)
    if rate >= settings.ascent_rate_m_s or following == ascent.step:
        return Ascent(ascent.step, since, window, ascent.surfaced), ()
    what = "reverse thrust" if following == REVERSE else "releasing the drop-weight"
    said = Say(
        Severity.EMERGENCY,
        f"SURFACE: not rising ({rate:+.2f} m/s over {t_s - t_old:.0f} s at {depth_m:.2f} m): "
        f"{what}",
    )
    return Ascent(following, t_s, window, ascent.surfaced), (said,)


def _next_step(step: int, settings: FailsafeParams) -> int:
    if step == GENTLE and settings.reverse_thrust_n > 0.0:
        return REVERSE
    if step <= REVERSE and settings.drop_weight:
        return DROP
    return step


def thrust(
    ascent: Ascent,
    limits: Limits,
    settings: FailsafeParams,
    u_prev: tuple[float, float],
    failed: frozenset[int],
) -> tuple[float, float]:
    """The ascent's command: its step's goal for each working thruster, a failed one stopped,
    slewed from u(k−1) at the rate limit (18)."""
    if ascent.step == GENTLE:
        goal = limits.u_min_n
    else:
        goal = (-settings.reverse_thrust_n, -settings.reverse_thrust_n)
    goal = (0.0 if 0 in failed else goal[0], 0.0 if 1 in failed else goal[1])
    return slew(u_prev, goal, limits)
