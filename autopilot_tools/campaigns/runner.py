"""One campaign run in a worker: build its controller, fly the closed loop, return its row.

:func:`execute` is what the process pool and the Dask workers call. It never raises: a run
that fails (a tuning with Nc > Np, a solver that cannot be set up, a bug) comes back as a row
with ``status`` ``error`` and the exception's type and message in ``error``, so one bad run
does not stop a campaign. ``status`` is otherwise ``ok`` (the mission completed) or
``incomplete`` (it did not within the campaign's ``max_duration_s``).

:func:`~.digest.code_digest` hashes the source of every module that decides a run's outcome; it is
part of each run's key, and each row says which code flew it, so that a resumed campaign never
mixes rows of two versions of the controller, the simulator or the metrics, and a Dask worker
with other code installed is caught.
"""

from __future__ import annotations

import math
import time
from typing import Any

from autopilot.config.control import Limits, Tuning
from autopilot.core.control.controller import Controller
from autopilot.core.vehicle.params import tuning_label
from autopilot.core.vehicle.sample import SampleController
from autopilot.errors import ModelError
from autopilot.mavlink.mission_items import setpoints
from autopilot.runlog import Sample
from autopilot.typedyaml.building import Invalid
from autopilot_tools.analysis.metrics import run_metrics
from autopilot_tools.campaigns.digest import code_digest
from autopilot_tools.campaigns.spec import RunSpec
from autopilot_tools.pid import PidController
from sitl.closed_loop import RunOutcome, closed_loop
from sitl.faults import FaultSet

STATUS_OK = "ok"
STATUS_INCOMPLETE = "incomplete"
STATUS_ERROR = "error"
MAX_ERROR_CHARS = 300
CODE_HEX_DIGITS = 12


def _checked(what: str, value: Tuning | Limits) -> None:
    """The loader's cross-field checks, which a campaign's knobs bypass."""
    try:
        value.validate()
    except Invalid as exc:
        raise ModelError(f"{what} {exc.key}: {exc.reason}") from None


def build_controller(spec: RunSpec) -> tuple[SampleController, str]:
    """The controller of a run, designed on ``spec.design``, and its run-log label."""
    _checked("limits", spec.design.limits)
    if spec.controller == "pid":
        if spec.pid is None:
            raise ModelError("a pid run needs PID settings")
        pid = PidController(spec.design, spec.pid, spec.design.limits)
        return pid, pid.label
    if spec.tuning is None:
        raise ModelError("an mpc run needs a tuning")
    tuning = spec.tuning
    _checked("tuning", tuning)
    # The disturbance option is the tuning's (dob_force_noise_n), as the service builds it.
    mpc = Controller(spec.design, tuning, spec.design.limits, spec.design.controller.solver)
    label = tuning_label(None, tuning)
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
            design=spec.design,
            faults=FaultSet(spec.faults),
            until_surface=bool(spec.faults),
        )
    )
    return samples, outcome[0]


def execute(spec: RunSpec) -> dict[str, Any]:
    """The results row of one run: identity, status, error text, wall time and metrics."""
    started = time.perf_counter()
    row: dict[str, Any] = {"key": spec.key, "status": STATUS_ERROR, "error": "", "code": ""}
    row |= {"failsafe": "", "failsafe_t_s": math.nan, "surfaced_t_s": math.nan}
    row["fault_t_s"] = min((f.time_s for f in spec.faults), default=math.nan)
    try:
        row["code"] = code_digest()
        samples, outcome = fly(spec, timed=True)
        metrics = run_metrics(
            samples,
            setpoints(spec.mission),
            spec.design.limits,
            spec.plant.simulator.buoyancy_steps,
            outcome.complete,
            outcome.failsafe,
            spec.solve_budget_s,
        )
        row |= metrics
        row["failsafe"] = outcome.failsafe or ""
        row["failsafe_t_s"] = outcome.failsafe_t_s
        row["surfaced_t_s"] = outcome.surfaced_t_s
        row["status"] = STATUS_OK if outcome.complete else STATUS_INCOMPLETE
    except Exception as exc:  # a failed run is a result, not the end of the campaign
        text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        row["error"] = text[:MAX_ERROR_CHARS]
    row["elapsed_s"] = round(time.perf_counter() - started, 3)
    return row
