"""Record the QPs of a closed-loop run and replay them to any solver, so all see the same problems.

The closed loop (``sitl.closed_loop.closed_loop``) logs, per sample k, the measurement y(k), the
set-point r(k), the applied move Δu(k) and u(k). The observer (19) is deterministic, so the
estimates x̂(k) the controller planned from are rebuilt exactly: x̂(0) = [0; y(0)],
x̂(k+1) = update(x̂(k), y(k), Δu(k)); u(k−1) is the previous sample's u (0 at the start from
rest). From (x̂(k), r(k), u(k−1)) every solver gets the identical QP. Replaying the OSQP backend
in the same order from a fresh setup reproduces the logged moves bit for bit, which the bench
reports as a check that the recording is faithful.

The exact reference is DAQP (an active-set solver, exact up to its 1e-6 primal tolerance) solved
cold on every problem, the same oracle as ``tests/unit/test_mpc.py``.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from importlib import import_module

import numpy as np
from numpy.typing import NDArray

from autopilot.config import VehicleConfig
from autopilot.config.control import SolverSettings, Tuning
from autopilot.core.control.controller import Controller, StepResult
from autopilot.core.control.formulation import ControllerState
from autopilot.core.control.observer import Observer
from autopilot.core.control.qp import QpProblem
from autopilot.core.control.thrusters import PlaneCommand
from autopilot.errors import SolverError
from autopilot.mavlink.mission_items import MissionItem, waypoint
from autopilot.runlog import Sample
from sitl.closed_loop import closed_loop

Vector = NDArray[np.float64]

TANK_TEST_DEPTHS_M = (1.0, 3.0, 2.0)
"""Section 4: the set-points of the tank test, repeated for as long as the run lasts."""
ACTIVE_TOL_N = 1e-6
"""A row of the exact solution within this of its bound counts as an active constraint."""
WARM_UP_S = 20.0
"""Simulated time of an untimed run first, so imports and allocator warm-up are not counted."""


def repeated_tank_test(steps: int, sample_time_s: float) -> tuple[MissionItem, ...]:
    """Enough repetitions of 1 → 3 → 2 m (60 s holds) to last ``steps`` samples."""
    per_item_s = 60.0  # the hold alone lasts 60 s, so the mission outlasts the run
    count = int(steps * sample_time_s / per_item_s) + len(TANK_TEST_DEPTHS_M)
    depths = [TANK_TEST_DEPTHS_M[i % len(TANK_TEST_DEPTHS_M)] for i in range(count)]
    return tuple(waypoint(i, d, 60.0, 0.2) for i, d in enumerate(depths))


@dataclass(frozen=True)
class Problem:
    """One sample's QP inputs: estimate x̂(k), set-point r(k), applied input u(k−1)."""

    x: Vector
    r: Vector
    u_prev: Vector


@dataclass(frozen=True)
class RecordedRun:
    """A timed closed-loop run and the QPs its controller solved."""

    samples: tuple[Sample, ...]
    problems: tuple[Problem, ...]
    step_us: Vector
    """Wall time of each controller step (observer, QP, eq. (3))."""
    step_cpu_us: Vector
    """CPU time of this thread in each step: the wall time less what other processes took."""
    own_us: Vector
    """The backend's own reported solve time of each step."""
    applied_du: NDArray[np.float64]
    """Δu(k) the controller applied, shape (steps, 2)."""
    accepted: NDArray[np.bool_]
    """Whether the solve of each sample was accepted; if not, Δu(k) came from the fallback."""

    @property
    def failed(self) -> int:
        """Samples whose solve was not accepted (the controller fell back)."""
        return int(np.sum(~self.accepted))

    def solver_moves(self) -> NDArray[np.float64]:
        """The applied moves of the accepted solves, NaN where the fallback supplied Δu(k)."""
        moves = self.applied_du.copy()
        moves[~self.accepted] = np.nan
        return moves


