"""One campaign run in a worker: build its controller, fly the closed loop, return its row.

:func:`execute` is what the process pool and the Dask workers call. It never raises: a run
that fails (a tuning with Nc > Np, a solver that cannot be set up, a bug) comes back as a row
with ``status`` ``error`` and the exception's type and message in ``error``, so one bad run
does not stop a campaign. ``status`` is otherwise ``ok`` (the mission completed) or
``incomplete`` (it did not within the campaign's ``max_duration_s``).
"""

from __future__ import annotations

import time
from typing import Any

from autopilot.config import Tuning
from autopilot.core.controller import Controller
from autopilot.core.disturbance import DisturbanceFeedforward
from autopilot.core.mission import setpoints
from autopilot.core.pid import PidController
from autopilot.errors import ModelError
from autopilot.runlog import Sample
from autopilot.typedyaml import Invalid
from sitl.campaign_spec import RunSpec
from sitl.metrics import run_metrics
from sitl.simulate import RunOutcome, SampleController, closed_loop

STATUS_OK = "ok"
STATUS_INCOMPLETE = "incomplete"
STATUS_ERROR = "error"
MAX_ERROR_CHARS = 300


def _checked(tuning: Tuning) -> Tuning:
    try:
        tuning.validate()
    except Invalid as exc:
        raise ModelError(f"tuning {exc.key}: {exc.reason}") from None
    return tuning


def build_controller(spec: RunSpec) -> tuple[SampleController, str]:
    """The controller of a run, designed on ``spec.design``, and its run-log label."""
    if spec.controller == "pid":
        if spec.pid is None:
            raise ModelError("a pid run needs PID settings")
        pid = PidController(spec.design, spec.pid, spec.design.limits)
        return pid, pid.label
    if spec.tuning is None:
        raise ModelError("an mpc run needs a tuning")
    tuning = _checked(spec.tuning)
    dob = (
        DisturbanceFeedforward(spec.design.vehicle, spec.design.controller.sample_time_s, spec.dob)
        if spec.dob is not None
        else None
    )
    mpc = Controller(
        spec.design, tuning, spec.design.limits, spec.design.controller.solver, disturbance=dob
    )
    label = f"Np={tuning.np} Nc={tuning.nc} r_w={tuning.r_w:g} r_o={tuning.r_o:g}"
    if spec.dob is not None:
        label += f" dob={spec.dob.force_noise_n:g}"
    return mpc, label


def fly(spec: RunSpec, timed: bool = False) -> tuple[list[Sample], RunOutcome]:
    """The run's samples and outcome (``timed``: wall-clock step times in the samples)."""
    controller, label = build_controller(spec)
    outcome: list[RunOutcome] = []
    samples = list(
        closed_loop(
            spec.plant,
            spec.mission,
            max_duration_s=spec.max_duration_s,
            clock=time.perf_counter if timed else None,
            outcome=outcome,
            controller=controller,
            label=label,
        )
    )
    return samples, outcome[0]


def execute(spec: RunSpec) -> dict[str, Any]:
    """The results row of one run: identity, status, error text, wall time and metrics."""
    started = time.perf_counter()
    row: dict[str, Any] = {"key": spec.key, "status": STATUS_ERROR, "error": ""}
    try:
        samples, outcome = fly(spec, timed=True)
        metrics = run_metrics(
            samples,
            setpoints(spec.mission),
            spec.design.limits,
            spec.plant.simulator.buoyancy_steps,
            outcome.complete,
            spec.design.failsafe.saturation_timeout_s,
            spec.solve_budget_s,
        )
        row |= metrics
        row["status"] = STATUS_OK if outcome.complete else STATUS_INCOMPLETE
    except Exception as exc:  # a failed run is a result, not the end of the campaign
        text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        row["error"] = text[:MAX_ERROR_CHARS]
    row["elapsed_s"] = round(time.perf_counter() - started, 3)
    return row
