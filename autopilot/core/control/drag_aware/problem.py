"""(B3)–(B6′) the drag-aware MPC as a QP in the block levels: the prediction, the cost on the
blocks' changes, the limits on every block, and the overshoot guard."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from autopilot.config.control import Limits, Tuning
from autopilot.core.control.drag_aware.blocks import block_starts
from autopilot.core.control.drag_aware.model import N_D, N_U, N_X, Matrix, RigidBodyModel, Vector
from autopilot.core.control.drag_aware.rollout import DragRollout
from autopilot.core.control.mpc import MoveClip
from autopilot.errors import ModelError


def _stacked(model: RigidBodyModel, np_: int) -> tuple[Matrix, Matrix, Matrix]:
    """F_x, Φ_u, Φ_g of (B3): state j+1 (row block j) from x(k), u(k+i), g(k+i), i ≤ j."""
    powers = np.empty((np_ + 1, N_X, N_X))
    powers[0] = np.eye(N_X)
    for i in range(np_):
        powers[i + 1] = model.A @ powers[i]
    Fx = powers[1:].reshape(np_ * N_X, N_X)
    lag = np.subtract.outer(np.arange(np_), np.arange(np_))  # i − j
    causal = lag >= 0
    index = np.where(causal, lag, 0)

    def toeplitz(gain: Matrix) -> Matrix:
        blocks = (powers[:np_] @ gain)[index] * causal[:, :, None, None]  # (i, j, 4, 2)
        return np.asarray(blocks.transpose(0, 2, 1, 3).reshape(np_ * N_X, np_ * gain.shape[1]))

    return Fx, toeplitz(model.B), toeplitz(model.E)


GUARD_SPEED_M_S = 0.02
"""(B6'): the overshoot guard acts while the vehicle moves toward the set-point faster than this,
about twice the spread of the filter's heave speed in a hold, so it never acts on noise there."""
UNBOUNDED = 1e30
"""An open bound: what DAQP and OSQP both take for infinity (a warm-started daqp.Model returned
NaN for an infinite bound that a cold solve handled)."""
GUARD_WEIGHTS = (1e3, 1.0)
"""(B6'): the cost of the guard's slack s, ρ₁ s + ρ₂ s² (per metre, per m²). ρ₁ exceeds any
multiplier the constraint takes in this cost's scale, so s > 0 only when nothing can stop the
vehicle within the margin (an exact penalty); ρ₂ keeps the QP strictly convex in s, at the
scale of the levels' Hessian (eigenvalues 0.035–1.06): ρ₂ = 10⁵ made H's condition number
6·10⁶, and a cold DAQP solve then put the first move 3·10⁻⁵ N from the warm one."""


class BlockedProblem:
    """(B3)–(B6') as a QP in the block levels U (2·N_c values) and the guard's slack; a QpProblem.

    The sample's "estimate" input is x_in = [x̂ (4); d̂_F; d̂_M − ½ρV^(2/3)C_Dq|q̂|q̂; r_0 … r_n]
    (the drag remainder of each rollout window, (B4)); r(k) and u(k−1) as for the paper's QP.
    Variables z = [U; s]. Constraint rows: the 2·N_c levels (17) and s ≥ 0 (simple bounds),
    the 2·N_c changes (18), then the overshoot guard (B6') at the end of each rollout window,
    once for a descent and once for an ascent (the other set has no upper bound).
    """

    def __init__(self, model: RigidBodyModel, tuning: Tuning, limits: Limits) -> None:
        if len(tuning.output_weights) != 2:
            raise ModelError(f"need 2 output weights, got {len(tuning.output_weights)}")
        if tuning.drag_aware is None:
            raise ModelError("the drag-aware QP needs the tuning's drag_aware settings")
        self.model = model
        self.tuning = tuning
        self.limits = limits
        self.margin_m = tuning.drag_aware.overshoot_margin_m
        np_, nc = tuning.np, tuning.nc
        self.starts = block_starts(np_, nc)
        self.rollout = DragRollout(model, self.starts)
        nu = N_U * nc
        n_var = nu + 1
        Psi, Y_x, Y_d, Y_r = self._prediction_rows()
        self._prediction = (Y_x, Y_d, Y_r, Psi)
        checks = 2 * (self.rollout.ends - 1)  # the depth rows at each window's last sample
        n_c = len(checks)
        Qw = np.tile(np.asarray(tuning.output_weights, dtype=float), np_)
        PsiTQ = 2.0 * Psi.T * Qw
        diff = np.eye(nu) - np.eye(nu, k=-N_U)  # U_b − U_{b−1}; row block 0 is U_0
        self.H = np.zeros((n_var, n_var))
        self.H[:nu, :nu] = PsiTQ @ Psi + 2.0 * tuning.r_w * diff.T @ diff
        self.H[nu, nu] = 2.0 * GUARD_WEIGHTS[1]
        guard = np.hstack([Psi[checks], -np.ones((n_c, 1))])
        flipped = np.hstack([-Psi[checks], -np.ones((n_c, 1))])
        moves = np.hstack([diff, np.zeros((nu, 1))])
        self.constraints = np.vstack([np.eye(n_var), moves, guard, flipped])
        n_in = N_X + N_D + self.rollout.windows
        # M of _map, whole: what qp_vectors computes in parts (a test checks the one by the other).
        self.vector_map = M = self._map(Psi, Y_x, Y_d, Y_r, checks, n_in)
        rows = n_var + nu + 2 * n_c
        self._split(M, -model.surplus_n * Y_d[checks, 0], nu, n_c)
        self._q = self._products[:n_var]
        self._lower = self._vectors[n_var : n_var + rows]
        self._upper = self._vectors[n_var + rows :]
        self._lower_amp, self._upper_amp = self._lower[:nu], self._upper[:nu]
        self._down = self._upper[n_var + nu : n_var + nu + n_c]
        self._up = self._upper[n_var + nu + n_c :]
        steps = np.repeat(np.arange(1.0, nc + 1.0), N_U)
        self._u_min, du_min, self._u_max, du_max = (
            np.tile(np.asarray(bound, dtype=float), nc)
            for bound in (limits.u_min_n, limits.du_min_n, limits.u_max_n, limits.du_max_n)
        )
        self._reach_down, self._reach_up = steps * du_min, steps * du_max
        self._stacked_in = np.empty(M.shape[1])
        self._stacked_in[-1] = 1.0
        self._amplitude = tuple(zip(limits.u_min_n, limits.u_max_n, strict=True))
        self.clip_move = MoveClip(limits)
        self._n_var, self._nu, self._n_in, self._n_c = n_var, nu, n_in, n_c
        self._np, self._nc = np_, nc
        self._move_entries = np.array([(N_U * s, N_U * s + 1) for s in self.starts[:-1]]).ravel()
        """Where each block's change of (front, rear) sits in the flattened per-sample moves."""
        self._levels = np.empty(N_U + nu)  # [u(k−1); U]: the moves are its differences
        self._initial = tuple(
            v.copy() for v in self.qp_vectors(np.zeros(n_in), np.zeros(2), np.zeros(N_U))
        )

    def _split(self, M: Matrix, guard_offset: Vector, nu: int, n_c: int) -> None:
        """The sample's buffers and the parts of M that a sample needs.

        ``_vectors`` keeps M's row layout [q; l; u] for l and u; q itself is computed into
        ``_products`` with the guard's rows.

        Of M's rows only q's, the first change's and the guard's vary with the sample; the other
        bounds are constants. A sample multiplies q's rows and one set of the guard's, 27 + 24 of
        M's 229, and reads 14 of its 64 kB. The ascent's guard is g + m and the descent's m − g,
        g = z_free − r plus the surplus's response (``guard_offset``) at the checks.
        """
        n_var = nu + 1
        rows = n_var + nu + 2 * n_c
        self._vectors = np.empty(M.shape[0])
        guard_up = slice(n_var + rows + n_var + nu + n_c, n_var + 2 * rows)
        guard = M[guard_up].copy()
        guard[:, -1] = guard_offset
        self._sample_map = np.vstack([M[:n_var], guard])
        """[q; g] = this [x_in; r; u(k−1); 1]."""
        self._products = np.empty(n_var + n_c)
        self._guard = self._products[n_var:]
        bounds = M[n_var:, -1].copy()
        bounds[rows + n_var + nu :] = UNBOUNDED  # the guard rows of u, open until the guard acts
        self._bounds_base = bounds
        """l and u for u(k−1) = 0 with the guard open; :meth:`qp_vectors` adds the rest."""
        self._first_change = (n_var + nu + 1, n_var + rows + nu + 1)  # Δu(k)'s rows in l, in u

    def _map(
        self,
        Psi: Matrix,
        Y_x: Matrix,
        Y_d: Matrix,
        Y_r: Matrix,
        checks: NDArray[np.intp],
        n_in: int,
    ) -> Matrix:
        """One matrix for all the sample's vectors, M [x_in; r; u(k−1); 1] = [q; l; u], laid out
        as the constraint rows: levels, slack, changes, guard down, guard up.

        q = [2ΨᵀQ(Y_free − R_s) − 2 r_w Dᵀ [u(k−1); 0 …]; ρ₁], Y_free with the surplus as a
        constant; l = [u_min; 0; Δu_min + (u(k−1) on the first change); −∞], u = [u_max; ∞;
        Δu_max + …; r + m − z_free; z_free − r + m] at the guard's checks (B6'). The guard rows
        of the direction not flown are opened (∞) in :meth:`qp_vectors`.
        """
        tuning, limits, model = self.tuning, self.limits, self.model
        np_, nc = tuning.np, tuning.nc
        nu, n_c = N_U * nc, len(checks)
        n_var, rows = nu + 1, nu + 1 + nu + 2 * len(checks)
        Qw = np.tile(np.asarray(tuning.output_weights, dtype=float), np_)
        PsiTQ = 2.0 * Psi.T * Qw
        diff = np.eye(nu) - np.eye(nu, k=-N_U)
        first = np.zeros((nu, N_U))
        first[:N_U] = np.eye(N_U)
        M = np.zeros((n_var + 2 * rows, n_in + 2 + N_U + 1))
        r_col, u_cols = n_in, slice(n_in + 2, n_in + 2 + N_U)
        x_cols, d_cols, w_cols = slice(0, N_X), slice(N_X, N_X + N_D), slice(N_X + N_D, n_in)
        surplus = -model.surplus_n * Y_d[:, 0]  # the constant buoyancy's response
        M[:nu, x_cols] = PsiTQ @ Y_x
        M[:nu, d_cols] = PsiTQ @ Y_d
        M[:nu, w_cols] = PsiTQ @ Y_r
        M[:nu, n_in : n_in + 2] = -PsiTQ @ np.tile(np.eye(2), (np_, 1))
        M[:nu, u_cols] = -2.0 * tuning.r_w * diff.T @ first
        M[:nu, -1] = PsiTQ @ surplus
        M[nu, -1] = GUARD_WEIGHTS[0]

        def tiled(bound: tuple[float, float]) -> Vector:
            return np.tile(np.asarray(bound, dtype=float), nc)

        low, high = n_var, n_var + rows  # where l and u start
        margin = self.margin_m
        for start, level, slack, change, guard in (
            (low, tiled(limits.u_min_n), 0.0, tiled(limits.du_min_n), None),
            (high, tiled(limits.u_max_n), UNBOUNDED, tiled(limits.du_max_n), 1.0),
        ):
            M[start : start + nu, -1] = level
            M[start + nu, -1] = slack
            M[start + n_var : start + n_var + nu, -1] = change
            M[start + n_var : start + n_var + nu, u_cols] = first
            checked = slice(start + n_var + nu, start + rows)
            if guard is None:
                M[checked, -1] = -UNBOUNDED
                continue
            down = slice(start + n_var + nu, start + n_var + nu + n_c)
            up = slice(start + n_var + nu + n_c, start + rows)
            for rows_of, sign in ((down, -1.0), (up, 1.0)):
                M[rows_of, x_cols] = sign * Y_x[checks]
                M[rows_of, d_cols] = sign * Y_d[checks]
                M[rows_of, w_cols] = sign * Y_r[checks]
                M[rows_of, r_col] = -sign
                M[rows_of, -1] = sign * surplus[checks] + margin
        return M

    def _prediction_rows(self) -> tuple[Matrix, Matrix, Matrix, Matrix]:
        """(B3): Ψ and the free response's maps from x̂, d̂ and the windows' drag remainders.

        Row 2j, 2j+1 are z and θ of sample k+j+1. Ψ = C Φ_u T with T the blocks' hold of U.
        """
        np_, nc, starts = self.tuning.np, self.tuning.nc, self.starts
        Fx, Phi_u, Phi_g = _stacked(self.model, np_)
        Cy = np.zeros((2 * np_, N_X * np_))
        Cy[0::2, 0::N_X] = np.eye(np_)
        Cy[1::2, 2::N_X] = np.eye(np_)
        T = np.zeros((N_U * np_, N_U * nc))
        for b in range(nc):
            for j in range(starts[b], starts[b + 1]):
                T[N_U * j : N_U * j + N_U, N_U * b : N_U * b + N_U] = np.eye(N_U)
        # The heave remainder is held over each rollout window: its samples' columns summed.
        per_sample = Cy @ Phi_g[:, 0::2]
        Y_r = np.zeros((2 * np_, self.rollout.windows))
        np.add.at(Y_r.T, self.rollout.window_of_sample, per_sample.T)
        Y_d = Cy @ Phi_g @ np.tile(np.eye(N_D), (np_, 1))  # d held over the horizon
        return Cy @ Phi_u @ T, Cy @ Fx, Y_d, Y_r

    @property
    def n_variables(self) -> int:
        return self._n_var

    @property
    def n_inputs(self) -> int:
        return N_U

    @property
    def n_in(self) -> int:
        """Length of the x_in vector of :meth:`qp_vectors`."""
        return self._n_in

    def qp_vectors(self, x: Vector, r: Vector, u_prev: Vector) -> tuple[Vector, Vector, Vector]:
        """q, l and u for x_in = ``x`` (see the class), r(k) and u(k−1); the problem's buffers."""
        stacked, n_in = self._stacked_in, self._n_in
        stacked[:n_in] = x
        stacked[n_in] = r[0]
        stacked[n_in + 1] = r[1]
        stacked[n_in + 2] = u_prev[0]
        stacked[n_in + 3] = u_prev[1]
        vectors, (low, high) = self._vectors, self._first_change
        np.dot(self._sample_map, stacked, out=self._products)
        vectors[self._n_var :] = self._bounds_base
        front, rear = u_prev.tolist()
        # The first change is U_0 − u(k−1): its bounds move with u(k−1).
        vectors[low] += front
        vectors[low + 1] += rear
        vectors[high] += front
        vectors[high + 1] += rear
        for value, (u_lo, u_hi) in zip((front, rear), self._amplitude, strict=True):
            if not u_lo <= value <= u_hi:
                self._widen(u_prev)
                break
        # (B6'): moving toward r(k), the plan may carry z no more than the margin past it.
        speed, to_go = float(x[1]), float(r[0]) - float(x[0])
        if speed > GUARD_SPEED_M_S and to_go > 0.0:
            np.subtract(self.margin_m, self._guard, out=self._down)
        elif speed < -GUARD_SPEED_M_S and to_go < 0.0:
            np.add(self._guard, self.margin_m, out=self._up)
        return self._q, self._lower, self._upper

    def _widen(self, u_prev: Vector) -> None:
        """Level bounds when u(k−1) is outside (17): what b+1 changes at the rate limit reach."""
        tiled = np.tile(u_prev, self._nc)
        np.minimum(self._u_min, tiled + self._reach_up, out=self._lower_amp)
        np.maximum(self._u_max, tiled + self._reach_down, out=self._upper_amp)

    def initial_vectors(self) -> tuple[Vector, Vector, Vector]:
        q, lower, upper = self._initial
        return q.copy(), lower.copy(), upper.copy()

    def planned_moves(self, solution: Vector, u_prev: Vector) -> NDArray[np.float64]:
        """Per-sample moves over the horizon, shape (Np, 2): each block's change at its start."""
        levels = self._levels
        levels[:N_U] = u_prev
        levels[N_U:] = solution[: self._nu]
        moves = np.zeros((self._np, N_U))
        moves.ravel()[self._move_entries] = levels[N_U:] - levels[:-N_U]
        return moves

    def predicted_outputs(self, x: Vector, solution: Vector) -> NDArray[np.float64]:
        """(B3): the predicted (z, θ) of samples k+1 … k+Np, shape (Np, 2), for the levels U."""
        Y_x, Y_d, Y_r, Psi = self._prediction
        d = x[N_X : N_X + N_D] - np.array([self.model.surplus_n, 0.0])
        y = Y_x @ x[:N_X] + Y_d @ d + Y_r @ x[N_X + N_D :] + Psi @ solution[: self._nu]
        return np.asarray(y.reshape(self._np, 2))
