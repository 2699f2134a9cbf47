"""(B4) the rollout of the heave velocity under the last plan's thrust: the drag remainder the
prediction (B3) carries along each window."""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from autopilot.core.control.drag_aware import kernels
from autopilot.core.control.drag_aware.blocks import rollout_windows
from autopilot.core.control.drag_aware.model import N_U, RigidBodyModel, Vector


class DragRollout:
    """(B4) on the windows of :func:`rollout_windows`: the drag remainder of each window.

    The velocity steps by linearly implicit (Rosenbrock) Euler over a window of length Δt with
    the window's mean thrust, w' = w + Δt (a − κ|w|w) / (1 + 2κΔt|w|), κ = ½ρV^(2/3)C_Dw / m_z,
    stable for any Δt; the remainder of (B2) is taken at the window's mean velocity.
    """

    def __init__(self, model: RigidBodyModel, starts: tuple[int, ...]) -> None:
        self.model = model
        edges = np.array(rollout_windows(starts))
        self.windows = len(edges) - 1
        self.ends = edges[1:]
        """Each window's end: the number of samples up to and including its last."""
        counts = np.diff(edges)
        self.window_of_sample = np.repeat(np.arange(self.windows), counts)
        np_ = int(edges[-1])
        # A window's mean thrust from per-sample moves m_j (the thrust of sample s is u(k−1)
        # plus the moves up to s): mean_i = total + Σ_j m_j · #{s ∈ window i : s ≥ j} / c_i.
        samples = np.arange(np_)
        after = samples[None, :] >= samples[:, None]  # [j, s]: sample s follows move j
        of_moves = np.array(
            [
                after[:, begin:end].sum(axis=1) / (end - begin)
                for begin, end in itertools.pairwise(edges.tolist())
            ]
        )
        # Both thrusters' moves at once: means = M @ moves.ravel() for moves of shape (n, 2).
        self._mean_of_moves = np.repeat(of_moves, N_U, axis=1)
        # The remaining moves of the last plan cover Np − 1 samples: that prefix of the map, stored
        # contiguous, is the one of nearly every sample.
        self._remaining_count = N_U * (np_ - 1)
        self._of_remaining = np.ascontiguousarray(self._mean_of_moves[:, : self._remaining_count])
        self._steps = np.ascontiguousarray(counts * model.dt_s, dtype=float)  # Δt per window

    def window_means(self, u_n: Vector, moves: NDArray[np.float64] | None) -> Vector:
        """Each window's mean total thrust: u(k−1) plus the planned moves, then held."""
        total = float(u_n[0] + u_n[1])
        if moves is None or not len(moves):
            return np.full(self.windows, total)
        count = N_U * len(moves)
        if count == self._remaining_count:
            means: Vector = np.dot(self._of_remaining, moves.ravel())
        else:
            count = min(count, self._mean_of_moves.shape[1])
            means = np.dot(self._mean_of_moves[:, :count], moves.ravel()[:count])
        means += total
        return means

    def __call__(
        self,
        w0_m_s: float,
        means_n: Vector,
        force_n: float,
        drag_error: float = 0.0,
        mass_error: float = 0.0,
        out: Vector | None = None,
    ) -> Vector:
        """The remainder per window under each window's mean total thrust ``means_n``, N.

        ``force_n`` is the rest of the heave force, −(B − W) + d̂_F; the vehicle's drag
        coefficient and mass are the config's times (1 + ``drag_error``), (1 + ``mass_error``).
        The remainder is what the QP's model, with the config's mass and the drag slope alone,
        needs added to fly the rolled-out velocities:

            r = c_s w − c(1 + δ_c)|w|w / (1 + μ) − μ/(1 + μ) · (F − (B − W) + d̂_F).

        The recursion, sequential and so the one part of a sample that numpy cannot vectorise, runs
        in :mod:`~autopilot.core.control.drag_aware.kernels` (compiled where the install built it);
        it is written into ``out`` when given (the controller passes the QP input's slice), else
        into a new array.
        """
        m = self.model
        remainder = np.empty(self.windows) if out is None else out
        kernels.rollout(
            w0_m_s,
            force_n,
            drag_error,
            mass_error,
            m.mass_kg,
            m.heave_drag,
            m.drag_slope,
            means_n,
            self._steps,
            remainder,
        )
        return remainder
