"""Bench rows of the envelope MPC: its controller step in the offline flight loop, at speeds.

For each speed demand the flight loop (:mod:`sitl.flight_loop`) flies the envelope MPC from rest
to that speed and steps the depth between 1 m and 2 m at it, over and over, for the bench's
number of samples; every ``EnvelopeController.step`` is timed: the speed estimate, the model
scheduled on it with its ZOH (5), the observer gain, the QP built and solved by DAQP cold, the
observer (19) and the speed loop. Thrust by eq. (3) is the flight loop's, outside the timed call.
The step rebuilds its QP every sample, so it is judged against the vehicle's budget for one solve
(the config's ``controller.solver.time_limit_s``), not the paper's step.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.core.control.envelope.controller import (
    EnvelopeController,
    EnvelopeState,
    EnvelopeStep,
    Vector,
)
from autopilot.errors import AutopilotError
from autopilot_tools.bench.rows import Row
from sitl.flight_loop import Leg, fly

ENVELOPE = "envelope"
"""The name ``--tuning`` takes for the envelope MPC (the config's tuning of that formulation)."""
SPEEDS_M_S = (0.0, 0.5, 1.0)
"""Speed demands the step is timed at: hover, the thrusters' and the fins' shared middle, flight."""
DEPTHS_M = (1.0, 2.0)
HOLD_S = 30.0
"""Each depth is held this long before the next step."""
WARM_UP_S = 20.0


class TimedEnvelope:
    """An envelope controller whose ``step`` is timed in wall and this thread's CPU time."""

    def __init__(self, inner: EnvelopeController) -> None:
        self.inner = inner
        self.wall_us: list[float] = []
        self.cpu_us: list[float] = []
        self.steps: list[EnvelopeStep] = []

    def __getattr__(self, name: str) -> Any:
        """Everything but ``step`` is the controller's own (its model, its plane)."""
        return getattr(self.inner, name)

    def start(self, y0: Vector, speed_m_s: float = 0.0) -> EnvelopeState:
        return self.inner.start(y0, speed_m_s)

    def step(
        self,
        state: EnvelopeState,
        y: Vector,
        reference: Vector,
        speed_demand_m_s: float,
        measured_speed_m_s: float | None = None,
    ) -> tuple[EnvelopeStep, EnvelopeState]:
        cpu = time.thread_time()
        wall = time.perf_counter()
        out = self.inner.step(state, y, reference, speed_demand_m_s, measured_speed_m_s)
        ended = time.perf_counter()
        self.cpu_us.append((time.thread_time() - cpu) * 1e6)
        self.wall_us.append((ended - wall) * 1e6)
        self.steps.append(out[0])
        return out


def depth_steps(speed_m_s: float, samples: int, h: float) -> tuple[Leg, ...]:
    """Legs alternating between the bench's depths at ``speed_m_s``, ``samples`` long at least."""
    count = int(np.ceil(samples * h / HOLD_S)) + 1
    return tuple(Leg(DEPTHS_M[i % 2], speed_m_s, HOLD_S) for i in range(count))


def envelope_rows(config: VehicleConfig, steps: int, progress: Callable[[str], None]) -> list[Row]:
    """One row per speed of :data:`SPEEDS_M_S`, each ``steps`` timed controller steps."""
    tuning = config.controller.envelope_tuning()
    if config.controller.envelope is None or config.vertical_plane is None or tuning is None:
        raise ValueError(
            "the envelope rows need the config's controller.envelope, vertical_plane and a "
            "tuning of formulation envelope"
        )
    h = config.controller.sample_time_s
    rows = []
    for speed in SPEEDS_M_S:
        progress(f"{ENVELOPE}: flight loop at {speed:g} m/s (DAQP)")
        legs = depth_steps(speed, steps, h)
        for _ in fly(config, legs, EnvelopeController(config), max_duration_s=WARM_UP_S):
            pass
        gc.collect()
        timed = TimedEnvelope(EnvelopeController(config))
        for _ in fly(config, legs, timed, max_duration_s=(steps + 2) * h):
            pass  # a sample or two beyond, since a run's first sample starts the observer
        if len(timed.steps) < steps:
            raise AutopilotError(
                f"the envelope's flight at {speed:g} m/s ended after {len(timed.steps)} of "
                f"{steps} samples (a failsafe latched): its step is not timed on a short run"
            )
        plans = [s.plan for s in timed.steps[:steps]]
        wall = np.array(timed.wall_us[:steps])
        cpu = timed.cpu_us[:steps]
        rows.append(
            Row(
                kind="controller_step",
                tuning=tuning,
                tuning_name=f"{ENVELOPE} {speed:g} m/s",
                solver="daqp",
                timed="EnvelopeController.step",
                wall_us=wall,
                own_us=np.array([p.solve_time_s * 1e6 for p in plans]),
                iterations=np.array([p.iterations for p in plans], dtype=float),
                max_error_n=float("nan"),  # solved cold by DAQP: it is the exact optimum
                active_share=float("nan"),
                ratio=1.0,
                failed=sum(not p.ok for p in plans),
                extra={
                    "formulation": ENVELOPE,
                    "speed_demand_m_s": speed,
                    "cpu_median_us": float(np.median(cpu)),
                    "cpu_p99_us": float(np.percentile(cpu, 99)),
                    "budget_us": config.controller.solver.time_limit_s * 1e6,
                },
            )
        )
    return rows
