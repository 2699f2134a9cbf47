"""What is fitted, and the re-simulation of logged segments through the simulator's own dynamics.

Frame: z positive down, θ positive nose-up, thrust positive pushing the vehicle down.

The parameters are those of eqs. (1)–(3) as they act on the motion: m_z, B − W, the quadratic
heave drag ½ρV^(2/3)C_Dw, I_y, the restoring moment z_g·W, the quadratic pitch drag
½ρV^(2/3)C_Dq, a pitch-sensor offset, and (with a known force, see docs/identification.md) a
factor on eq. (3)'s thrust coefficient K_T. The lever arms x_Tvf, x_Tvr and the weight W are
taken from the config (they are measured on the bench, not in the water).

Thrust comes from the log: the ESCs' measured rpm (ESC_STATUS), interpolated across each sample as
the simulator holds it per substep, or the commanded rpm through the simulator's ESC model
(:meth:`sitl.vehicle.Delphin2.rotor_speeds`). Either way eq. (3) is the simulator's
(:class:`autopilot.core.control.thrusters.ThrustMap`) and the rigid body is
:func:`sitl.vehicle.rk4_step`, run on numpy arrays: one batch holds every segment for every
candidate parameter vector that a finite-difference Jacobian needs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from autopilot.config import VehicleConfig
from autopilot.config.vehicle import VehicleParams
from autopilot_tools.identify.logs import Run
from sitl.vehicle import BodyCoefficients, Command, Delphin2, rk4_step

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Parameter:
    name: str
    unit: str
    scale: float
    """A typical size, for step lengths and scaling."""
    lower: float
    upper: float
    description: str


PARAMETERS: tuple[Parameter, ...] = (
    Parameter("mass_heave_kg", "kg", 100.0, 1.0, np.inf, "m_z, heave mass with added mass"),
    Parameter("buoyancy_surplus_n", "N", 1.0, -np.inf, np.inf, "B − W"),
    Parameter("heave_drag_n_s2_m2", "N s²/m²", 100.0, 0.0, np.inf, "½ρV^(2/3) C_Dw"),
    Parameter("inertia_pitch_kg_m2", "kg m²", 50.0, 0.1, np.inf, "I_y with added inertia"),
    Parameter("restoring_n_m", "N m", 10.0, 1e-3, np.inf, "z_g W"),
    Parameter("pitch_drag_n_m_s2", "N m s²", 50.0, 0.0, np.inf, "½ρV^(2/3) C_Dq"),
    Parameter("pitch_offset_rad", "rad", 0.01, -0.5, 0.5, "measured minus true pitch"),
    Parameter("thrust_factor", "", 1.0, 0.1, 10.0, "K_T fitted / K_T of the config"),
)
INDEX = {p.name: i for i, p in enumerate(PARAMETERS)}
IN_THRUST_UNITS = (
    "mass_heave_kg",
    "buoyancy_surplus_n",
    "heave_drag_n_s2_m2",
    "inertia_pitch_kg_m2",
    "restoring_n_m",
    "pitch_drag_n_m_s2",
)
"""Fitted in units of the config's thrust; the true value is this times ``thrust_factor``.

Kinematics fix only ratios of forces: scaling every force (and so every mass, drag and moment)
and K_T together leaves the motion unchanged. So these are fitted as they act per unit of the
thrust that the config's K_T gives, and the factor only through a known force (a ballast
change ΔB enters as ΔB / factor). Without one the factor is held at 1: the values are then
exactly as good as the config's K_T."""


def physical(p: Array) -> Array:
    """The parameters as they are: those in thrust units times the thrust factor."""
    out = p.copy()
    for name in IN_THRUST_UNITS:
        out[INDEX[name]] *= p[INDEX["thrust_factor"]]
    return out


def physical_jacobian(p: Array) -> Array:
    """d physical(p) / d p."""
    g = np.eye(len(p))
    k = INDEX["thrust_factor"]
    for name in IN_THRUST_UNITS:
        i = INDEX[name]
        g[i, i] = p[k]
        g[i, k] = p[i]
    return g


STATE_SCALE = np.array([0.01, 0.01, 0.003, 0.003])
"""Typical sizes of a segment's initial (z m, w m/s, θ rad, q rad/s)."""


def initial_parameters(config: VehicleConfig) -> Array:
    """The config's values, where the fit starts."""
    v = config.vehicle
    c = BodyCoefficients.of(v)
    return np.array(
        [
            v.mass_heave_kg,
            v.buoyancy_surplus_n,
            c.heave_drag_n_s2_m2,
            v.inertia_pitch_kg_m2,
            c.restoring_n_m,
            c.pitch_drag_n_m_s2,
            0.0,
            1.0,
        ]
    )


