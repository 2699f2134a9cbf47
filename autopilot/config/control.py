"""The controller's configuration: the thrust limits (17)-(18), the MPC tunings (Table 2, and the
drag-aware formulation's settings), the QP solver and which tuning flies."""

from __future__ import annotations

from dataclasses import dataclass, field

from autopilot.config.fields import (
    Pair,
    param,
    plausible,
)
from autopilot.config.vehicle import THRUSTERS
from autopilot.typedyaml.building import Invalid

MAX_HORIZON = 300
"""Largest N_p a ground station or the config may set: the QP stays far inside the sample."""
MAX_CONTROL_HORIZON = 30
MAX_WEIGHT = 1e4
MAX_OBSERVER_WEIGHT = 1e6
MAX_ITERATIONS = 100_000


@dataclass(frozen=True)
class Limits:
    """Amplitude (17) and rate (18) constraints on the thrust of each thruster, (front, rear).

    Each must also be within what the thrusters give at ``max_rpm`` (checked by
    :meth:`autopilot.config.VehicleConfig.check_settings`, which knows the thrusters).
    """

    u_min_n: Pair = field(metadata=param(("LIM_UMIN_F", "LIM_UMIN_R"), "u_min (17), N"))
    u_max_n: Pair = field(metadata=param(("LIM_UMAX_F", "LIM_UMAX_R"), "u_max (17), N"))
    du_min_n: Pair = field(
        metadata=param(("LIM_DUMIN_F", "LIM_DUMIN_R"), "Δu_min (18), N/sample", lt=0.0)
    )
    du_max_n: Pair = field(
        metadata=param(("LIM_DUMAX_F", "LIM_DUMAX_R"), "Δu_max (18), N/sample", gt=0.0)
    )

    def validate(self) -> None:
        for i, name in enumerate(THRUSTERS):
            if self.u_min_n[i] > self.u_max_n[i]:
                raise Invalid(
                    f"u_min_n.{i}",
                    f"{name} u_min {self.u_min_n[i]:g} N exceeds u_max {self.u_max_n[i]:g} N",
                )


FORMULATIONS = ("paper", "drag_aware", "envelope")
"""The MPC formulations a tuning can select: section 3 as printed (the default), the drag-aware
one beyond the paper (``autopilot/core/control/drag_aware/``), or the envelope MPC from hover
to flight (``autopilot/core/control/envelope/``; it needs ``controller.envelope`` and
``vertical_plane``), docs/model.md."""


@dataclass(frozen=True)
class DragAwareSettings:
    """The drag-aware formulation's own settings, beyond Table 2 (docs/model.md, (B1)–(B9)).

    Each is also a parameter (MPC_DA_*), used while MPC_FORM = 1."""

    depth_noise_m: float = field(
        metadata=param("MPC_DA_ZN", "drag-aware: depth noise, m", gt=0.0, le=1.0)
    )
    """R of the Kalman filter: standard deviation of the depth measurement."""
    pitch_noise_rad: float = field(
        metadata=param("MPC_DA_TN", "drag-aware: pitch noise, rad", gt=0.0, le=0.5)
    )
    """R of the Kalman filter: standard deviation of the pitch measurement."""
    force_noise_n: float = field(
        metadata=param("MPC_DA_FN", "drag-aware: d_F walk, N/sample", gt=0.0, le=100.0)
    )
    """Random walk of the heave force disturbance d_F per sample, at hover."""
    moment_noise_n_m: float = field(
        metadata=param("MPC_DA_MN", "drag-aware: d_M walk, N·m/sample", gt=0.0, le=100.0)
    )
    """Random walk of the pitch moment disturbance d_M per sample."""
    mass_uncertainty: float = field(
        metadata=param("MPC_DA_MASS", "drag-aware: mass uncertainty, fraction", ge=0.0, le=0.5)
    )
    """Spread of the mass error μ the filter learns, a fraction of m_z (0: it learns none)."""
    drag_uncertainty: float = field(
        metadata=param("MPC_DA_DRAG", "drag-aware: drag uncertainty, fraction", ge=0.0, le=0.5)
    )
    """Spread of the drag error δ_c the filter learns, a fraction of C_Dw (0: none)."""
    overshoot_margin_m: float = field(
        metadata=param("MPC_DA_OVER", "drag-aware: the plan's overshoot margin, m", ge=0.0, le=10.0)
    )
    """While moving toward the set-point, the plan may carry the vehicle this far past it."""
    drag_slope_speed_m_s: float = field(
        metadata=param("MPC_DA_SLOPE", "drag-aware: drag slope at this speed, m/s", ge=0.0, le=2.0)
    )
    """Heave speed at which the slope of the quadratic drag enters the QP's linear model."""
    iterations: int = field(
        metadata=param("MPC_DA_ITER", "drag-aware: rollout and solve passes", ge=1, le=5)
    )
    """Drag rollouts and QP solves per sample (the second starts from the first's plan)."""


