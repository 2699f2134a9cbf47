"""The thrust limits (17)–(18) applied to a command the MPC did not plan (pure).

The MPC meets (17)–(18) inside its QP; a command that comes from elsewhere — the safe thrust of
:mod:`autopilot.core.vehicle.sample`, the identification steps of
:mod:`autopilot.core.vehicle.excitation` — meets them here, by one rule: the goal clipped to the
amplitude limits (17), then at most one move toward it within the rate limits (18) per sample. From
a u(k−1) inside (17) the result is inside (17) and (18) both. Thrust in N, (front, rear), positive
pushing down.
"""

from __future__ import annotations

from autopilot.config.control import Limits


def slew(
    u_prev: tuple[float, float], goal: tuple[float, float], limits: Limits
) -> tuple[float, float]:
    """One move from ``u_prev`` toward ``goal`` within the rate limit (18) of each thruster."""
    moved = []
    for i in range(2):
        step = min(max(goal[i] - u_prev[i], limits.du_min_n[i]), limits.du_max_n[i])
        moved.append(u_prev[i] + step)
    return (moved[0], moved[1])


def clip(u: tuple[float, float], limits: Limits) -> tuple[float, float]:
    """``u`` within the amplitude limits (17) of each thruster."""
    return (
        min(max(u[0], limits.u_min_n[0]), limits.u_max_n[0]),
        min(max(u[1], limits.u_min_n[1]), limits.u_max_n[1]),
    )


def toward(
    u_prev: tuple[float, float], goal: tuple[float, float], limits: Limits
) -> tuple[float, float]:
    """The command for ``goal``: clipped to (17), then slewed from ``u_prev`` within (18)."""
    return slew(u_prev, clip(goal, limits), limits)