def fitted_vehicle(base: VehicleParams, p: Array) -> VehicleParams:
    """The config's vehicle with the fitted values in it (the drags as C_Dw, C_Dq; z_g from z_g·W
    with the config's W); k_z and k_q stay the config's here (see :mod:`.fit`)."""
    area = 0.5 * base.rho_kg_m3 * base.ref_area_m2
    return replace(
        base,
        mass_heave_kg=float(p[INDEX["mass_heave_kg"]]),
        buoyancy_surplus_n=float(p[INDEX["buoyancy_surplus_n"]]),
        c_dw=float(p[INDEX["heave_drag_n_s2_m2"]] / area),
        inertia_pitch_kg_m2=float(p[INDEX["inertia_pitch_kg_m2"]]),
        z_g_m=float(p[INDEX["restoring_n_m"]] / base.weight_n),
        c_dq=float(p[INDEX["pitch_drag_n_m_s2"]] / area),
    )


def substep_thrust(run: Run, config: VehicleConfig, measured: bool) -> Array:
    """(n − 1, substeps, 2): the thrust (N, by the config's eq. (3)) in each substep of each
    sample interval; NaN where the log does not say."""
    vehicle = Delphin2(config.vehicle, config.thrusters, config.simulator)
    n_sub = config.simulator.substeps
    thrust = vehicle.thrust_map.thrust
    n = len(run.t_s)
    if measured:
        if run.measured_rpm is None:
            raise ValueError(f"{run.name} has no measured rpm")
        fraction = (np.arange(n_sub) + 1.0) / n_sub
        rpm = run.measured_rpm
        speeds = rpm[:-1, None, :] + fraction[None, :, None] * (rpm[1:] - rpm[:-1])[:, None, :]
        return np.asarray(thrust(speeds))
    out = np.full((max(n - 1, 0), n_sub, 2), np.nan)
    rpm_now = (0.0, 0.0)
    for k in range(n - 1):
        command = run.command_rpm[k]
        valid = bool(np.all(np.isfinite(command)))
        h = float(run.t_s[k + 1] - run.t_s[k])
        held = (float(command[0]), float(command[1])) if valid else (0.0, 0.0)
        t_k = float(run.t_s[k])
        speeds_k = vehicle.rotor_speeds(rpm_now, Command(held, t_k), t_k, h)
        rpm_now = speeds_k[-1]
        if valid:
            out[k] = thrust(np.array(speeds_k))
    return out


def coarsen(thrust_n: Array, substeps: int) -> Array:
    """The thrust over ``substeps`` equal parts of each sample, averaged from the simulator's
    finer substeps (the impulse of each part is kept); unchanged when they do not divide."""
    fine = thrust_n.shape[1]
    if substeps >= fine or fine % substeps:
        return thrust_n
    shape = (thrust_n.shape[0], substeps, fine // substeps, 2)
    return np.asarray(thrust_n.reshape(shape).mean(axis=2))


@dataclass(frozen=True)
class Segments:
    """Stretches of the logs, each re-simulated from its own fitted initial state.

    Arrays are padded to the longest segment: (S, L) for the outputs, (S, L − 1, substeps, 2)
    for the thrust. ``rows`` marks the measurements that enter the fit: (S, L, 3) for depth,
    pitch and pitch rate.
    """

    run_index: npt.NDArray[np.int64]
    start: npt.NDArray[np.int64]
    length: npt.NDArray[np.int64]
    t_s: Array
    thrust_n: Array
    measured: Array
    """(S, L, 3): depth m, pitch rad, pitch rate rad/s as logged (NaN where not)."""
    rows: npt.NDArray[np.bool_]
    ballast_n: Array
    dt_s: float

    @property
    def count(self) -> int:
        return len(self.start)


def simulate(segments: Segments, base: VehicleParams, p: Array, x0: Array) -> Array:
    """Re-simulate every segment for every candidate: ``p`` (P, n_params) and ``x0`` (P, S, 4)
    give the states (P, S, L, 4) — z, w, θ, q — at the sample instants."""
    column = {name: p[:, i : i + 1] for name, i in INDEX.items()}
    coefficients = BodyCoefficients(
        column["mass_heave_kg"],
        column["inertia_pitch_kg_m2"],
        column["heave_drag_n_s2_m2"],
        column["pitch_drag_n_m_s2"],
        column["restoring_n_m"],
        base.x_front_m,
        base.x_rear_m,
    )
    # Unknowns in units of the config's thrust: only a known force (ballast) sees the factor.
    surplus = column["buoyancy_surplus_n"] + segments.ballast_n[None, :] / column["thrust_factor"]
    thrust = segments.thrust_n
    n_sub = thrust.shape[2]
    dt = segments.dt_s / n_sub
    length = segments.t_s.shape[1]
    states = np.empty((p.shape[0], segments.count, length, 4))
    states[:, :, 0] = x0
    y = (x0[..., 0], x0[..., 1], x0[..., 2], x0[..., 3])
    for k in range(length - 1):
        for j in range(n_sub):
            y = rk4_step(coefficients, y, thrust[:, k, j, 0], thrust[:, k, j, 1], surplus, dt, np)
        states[:, :, k + 1] = np.stack(y, axis=-1)
    return states


def outputs(states: Array, p: Array) -> Array:
    """(P, S, L, 3): what the sensors would read — depth, pitch plus its offset, pitch rate."""
    offset = p[:, INDEX["pitch_offset_rad"]][:, None, None]
    return np.stack([states[..., 0], states[..., 2] + offset, states[..., 3]], axis=-1)