@dataclass(frozen=True)
class Tuning:
    """One MPC parameter set of Table 2, or of the drag-aware formulation."""

    np: int = field(
        metadata=param("MPC_NP", "prediction horizon Np, samples", ge=1, le=MAX_HORIZON)
    )
    """Prediction horizon N_p, samples."""
    nc: int = field(
        metadata=param("MPC_NC", "control horizon Nc, samples (≤ Np)", ge=1, le=MAX_CONTROL_HORIZON)
    )
    """Control horizon N_c, samples (N_c ≤ N_p)."""
    r_w: float = field(metadata=param("MPC_RW", "move weight r_w of (14)", gt=0.0, le=MAX_WEIGHT))
    """Move weight: R̄ = r_w·I in the cost (14)."""
    r_o: float = field(
        metadata=param("MPC_RO", "observer weight r_o of (19)", gt=0.0, le=MAX_OBSERVER_WEIGHT)
    )
    """Observer measurement weight: R_ob = r_o·I (section 3)."""
    output_weights: Pair = field(
        metadata=param(("MPC_WDEPTH", "MPC_WPITCH"), "output weight in (14)", gt=0.0, le=MAX_WEIGHT)
    )
    """Weights on the (depth, pitch) tracking errors in (14); Table 2's last column, 1."""
    formulation: str = field(
        default="paper",
        metadata=param("MPC_FORM", "formulation: " + ", ".join(FORMULATIONS), choices=FORMULATIONS),
    )
    """``paper`` (section 3; r_o is its observer's weight), ``drag_aware`` (N_c is then the
    number of move blocks spanning N_p, and ``drag_aware`` holds its observer's settings) or
    ``envelope`` (N_p, N_c, r_w, r_o and the output weights are the envelope MPC's; its other
    settings are ``controller.envelope``)."""
    dob_force_noise_n: float = field(
        default=0.0,
        metadata=param(
            "MPC_DOB_FN", "paper: disturbance option's d walk, N/sample (0 off)", ge=0.0, le=100.0
        ),
    )
    """The paper's formulation's disturbance option (``autopilot/core/control/disturbance.py``): the
    random walk of the heave force d per sample its Kalman filter assumes; 0 turns it off (as
    shipped, and as the paper flies). The drag-aware formulation estimates d itself."""
    dob_depth_noise_m: float = field(
        default=0.01,
        metadata=param("MPC_DOB_ZN", "paper: disturbance option's depth noise, m", gt=0.0, le=1.0),
    )
    """The depth noise the disturbance option's filter assumes, m."""
    drag_aware: DragAwareSettings | None = None
    """Required with ``formulation: drag_aware``; the paper's formulation ignores it, so that
    MPC_FORM can switch a tuning that has it back and forth (its parameters are the group
    ``drag_aware`` of :mod:`autopilot.core.vehicle.params`)."""

    def validate(self) -> None:
        if self.nc > self.np:
            raise Invalid(
                "nc", f"control horizon Nc={self.nc} exceeds prediction horizon Np={self.np}"
            )
        if self.formulation == "drag_aware" and self.drag_aware is None:
            raise Invalid("formulation", "formulation drag_aware needs its drag_aware settings")


