"""The envelope's QP: (12)–(18) on the model at this sample's speed, three inputs.

The decision variable is ΔU, N_c moves of [ΔT_f, ΔT_r, Δδ] (move-major, as section 3). With
Φ, F the prediction matrices (13) of the scheduled model, Q the output weights over N_p and
R̄ = diag(r_w, r_w, r_w·w_δ) over N_c, the cost is (14) plus the sternplanes' angle itself:

    J = ‖R_s − F x − Φ ΔU‖²_Q + ΔUᵀ R̄ ΔU + w_c Σ_j δ(k+j)²,   δ(k+j) = δ(k−1) + L_δ,j ΔU

so H = 2(ΦᵀQΦ + R̄ + w_c L_δᵀL_δ) and q = 2ΦᵀQ(F x − R_s) + 2 w_c L_δᵀ1 δ(k−1). Limits (17)
and (18) on every move of every input, the sternplanes' range and rate among them; an input
outside its range at k − 1 (thrusters starting from rest) gets the range widened to what the
rate reaches, as section 3's QP. The model changes with the speed, so H is built each sample
and DAQP (exact, dense) solves it cold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import daqp
import numpy as np
from numpy.typing import NDArray

from autopilot.config.control import EnvelopeSettings, Limits, Tuning
from autopilot.config.vertical_plane import SternplaneParams
from autopilot.core.control.envelope.model import FIN, N_INPUTS
from autopilot.core.control.model import StateSpace
from autopilot.core.control.mpc import Plan
from autopilot.core.control.qp import SOLVED

Vector = NDArray[np.float64]
DAQP_OPTIMAL = (1, 2)
"""DAQP's exit flags of an optimal solution (2: optimal with soft constraints)."""


def prediction(model: StateSpace, np_: int, nc: int) -> tuple[Vector, Vector]:
    """F and Φ of (13), as :func:`~autopilot.core.control.mpc.prediction_matrices` gives them,
    assembled from the Markov parameters in N_c block copies (the model changes every sample)."""
    A, B, C = model.A, model.B, model.C
    q, m = model.n_outputs, model.n_inputs
    F = np.empty((np_, q, model.n_states))
    markov = np.empty((np_, q, m))
    power = C
    for i in range(np_):
        markov[i] = power @ B
        power = power @ A
        F[i] = power
    blocks = np.zeros((np_, nc, q, m))
    for j in range(nc):
        blocks[j:, j] = markov[: np_ - j]
    return F.reshape(np_ * q, -1), blocks.transpose(0, 2, 1, 3).reshape(np_ * q, nc * m)


@dataclass(frozen=True)
class Bounds:
    """Amplitude (17) and rate (18) limits of each input (T_f, T_r, δ) for one sample."""

    u_min: Vector
    u_max: Vector
    du_min: Vector
    du_max: Vector


class EnvelopeProblem:
    """The QP of the module docstring for one tuning (N_p, N_c, r_w, output weights), the
    sternplanes' weights of ``settings`` and the limits."""

    def __init__(
        self,
        tuning: Tuning,
        settings: EnvelopeSettings,
        limits: Limits,
        fins: SternplaneParams,
        dt_s: float,
        max_iter: int,
    ) -> None:
        m, nc, np_ = N_INPUTS, tuning.nc, tuning.np
        self.u_min = np.array([*limits.u_min_n, fins.min_deg])
        self.u_max = np.array([*limits.u_max_n, fins.max_deg])
        fin_rate = fins.rate_deg_per_s * dt_s
        self.du_min = np.array([*limits.du_min_n, -fin_rate])
        self.du_max = np.array([*limits.du_max_n, fin_rate])
        self.bounds = Bounds(self.u_min, self.u_max, self.du_min, self.du_max)
        """The config's limits: what every sample plans within unless told otherwise."""
        self._q = np.tile(np.asarray(tuning.output_weights, dtype=float), np_)
        weights = np.array([tuning.r_w, tuning.r_w, tuning.r_w * settings.fin_move_weight])
        self._move_weight = np.diag(np.tile(weights, nc))
        self._cumulative = np.kron(np.tril(np.ones((nc, nc))), np.eye(m))
        fin_rows = self._cumulative[FIN::m]
        self._fin_centre = 2.0 * settings.fin_centre_weight * fin_rows.T @ fin_rows
        self._fin_pull = 2.0 * settings.fin_centre_weight * fin_rows.sum(axis=0)
        self._steps = np.repeat(np.arange(1.0, nc + 1.0), m)
        self._sense = np.zeros(2 * m * nc, dtype=np.intc)
        self._max_iter = max_iter
        self._m, self._nc, self._np = m, nc, np_

    def solve(
        self,
        model: StateSpace,
        x: Vector,
        r: Vector,
        u_prev: Vector,
        bounds: Bounds | None = None,
    ) -> Plan:
        """Plan from the estimate x̂(k), the set-point r(k) and u(k−1) on this sample's model,
        within ``bounds`` (default: the config's limits)."""
        b = bounds if bounds is not None else self.bounds
        m, nc, np_ = self._m, self._nc, self._np
        F, Phi = prediction(model, np_, nc)
        phi_q = Phi.T * self._q
        H = 2.0 * (phi_q @ Phi + self._move_weight) + self._fin_centre
        free = F @ x - np.tile(r, np_)
        f = 2.0 * phi_q @ free + self._fin_pull * u_prev[FIN]
        prev = np.tile(u_prev, nc)
        lo = np.minimum(np.tile(b.u_min, nc), prev + self._steps * np.tile(b.du_max, nc))
        hi = np.maximum(np.tile(b.u_max, nc), prev + self._steps * np.tile(b.du_min, nc))
        upper = np.concatenate([np.tile(b.du_max, nc), hi - prev])
        lower = np.concatenate([np.tile(b.du_min, nc), lo - prev])
        solution, _, exitflag, info = daqp.solve(
            H, f, self._cumulative, upper, lower, self._sense, iter_limit=self._max_iter
        )
        iterations, solve_time = int(info["iterations"]), float(info["solve_time"])
        if exitflag not in DAQP_OPTIMAL:
            return Plan(False, f"daqp_exit_{exitflag}", None, None, iterations, solve_time)
        solution = np.asarray(solution, dtype=float)
        if not math.isfinite(float(solution @ solution)):
            return Plan(False, "non_finite_solution", None, None, iterations, solve_time)
        moves = solution.reshape(nc, m)
        first = self.clip(moves[0], u_prev, b)
        return Plan(True, SOLVED, first, moves, iterations, solve_time)

    def clip(self, du: Vector, u_prev: Vector, bounds: Bounds | None = None) -> Vector:
        """The move nearest ``du`` within (17)–(18), or toward (17) at the full rate."""
        b = bounds if bounds is not None else self.bounds
        move = np.clip(du, b.du_min, b.du_max)
        low = np.minimum(b.u_min, u_prev + b.du_max)
        high = np.maximum(b.u_max, u_prev + b.du_min)
        return np.asarray(np.clip(u_prev + move, low, high) - u_prev)
