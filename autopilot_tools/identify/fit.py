"""Segmented output-error least squares on eqs. (1)–(2), with 95 % intervals.

The logs are cut into segments (default 20 s) where the vehicle is submerged; each segment is
re-simulated from its own initial state (z, w, θ, q), fitted along with the parameters, and the
residuals are the measured minus the re-simulated depth, pitch and pitch rate, each divided by
its sensor noise (estimated from the data). ``scipy.optimize.least_squares`` (trust-region
reflective, bounds keep masses and drags physical) minimises their sum of squares; the
Jacobian is by forward differences, every candidate of it simulated in one numpy batch.

Intervals: the covariance is (JᵀJ)⁻¹ at the optimum with each channel's residual variance
(widened by √((1+ρ)/(1−ρ)) when the residuals' lag-one correlation ρ is positive), the
parameters' block of it after the segments' initial states (so the interval allows for not
knowing them); 95 % is ±1.96 standard deviations. Residual RMS, the noise floor and the
lag-one autocorrelation are reported so that a model that does not fit shows (docs/
identification.md says why output error, and what the intervals do and do not cover).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.optimize import least_squares

from autopilot.config import VehicleConfig
from autopilot_tools.identify import FitOptions, IdentifyError
from autopilot_tools.identify.logs import Run
from autopilot_tools.identify.model import (
    PARAMETERS,
    STATE_SCALE,
    Segments,
    initial_parameters,
    outputs,
    physical,
    physical_jacobian,
    simulate,
)
from autopilot_tools.identify.results import ChannelFit, Estimate, FitResult
from autopilot_tools.identify.segments import initial_states, make_segments

Array = npt.NDArray[np.float64]

MAX_LAG1 = 0.95
"""Residuals correlated beyond this say the model does not fit; the widening stops growing."""


def correlation_widening(lag1: float) -> float:
    """√((1 + ρ)/(1 − ρ)): how much wider an interval must be when the residuals are AR(1) with
    lag-one correlation ρ > 0 (an effective sample size of n(1 − ρ)/(1 + ρ)). White residuals,
    as an exact model with white sensor noise gives, leave the intervals as they are."""
    rho = min(max(lag1, 0.0), MAX_LAG1) if math.isfinite(lag1) else 0.0
    return math.sqrt((1.0 + rho) / (1.0 - rho))


def noise_floor(values: Array) -> float:
    """The white-noise level of a smooth signal from its second differences (robust: MAD)."""
    finite = values[np.isfinite(values)]
    if len(finite) < 5:
        return math.nan
    second = np.diff(finite, 2)
    mad = float(np.median(np.abs(second - np.median(second))))
    return 1.482602218505602 * mad / math.sqrt(6.0)


CHANNELS = ("depth_m", "pitch_rad", "pitch_rate_rad_s")
FD_STEP = 1e-6
"""Forward-difference step, relative to each unknown's typical size."""
NOISE_FLOOR_MIN = (1e-4, 1e-5, 1e-5)
"""The smallest noise a channel is credited with (a quantised or noise-free log)."""


class _Problem:
    """The least-squares problem: unknowns = free parameters, then 4 per segment."""

    def __init__(
        self,
        segments: Segments,
        config: VehicleConfig,
        p_start: Array,
        free: Sequence[int],
        sigma: Array,
    ) -> None:
        self.segments = segments
        self.base = config.vehicle
        self.p_start = p_start
        self.free = np.array(free, dtype=int)
        self.sigma = sigma
        self.rows = segments.rows
        self.row_segment = np.nonzero(self.rows)[0]
        self.n_free = len(self.free)
        self.evaluations = 0

    def split(self, x: Array) -> tuple[Array, Array]:
        p = self.p_start.copy()
        p[self.free] = x[: self.n_free]
        return p, x[self.n_free :].reshape(self.segments.count, 4)

    def join(self, p: Array, x0: Array) -> Array:
        return np.concatenate([p[self.free], x0.ravel()])

    def residual_grid(self, p: Array, x0: Array) -> Array:
        """(P, S, L, 3) measured minus predicted, in units of each channel's noise."""
        self.evaluations += p.shape[0]
        predicted = outputs(simulate(self.segments, self.base, p, x0), p)
        return (self.segments.measured[None] - predicted) / self.sigma

    def residuals(self, x: Array) -> Array:
        p, x0 = self.split(x)
        grid = self.residual_grid(p[None], x0[None])[0]
        return np.asarray(grid[self.rows])

    def jacobian(self, x: Array) -> sparse.csr_matrix:
        p, x0 = self.split(x)
        scales = np.array([PARAMETERS[i].scale for i in self.free])
        steps_p = FD_STEP * np.maximum(np.abs(p[self.free]), scales)
        steps_x = FD_STEP * STATE_SCALE * 100.0
        batch = 1 + self.n_free + 4
        p_batch = np.repeat(p[None], batch, axis=0)
        x_batch = np.repeat(x0[None], batch, axis=0)
        for j, i in enumerate(self.free):
            p_batch[1 + j, i] += steps_p[j]
        for c in range(4):
            x_batch[1 + self.n_free + c, :, c] += steps_x[c]
        grid = self.residual_grid(p_batch, x_batch)
        flat = grid[:, self.rows]  # (batch, rows)
        base = flat[0]
        n_rows = len(base)
        # Parameters touch every row; a segment's initial state only that segment's rows.
        dense = (flat[1 : 1 + self.n_free] - base) / steps_p[:, None]
        local = (flat[1 + self.n_free :] - base) / steps_x[:, None]
        rows = np.concatenate([np.tile(np.arange(n_rows), self.n_free + 4)])
        columns = np.concatenate(
            [np.repeat(np.arange(self.n_free), n_rows)]
            + [self.n_free + 4 * self.row_segment + c for c in range(4)]
        )
        values = np.concatenate([dense.ravel(), local.ravel()])
        shape = (n_rows, self.n_free + 4 * self.segments.count)
        return sparse.csr_matrix((values, (rows, columns)), shape=shape)

    def bounds(self) -> tuple[Array, Array]:
        n_state = 4 * self.segments.count
        lower = [PARAMETERS[i].lower for i in self.free]
        upper = [PARAMETERS[i].upper for i in self.free]
        return (
            np.concatenate([lower, np.full(n_state, -np.inf)]),
            np.concatenate([upper, np.full(n_state, np.inf)]),
        )


