"""(B1) the thrust blocks of the drag-aware MPC, growing geometrically over N_p, and the windows
the drag rollout (B4) steps over."""

from __future__ import annotations

import itertools

from autopilot.errors import ModelError


def block_starts(np_: int, nc: int) -> tuple[int, ...]:
    """(B1): s_0 = 0 < s_1 < … < s_Nc = Np, block lengths growing geometrically from one."""
    if not 1 <= nc <= np_:
        raise ModelError(f"need Np ≥ Nc ≥ 1, got Np={np_}, Nc={nc}")

    def total(ratio: float) -> float:
        return float(nc) if ratio == 1.0 else (ratio**nc - 1.0) / (ratio - 1.0)

    low, high = 1.0, 2.0
    while total(high) < np_:
        high *= 2.0
    for _ in range(200):  # bisection on the ratio; total() is increasing in it
        middle = 0.5 * (low + high)
        low, high = (middle, high) if total(middle) < np_ else (low, middle)
    ratio = 0.5 * (low + high)
    starts = [0]
    reach = 0.0
    for b in range(nc - 1):
        reach += ratio**b
        # At least one sample per block, and room left for the blocks still to come.
        starts.append(max(starts[-1] + 1, min(round(reach), np_ - (nc - 1 - b))))
    starts.append(np_)
    return tuple(starts)


ROLLOUT_MAX_WINDOW = 8
"""Longest step of the drag rollout (B4), samples: a block longer than this is rolled out in
nearly equal windows of at most this many samples, and the drag remainder is held over each.

The drag changes with a time constant of m_z/(2c|w|) ≈ 1.5 s at cruise speed, fifteen samples;
a rollout on every sample cost as much as the rest of the controller step together."""


def rollout_windows(
    starts: tuple[int, ...], max_window: int = ROLLOUT_MAX_WINDOW
) -> tuple[int, ...]:
    """The rollout's window starts: each block of (B1) cut into windows of ≤ ``max_window``."""
    if max_window < 1:
        raise ModelError(f"rollout windows need at least one sample, got {max_window}")
    cuts: list[int] = []
    for begin, end in itertools.pairwise(starts):
        pieces = -(-(end - begin) // max_window)
        cuts += [begin + round(i * (end - begin) / pieces) for i in range(pieces)]
    return (*cuts, starts[-1])