class TwoClocks:
    """A ``clock`` for ``closed_loop`` that also records this thread's CPU time.

    ``closed_loop`` calls it at the start and at the end of every controller step and takes the
    difference of the returned wall times. The CPU clock (a system call, about 0.7 µs here) is
    read outside that wall interval: before the wall clock at a start, after it at an end.
    """

    def __init__(self) -> None:
        self._cpu: list[float] = []
        self._starting = True

    def __call__(self) -> float:
        if self._starting:
            self._cpu.append(time.thread_time())
            wall = time.perf_counter()
        else:
            wall = time.perf_counter()
            self._cpu.append(time.thread_time())
        self._starting = not self._starting
        return wall

    def intervals_us(self) -> Vector:
        marks = np.array(self._cpu)
        intervals: Vector = (marks[1::2] - marks[0::2]) * 1e6
        return intervals


class TimedController:
    """A controller whose ``step`` is timed: observer (19) + QP + eq. (3), nothing else.

    The offline loop's own ``clock`` times the whole control sample (mission, failsafes, the
    log row too); the benchmark's figure is the controller step alone, as on the vehicle.
    """

    def __init__(self, inner: Controller, clock: TwoClocks) -> None:
        self.inner = inner
        self.clock = clock
        self.thrust_map = inner.thrust_map
        self.step_us: list[float] = []

    def start(self, y0: Vector, u0_n: Vector | None = None) -> ControllerState:
        return self.inner.start(y0, u0_n)

    def step(
        self, state: ControllerState, y: Vector, reference: Vector, speed_m_s: float = 0.0
    ) -> tuple[StepResult, ControllerState]:
        started = self.clock()
        result = self.inner.step(state, y, reference, speed_m_s)
        self.step_us.append((self.clock() - started) * 1e6)
        return result

    def resting(self, state: ControllerState, last: PlaneCommand) -> PlaneCommand | None:
        return self.inner.resting(state, last)

    def applied(
        self, state: ControllerState, u_n: Vector, y: Vector, plane: PlaneCommand | None = None
    ) -> ControllerState:
        return self.inner.applied(state, u_n, y, plane)

    def handover(self, state: ControllerState) -> ControllerState:
        return self.inner.handover(state)

    def heave_rate(self, state: ControllerState) -> float:
        return self.inner.heave_rate(state)

    def surge(self, state: ControllerState) -> float:
        return self.inner.surge(state)

    def predicted(self, state: ControllerState) -> tuple[float, float]:
        return self.inner.predicted(state)


def _rebuild(observer: Observer, run: Sequence[Sample]) -> list[Problem]:
    """The QP inputs of every sample the MPC flew, from the log and the observer (19)."""
    problems = []
    estimate: Vector | None = None
    u_prev = np.zeros(2)
    for s in run:
        y = np.array([s.depth_m, s.pitch_rad])
        du = np.array([s.du_front_n, s.du_rear_n])
        if estimate is None:
            estimate = observer.initial(y)
        if s.mission_seq >= 0:  # a sample the MPC flew (the first comes before arming)
            problems.append(Problem(estimate, np.array([s.depth_ref_m, s.pitch_ref_rad]), u_prev))
        estimate = observer.update(estimate, y, du)
        u_prev = np.array([s.u_front_n, s.u_rear_n])
    return problems


def record_closed_loop(
    config: VehicleConfig, tuning: Tuning, steps: int, solver: SolverSettings | None = None
) -> RecordedRun:
    """Fly the repeated tank test for ``steps`` samples, timing each controller step."""
    h = config.controller.sample_time_s
    mission = repeated_tank_test(steps, h)
    for _ in closed_loop(config, mission, tuning, solver=solver, max_duration_s=WARM_UP_S):
        pass
    gc.collect()
    clock = TwoClocks()
    timed = TimedController(Controller(config, tuning, solver=solver), clock)
    flown_s = (steps + 1) * h  # the first sample comes before the operator arms
    run = tuple(closed_loop(config, mission, tuning, max_duration_s=flown_s, controller=timed))
    # The paper's QPs are rebuilt here from its observer; a drag-aware tuning's are recorded by
    # the caller (autopilot_tools/bench/controller.py), whose rollout needs its own state.
    problems = _rebuild(timed.inner.observer, run) if tuning.formulation == "paper" else []
    samples = tuple(s for s in run if s.mission_seq >= 0)
    return RecordedRun(
        samples=samples,
        problems=tuple(problems),
        step_us=np.array(timed.step_us),
        step_cpu_us=clock.intervals_us(),
        own_us=np.array([s.solve_us for s in samples]),
        applied_du=np.array([[s.du_front_n, s.du_rear_n] for s in samples]),
        accepted=np.array([s.solver_status == "solved" for s in samples]),
    )