@dataclass(frozen=True)
class EnvelopeSettings:
    """The envelope MPC, from hover to flight with the sternplanes and a speed loop on the
    propeller (docs/model.md, "From hover to flight"; ``autopilot/core/control/envelope/``):
    what it needs beyond a tuning. Its N_p, N_c, r_w, r_o and output weights are those of the
    tuning of ``formulation: envelope`` it flies (:meth:`ControllerParams.envelope_tuning`)."""

    fin_move_weight: float = field(metadata=plausible(0.0, 1e4, low_open=True))
    """The sternplanes' move weight per degree, as a multiple of r_w."""
    fin_centre_weight: float = field(metadata=plausible(0.0, 1e4))
    """Weight on the sternplanes' angle itself, per degree², over the control horizon: at rest,
    where they do nothing, it brings them back to centre."""
    trim_kept_thrust_n: float = field(metadata=plausible(0.0, 100.0))
    """The pitch trim at speed leaves the two tunnel thrusters this much thrust between them
    (above their floor, so that both outputs keep an input each) and lets the hull's lift carry
    the rest of the buoyancy."""
    trim_weight: float = field(metadata=plausible(0.0, 1e9))
    """ρ of the trim: how dear a radian of trim is against a newton of thrust, squared; it keeps
    the trim small where the hull's lift is small (at low speed)."""
    climb_pitch_deg: float = field(metadata=plausible(0.0, 15.0))
    """The nose-up pitch the set-point gets, at most, while the vehicle is deeper than its
    depth set-point at speed (:meth:`~autopilot.core.control.envelope.controller.
    EnvelopeController.climb_rad`): the thrusters cannot push up, and at speed the hull's lift
    damps a rise made level, so the vehicle climbs by its pitch."""
    climb_error_m: float = field(metadata=plausible(0.0, 10.0, low_open=True))
    """The depth error at which the climb pitch reaches tanh(1), 76 %, of its most."""
    climb_speed_m_s: float = field(metadata=plausible(0.0, 5.0, low_open=True))
    """The speed at which the climb pitch reaches half its most (the share grows as u²: none at
    rest, where the vehicle rises on its buoyancy and the hull has no lift)."""
    speed_gain: float = field(metadata=plausible(0.0, 1e3))
    """The speed loop's proportional gain, propeller set-points per m/s of speed error."""
    speed_integral_gain: float = field(metadata=plausible(0.0, 1e3))
    """The speed loop's integral gain, set-points per m/s per second."""


QP_BACKENDS = ("osqp", "daqp")
"""The QP solvers the controller can use: OSQP (ADMM) or DAQP (exact dual active set)."""


@dataclass(frozen=True)
class SolverSettings:
    """QP solver settings; the defaults of OSQP (1e-3) are too loose for a 1e-3 N first move."""

    eps_abs: float = field(metadata={"gt": 0.0, "le": 1e-2})
    """OSQP's absolute tolerance (DAQP is exact and does not use it)."""
    eps_rel: float = field(metadata={"gt": 0.0, "le": 1e-2})
    """OSQP's relative tolerance (DAQP is exact and does not use it)."""
    max_iter: int = field(
        metadata=param(
            "MPC_MAXITER",
            "QP iteration cap per solve",
            advised=(
                200,
                MAX_ITERATIONS,
                "fewer iterations leave solves unfinished: the solver "
                "failsafe surfaces the vehicle",
            ),
            ge=10,
            le=MAX_ITERATIONS,
        )
    )
    """Iteration cap: ADMM iterations for OSQP, active-set iterations for DAQP."""
    time_limit_s: float = field(metadata={"gt": 0.0, "le": 1.0})
    """Wall-clock cap per solve; a solve that hits it is reported as failed, never applied."""
    backend: str = field(default="osqp", metadata={"choices": QP_BACKENDS})
    """Which QP solver: ``osqp`` (the default, a runtime dependency) or ``daqp``."""


@dataclass(frozen=True)
class ControllerParams:
    """Sampling, the active tuning and the observer of eq. (19)."""

    sample_time_s: float = field(metadata=plausible(1e-3, 10.0))
    """h, the zero-order-hold sampling period of (5) (paper: 0.1 s)."""
    tuning: str
    """Name of the tuning in ``tunings`` that is active at start."""
    tunings: dict[str, Tuning]
    q_ob: float = field(metadata=plausible(1e-6, 1e6))
    """Observer state weight: Q_ob = q_ob·I (the paper's Q_ob = I)."""
    solver: SolverSettings
    envelope: EnvelopeSettings | None = None
    """The envelope MPC's settings beyond its tuning; None: a hover-only vehicle has none."""

    def envelope_tuning(self) -> Tuning | None:
        """The tuning the envelope MPC flies by default: the active one if it is of formulation
        envelope, else the first of that formulation in ``tunings`` (None: there is none)."""
        active = self.tunings.get(self.tuning)
        if active is not None and active.formulation == "envelope":
            return active
        return next((t for t in self.tunings.values() if t.formulation == "envelope"), None)

    def validate(self) -> None:
        if self.tuning not in self.tunings:
            raise Invalid(
                "tuning", f"unknown tuning {self.tuning!r} (defined: {', '.join(self.tunings)})"
            )