def fit(runs: Sequence[Run], config: VehicleConfig, options: FitOptions | None = None) -> FitResult:
    """Fit the model to the runs, starting from the config's values."""
    options = options or FitOptions()
    started = time.perf_counter()
    segments, excluded = make_segments(runs, config, options)
    sigma = np.array(
        [
            max(floor, noise_floor(segments.measured[..., c][segments.rows[..., c]]))
            if np.any(segments.rows[..., c])
            else 1.0
            for c, floor in enumerate(NOISE_FLOOR_MIN)
        ]
    )
    # Only segments count: a ballasted run that left none (all near the surface) pins nothing.
    known_force = len(set(segments.ballast_n.tolist())) > 1
    fit_factor = known_force if options.fit_thrust_factor is None else options.fit_thrust_factor
    if fit_factor and not known_force:
        raise IdentifyError(
            "K_T cannot be fitted without a known force: forces from kinematics alone are known "
            "only up to one common scale; add a run with a known ballast change (--ballast)"
        )
    free = [
        i
        for i, p in enumerate(PARAMETERS)
        if (p.name != "thrust_factor" or fit_factor)
        and (p.name != "pitch_offset_rad" or options.fit_pitch_offset)
    ]
    problem = _Problem(segments, config, initial_parameters(config), free, sigma)
    x_start = problem.join(problem.p_start, initial_states(segments))
    lower, upper = problem.bounds()
    solution = least_squares(
        problem.residuals,
        x_start,
        jac=problem.jacobian,
        bounds=(lower, upper),
        x_scale="jac",
        tr_options={"atol": 1e-12, "btol": 1e-12},
        method="trf",
        tr_solver="lsmr",
        ftol=options.ftol,
        max_nfev=options.max_nfev,
    )
    p, x0 = problem.split(solution.x)
    states = simulate(segments, config.vehicle, p[None], x0[None])[0]
    grid = problem.residual_grid(p[None], x0[None])[0]
    channels = _channels(segments, grid, sigma)
    # Each channel weighed by the variance of its own residuals, widened when they are
    # correlated from sample to sample (fewer independent samples than rows), then the
    # parameters' block of the inverse: the intervals allow for the segments' initial states.
    rms = np.ones(len(CHANNELS))
    for channel in channels:
        c = CHANNELS.index(channel.name)
        if channel.residual_rms > 0:
            rms[c] = channel.residual_rms / sigma[c] * correlation_widening(channel.lag1)
    channel_of_row = np.nonzero(segments.rows)[2]
    jac = sparse.diags(1.0 / rms[channel_of_row]) @ problem.jacobian(solution.x)
    information = (jac.T @ jac).toarray()
    in_thrust_units = np.zeros((len(PARAMETERS), len(PARAMETERS)))
    in_thrust_units[np.ix_(free, free)] = np.linalg.pinv(information)[: len(free), : len(free)]
    g = physical_jacobian(p)
    covariance = g @ in_thrust_units @ g.T
    values = physical(p)
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    estimates = {}
    active = solution.active_mask[: len(free)]
    for i, spec in enumerate(PARAMETERS):
        if i in free:
            at_bound = bool(active[free.index(i)] != 0)
            estimates[spec.name] = Estimate(
                spec.name, spec.unit, float(values[i]), float(std[i]), True, at_bound
            )
        else:
            estimates[spec.name] = Estimate(spec.name, spec.unit, float(values[i]), math.nan, False)
    return FitResult(
        parameters=values,
        fit_parameters=p,
        estimates=estimates,
        covariance=covariance,
        free=tuple(PARAMETERS[i].name for i in free),
        channels=channels,
        segments=segments,
        x0=x0,
        states=states,
        runs=tuple(runs),
        sigma=sigma,
        seconds=time.perf_counter() - started,
        evaluations=problem.evaluations,
        message=f"{solution.message} ({solution.nfev} evaluations, {solution.njev} Jacobians)",
        excluded=excluded,
    )


def _channels(segments: Segments, grid: Array, sigma: Array) -> tuple[ChannelFit, ...]:
    out = []
    for c, name in enumerate(CHANNELS):
        rows = segments.rows[..., c]
        if not np.any(rows):
            continue
        residual = grid[..., c] * sigma[c]
        values = residual[rows]
        pairs = rows[:, 1:] & rows[:, :-1]
        a, b = residual[:, 1:][pairs], residual[:, :-1][pairs]
        lag1 = float(np.sum(a * b) / np.sum(values * values)) if len(a) else math.nan
        floor = noise_floor(segments.measured[..., c][rows])
        out.append(
            ChannelFit(name, int(rows.sum()), float(np.sqrt(np.mean(values**2))), floor, lag1)
        )
    return tuple(out)