@dataclass(frozen=True)
class Exact:
    """The exact optimum of every recorded QP."""

    first_moves: NDArray[np.float64]
    """Exact Δu(k), clipped as the controller clips its own (a no-op up to 1e-9 N)."""
    active_rows: NDArray[np.int64]
    """How many of the 4·Nc constraint rows are active at the exact optimum."""
    first_on_bound: NDArray[np.bool_]
    """Whether the exact first move sits on a rate or amplitude bound."""


def exact_solutions(mpc: QpProblem, problems: Sequence[Problem]) -> Exact:
    """DAQP, cold, on every problem: the reference for the first-move error."""
    daqp = import_module("daqp")  # a test and bench extra, not a runtime dependency

    firsts, active, on_bound = [], [], []
    n_var = mpc.n_variables
    for p in problems:
        q, lower, upper = (v.copy() for v in mpc.qp_vectors(p.x, p.r, p.u_prev))
        solution, _, exitflag, _ = daqp.solve(mpc.H, q, mpc.constraints, upper, lower)
        if exitflag != 1:
            raise SolverError(f"the exact reference failed with DAQP exit flag {exitflag}")
        rows = mpc.constraints @ solution
        at_bound = (rows <= lower + ACTIVE_TOL_N) | (rows >= upper - ACTIVE_TOL_N)
        firsts.append(mpc.clip_move(solution[: mpc.n_inputs], p.u_prev))
        active.append(int(np.sum(at_bound)))
        first_rows = np.r_[0 : mpc.n_inputs, n_var : n_var + mpc.n_inputs]
        on_bound.append(bool(np.any(at_bound[first_rows])))
    return Exact(np.array(firsts), np.array(active), np.array(on_bound))


@dataclass(frozen=True)
class Outcome:
    """What one solver returned for one problem."""

    first_move: Vector | None
    """Δu(k) as the solver gives it, or None when it did not report success."""
    own_time_s: float
    """The solver's own reported time (NaN when it reports none)."""
    iterations: int
    wall_s: float | None = None
    """The solver's timed call when it times itself (a peer's ``solve`` only), else None."""


SolveFn = Callable[[Problem], Outcome]


@dataclass(frozen=True)
class Replay:
    """One solver over every recorded problem."""

    wall_us: Vector
    own_us: Vector
    iterations: Vector
    first_moves: NDArray[np.float64]
    """NaN rows where the solver failed."""
    failed: int


def timed(solve: SolveFn, problems: Sequence[Problem]) -> Iterator[tuple[float, Outcome]]:
    clock = time.perf_counter
    for p in problems:
        started = clock()
        outcome = solve(p)
        yield (clock() - started) * 1e6, outcome


def replay(
    make_solver: Callable[[], SolveFn], problems: Sequence[Problem], warm_up: int = 20
) -> Replay:
    """Time a fresh solver on every problem, in order.

    A first instance solves the first ``warm_up`` problems untimed (imports, code paths and
    caches), then a fresh one runs the timed pass from problem 0, so warm starts follow the run.
    """
    warm = make_solver()
    for p in problems[:warm_up]:
        warm(p)
    del warm
    solve = make_solver()
    gc.collect()
    wall, own, iters, firsts = [], [], [], []
    failed = 0
    for wall_us, outcome in timed(solve, problems):
        wall.append(wall_us if outcome.wall_s is None else outcome.wall_s * 1e6)
        own.append(outcome.own_time_s * 1e6)
        iters.append(outcome.iterations)
        if outcome.first_move is None:
            failed += 1
            firsts.append(np.full(2, np.nan))
        else:
            firsts.append(np.asarray(outcome.first_move, dtype=float).ravel()[:2])
    return Replay(np.array(wall), np.array(own), np.array(iters), np.array(firsts), failed)


def first_move_error(first_moves: NDArray[np.float64], exact: Exact) -> float:
    """The largest |Δu(k) − Δu*(k)| over the run, N; failed solves are left out."""
    error = np.abs(first_moves - exact.first_moves)
    return float(np.nanmax(error)) if np.isfinite(error).any() else float("nan")
