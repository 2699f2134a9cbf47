"""The nonlinear Delphin2 of eqs. (1)–(2), its thrusters and ESCs, as one pure step function.

Frame: z positive down, θ positive nose-up, thrust positive pushing the vehicle down.

    ẇ = [ (T_vf + T_vr) cos θ + (W − B) − ½ρV^(2/3) C_Dw |w| w ] / m_z                 (2)
    q̇ = −[ x_vf T_vf + x_vr T_vr + z_g W sin θ + ½ρV^(2/3) C_Dq |q| q ] / I_y          (1)

Eq. (1) as printed has −z_g W sin θ inside the bracket, an unstable pendulum when the CG hangs
below the centre of buoyancy (z_g > 0); the sign here restores, as the linear model (4) does
(see docs/model.md). The pipeline of one control sample, after ArduPilot's SIM_Submarine:
disturbances → for each substep: ESC and rotor (lag, slew, dead band, timeout) → thrust by
eq. (3) → forces → RK4 → surface and floor bounds → the electrics (:mod:`sitl.power`).

Disturbances at the start of each sample: the configured buoyancy steps, water coming in through a
leak, the drop-weight falling away (its release is one-way, see :class:`Command`). Faults of the
physics (:class:`VehicleFaults`, from ``--fault``) are part of the model like the steps: a leak,
a failing cell, heat in the hull, a stalled or reversed thruster. The RK4 step keeps its own
length (``simulator.substep_s``) whatever the sample time ``step`` is called with.

The rigid body (:func:`accelerations`, :func:`rk4_step`) is written once for plain floats and
for numpy arrays alike (``xp`` is :mod:`math` or :mod:`numpy`): the SITL steps one vehicle,
system identification (:mod:`autopilot_tools.identify`) steps a batch of candidate vehicles
through the same equations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import ModuleType
from typing import Generic, TypeVar

import numpy as np
import numpy.typing as npt

from autopilot.config.simulator import SimulatorParams
from autopilot.config.vehicle import ThrusterParams, VehicleParams
from autopilot.config.vertical_plane import SternplaneParams, VerticalPlaneParams
from autopilot.core.control.plane import Plane
from autopilot.core.control.thrusters import STERNPLANE_FULL_SCALE_DEG, ThrustMap
from sitl.power import PowerModel, PowerState

Num = TypeVar("Num", float, npt.NDArray[np.float64])
"""One vehicle (float) or a batch of them (arrays that broadcast together)."""
BodyState = tuple[Num, Num, Num, Num]
"""(z, w, θ, q): depth m, heave rate m/s, pitch rad, pitch rate rad/s."""


@dataclass(frozen=True)
class BodyCoefficients(Generic[Num]):
    """The coefficients of eqs. (1)–(2) as they act on the state, per vehicle of a batch."""

    mass_heave_kg: Num
    """m_z, including added mass."""
    inertia_pitch_kg_m2: Num
    """I_y, including added inertia."""
    heave_drag_n_s2_m2: Num
    """½ρV^(2/3) C_Dw: the quadratic heave drag is this times |w| w."""
    pitch_drag_n_m_s2: Num
    """½ρV^(2/3) C_Dq: the quadratic pitch drag moment is this times |q| q."""
    restoring_n_m: Num
    """z_g W: the restoring moment is this times sin θ."""
    x_front_m: float
    x_rear_m: float

    @staticmethod
    def of(vehicle: VehicleParams) -> BodyCoefficients[float]:
        drag = 0.5 * vehicle.rho_kg_m3 * vehicle.ref_area_m2
        return BodyCoefficients(
            vehicle.mass_heave_kg,
            vehicle.inertia_pitch_kg_m2,
            drag * vehicle.c_dw,
            drag * vehicle.c_dq,
            vehicle.z_g_m * vehicle.weight_n,
            vehicle.x_front_m,
            vehicle.x_rear_m,
        )


def accelerations(
    c: BodyCoefficients[Num],
    w: Num,
    theta: Num,
    q: Num,
    front: Num,
    rear: Num,
    surplus: Num,
    xp: ModuleType = math,
) -> tuple[Num, Num]:
    """(ẇ, q̇) of eqs. (2) and (1): thrusts (N, down +) and the buoyancy surplus B − W (N)."""
    heave = (front + rear) * xp.cos(theta) - surplus - c.heave_drag_n_s2_m2 * abs(w) * w
    moment = (
        c.x_front_m * front
        + c.x_rear_m * rear
        + c.restoring_n_m * xp.sin(theta)
        + c.pitch_drag_n_m_s2 * abs(q) * q
    )
    return heave / c.mass_heave_kg, -moment / c.inertia_pitch_kg_m2


def rk4_step(
    c: BodyCoefficients[Num],
    y: BodyState[Num],
    front: Num,
    rear: Num,
    surplus: Num,
    dt: float,
    xp: ModuleType = math,
) -> BodyState[Num]:
    """One classical Runge–Kutta step of (z, w, θ, q) with the thrust held."""
    z, w, th, q = y
    a1, b1 = accelerations(c, w, th, q, front, rear, surplus, xp)
    h = 0.5 * dt
    w2, th2, q2 = w + h * a1, th + h * q, q + h * b1
    a2, b2 = accelerations(c, w2, th2, q2, front, rear, surplus, xp)
    w3, th3, q3 = w + h * a2, th + h * q2, q + h * b2
    a3, b3 = accelerations(c, w3, th3, q3, front, rear, surplus, xp)
    w4, th4, q4 = w + dt * a3, th + dt * q3, q + dt * b3
    a4, b4 = accelerations(c, w4, th4, q4, front, rear, surplus, xp)
    sixth = dt / 6.0
    return (
        z + sixth * (w + 2.0 * w2 + 2.0 * w3 + w4),
        w + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        th + sixth * (q + 2.0 * q2 + 2.0 * q3 + q4),
        q + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
    )


PlaneState = tuple[float, float, float, float, float]
"""(z, w, θ, q, u): the body state with the surge speed u, m/s."""


def plane_accelerations(
    c: BodyCoefficients[float],
    p: Plane,
    w: float,
    theta: float,
    q: float,
    u: float,
    front: float,
    rear: float,
    surplus: float,
    propeller_n: float,
    fin_deg: float,
) -> tuple[float, float, float]:
    """(ẇ, q̇, u̇) of eqs. (2) and (1) with the vertical plane's terms (:mod:`~autopilot.core.
    control.plane`). Each added term is appended to the sums of :func:`accelerations` and is
    exactly zero at u = 0 with the propeller stopped, so hover gives the same floats."""
    eta = p.efficiency(u)
    speed2 = u * abs(u)
    attack = theta * speed2 + w * abs(u)
    heave = (
        (front + rear) * eta * math.cos(theta)
        - surplus
        - c.heave_drag_n_s2_m2 * abs(w) * w
        - propeller_n * math.sin(theta)
        - p.fin_force_n * fin_deg * speed2
        - p.hull_force_n * attack
    )
    moment = (
        c.x_front_m * front * eta
        + c.x_rear_m * rear * eta
        + c.restoring_n_m * math.sin(theta)
        + c.pitch_drag_n_m_s2 * abs(q) * q
        + p.fin_moment_n_m * fin_deg * speed2
        - p.hull_moment_n_m * attack
        + p.hull_damping_n_m_s * abs(u) * q
    )
    surge = p.surge_acceleration(u, propeller_n)
    return heave / c.mass_heave_kg, -moment / c.inertia_pitch_kg_m2, surge


def plane_rk4_step(
    c: BodyCoefficients[float],
    p: Plane,
    y: PlaneState,
    front: float,
    rear: float,
    surplus: float,
    propeller_n: float,
    fin_deg: float,
    dt: float,
) -> PlaneState:
    """:func:`rk4_step` with the surge speed as a fifth state; the same stages in the same order,
    so (z, w, θ, q) come out as :func:`rk4_step`'s when the plane's terms are zero."""
    z, w, th, q, u = y
    args = (front, rear, surplus, propeller_n, fin_deg)
    a1, b1, c1 = plane_accelerations(c, p, w, th, q, u, *args)
    h = 0.5 * dt
    w2, th2, q2, u2 = w + h * a1, th + h * q, q + h * b1, u + h * c1
    a2, b2, c2 = plane_accelerations(c, p, w2, th2, q2, u2, *args)
    w3, th3, q3, u3 = w + h * a2, th + h * q2, q + h * b2, u + h * c2
    a3, b3, c3 = plane_accelerations(c, p, w3, th3, q3, u3, *args)
    w4, th4, q4, u4 = w + dt * a3, th + dt * q3, q + dt * b3, u + dt * c3
    a4, b4, c4 = plane_accelerations(c, p, w4, th4, q4, u4, *args)
    sixth = dt / 6.0
    return (
        z + sixth * (w + 2.0 * w2 + 2.0 * w3 + w4),
        w + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        th + sixth * (q + 2.0 * q2 + 2.0 * q3 + q4),
        q + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
        u + sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4),
    )


@dataclass(frozen=True)
class RigidBody:
    """Depth (m), heave rate (m/s, down positive), pitch (rad), pitch rate (rad/s)."""

    depth_m: float
    heave_m_s: float
    pitch_rad: float
    pitch_rate_rad_s: float


@dataclass(frozen=True)
class VehicleState:
    """Everything the simulated vehicle carries from one step to the next."""

    t_s: float
    body: RigidBody
    rpm: tuple[float, float]
    """Actual rotor speeds (front, rear), rev/min."""
    buoyancy_surplus_n: float
    """B − W now, after any disturbance."""
    applied_steps: int = 0
    """How many of the configured buoyancy steps have happened."""
    power: PowerState | None = None
    """The battery and the hull; None (a state made by hand): as the model starts them."""
    flooded_n: float = 0.0
    """The weight of the water a leak has let in (already in ``buoyancy_surplus_n``)."""
    weight_dropped: bool = False
    """The drop-weight has fallen away (already in ``buoyancy_surplus_n``)."""
    surge_m_s: float = 0.0
    """The surge speed u (0 for a hover-only vehicle)."""
    sternplane_deg: float = 0.0
    """The sternplanes' actual angle δ, degrees, positive lifting the stern."""
    propeller_setpoint: float = 0.0
    """The propeller's set-point as the board holds it (its thrust follows from it and u)."""


@dataclass(frozen=True)
class Command:
    """The last actuator command the board received: signed rpm set-points and when, and when
    it was first told to release the drop-weight (inf: never)."""

    rpm: tuple[float, float]
    received_s: float
    release_s: float = math.inf
    propeller_setpoint: float = 0.0
    """The propeller's set-point SP (0: stopped; a vehicle without a propeller ignores it)."""
    sternplane_deg: float = 0.0
    """The sternplanes' commanded angle, degrees (the servos follow at their rate)."""

    def after(self, previous: Command) -> Command:
        """This command as the board holds it after ``previous``: a release, once commanded,
        stays commanded (it is one-way), from the first time it was."""
        if previous.release_s < self.release_s:
            return replace(self, release_s=previous.release_s)
        return self


NO_COMMAND = Command((0.0, 0.0), -math.inf)
RELEASE_ABOVE = 0.5
"""The drop-weight's control value above which the board releases it (docs/board.md)."""


def command_from_controls(
    front: float,
    rear: float,
    max_rpm: float,
    received_s: float,
    release: float = 0.0,
    propeller: float = 0.0,
    sternplane: float = 0.0,
    max_setpoint: float = 0.0,
) -> Command | None:
    """What the board makes of SET_ACTUATOR_CONTROL_TARGET.controls: the thrusters' set-points
    (±1 is ±``max_rpm``) clipped to ±1, a non-finite one ignored (None: the last good command
    stays); ``release``, the drop-weight's control, above :data:`RELEASE_ABOVE` (a NaN is not);
    the propeller (0–1 of ``max_setpoint``, 0 for a vehicle without one) and the sternplanes
    (±1 is ±:data:`STERNPLANE_FULL_SCALE_DEG`), each clipped, a non-finite one taken as 0."""
    if not (math.isfinite(front) and math.isfinite(rear)):
        return None
    front, rear = max(-1.0, min(1.0, front)), max(-1.0, min(1.0, rear))
    release_s = received_s if release > RELEASE_ABOVE else math.inf
    setpoint = max(0.0, min(1.0, propeller)) * max_setpoint if math.isfinite(propeller) else 0.0
    fin = max(-1.0, min(1.0, sternplane)) if math.isfinite(sternplane) else 0.0
    return Command(
        (front * max_rpm, rear * max_rpm),
        received_s,
        release_s,
        setpoint,
        fin * STERNPLANE_FULL_SCALE_DEG,
    )


@dataclass(frozen=True)
class VehicleFaults:
    """When each fault of the physics starts, in s of simulated time (inf: never); how big each
    is comes from ``simulator.faults``. Per thruster: (front, rear)."""

    leak_s: float = math.inf
    battery_sag_s: float = math.inf
    overheat_s: float = math.inf
    stall_s: tuple[float, float] = (math.inf, math.inf)
    """The rotor stops dead (a jammed propeller, a dead ESC): 0 rpm, no current."""
    reversed_s: tuple[float, float] = (math.inf, math.inf)
    """The rotor spins against its command (two motor phases swapped)."""


NO_FAULTS = VehicleFaults()


EVENT_TIME_TOL_S = 1e-6
"""The clock is a running sum of samples and drifts by rounding (a hundred 0.1 s samples sum to
9.99999999999998 s); a buoyancy step due at T acts from the sample that starts at T, to this."""


class Delphin2:
    """Eqs. (1)–(2) with the thrusters of Fig. 2 and their electrics; ``step`` is pure."""

    def __init__(
        self,
        vehicle: VehicleParams,
        thrusters: ThrusterParams,
        sim: SimulatorParams,
        faults: VehicleFaults = NO_FAULTS,
        plane: VerticalPlaneParams | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.plane = Plane.of(vehicle, plane) if plane is not None else None
        """The vertical plane at speed; None: the hover-only vehicle of eqs. (1)–(2)."""
        self.sim = sim
        self.faults = faults
        self.thrust_map = ThrustMap.from_config(thrusters, vehicle.rho_kg_m3)
        self.body = BodyCoefficients.of(vehicle)
        self.power = PowerModel(
            thrusters,
            sim.thruster,
            sim.battery,
            sim.hull,
            vehicle.rho_kg_m3,
            plane.propeller if plane is not None else None,
            sim.propeller,
        )
        weight = sim.drop_weight
        self.drop_weight_n = (
            weight.mass_kg
            * sim.sensors.gravity_m_s2
            * (1.0 - vehicle.rho_kg_m3 / weight.density_kg_m3)
        )
        """What B − W gains when the drop-weight falls away: its weight in water."""

    def initial_state(self) -> VehicleState:
        body = RigidBody(self.sim.initial_depth_m, 0.0, self.sim.initial_pitch_rad, 0.0)
        return VehicleState(
            0.0, body, (0.0, 0.0), self.vehicle.buoyancy_surplus_n, power=self.power.initial()
        )

    def substeps(self, dt_s: float) -> int:
        """RK4 steps in a sample of ``dt_s``: as many as keep each at ``simulator.substep_s``."""
        return max(1, round(dt_s / self.sim.substep_s))

    def accelerations(
        self, body: RigidBody, thrust_n: tuple[float, float], surplus_n: float
    ) -> tuple[float, float]:
        """(ẇ, q̇) of eqs. (2) and (1) for the given thrusts and buoyancy surplus B − W."""
        return accelerations(
            self.body,
            body.heave_m_s,
            body.pitch_rad,
            body.pitch_rate_rad_s,
            thrust_n[0],
            thrust_n[1],
            surplus_n,
        )

    def _bounded(self, y: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        """The surface (the hull floats at z = 0) and the tank floor stop heave motion."""
        z, w, th, q = y
        if z <= 0.0:
            return (0.0, max(w, 0.0), th, q)
        if z >= self.sim.tank_depth_m:
            return (self.sim.tank_depth_m, min(w, 0.0), th, q)
        return y

    def rotor(self, rpm: float, command_rpm: float, dt: float) -> float:
        """One ESC and rotor over dt: dead band, reverse limit, first-order lag, slew limit."""
        p = self.sim.thruster
        target = 0.0 if abs(command_rpm) < p.dead_band_rpm else max(command_rpm, -p.max_reverse_rpm)
        change = (target - rpm) * (1.0 - math.exp(-dt / p.time_constant_s))
        limit = p.slew_rpm_per_s * dt
        return rpm + max(-limit, min(limit, change))

    def thrust(self, rpm: tuple[float, float]) -> tuple[float, float]:
        """Eq. (3) inverted: thrust of each rotor at its actual speed."""
        return (self.thrust_map.thrust_scalar(rpm[0]), self.thrust_map.thrust_scalar(rpm[1]))

    def rotor_speeds(
        self, rpm: tuple[float, float], command: Command, t_s: float, dt_s: float
    ) -> list[tuple[float, float]]:
        """The rotor speeds at the end of each substep of one sample from ``t_s``, ESC timeout
        included: what the thrusters do in ``step``."""
        n = self.substeps(dt_s)
        dt = dt_s / n
        timeout = self.sim.thruster.command_timeout_s
        stalled, reversed_ = self._thruster_faults(t_s)
        speeds = []
        t = t_s
        for _ in range(n):
            stale = t - command.received_s > timeout
            front, rear = (0.0, 0.0) if stale else command.rpm
            if reversed_:
                front, rear = (-front if reversed_[0] else front), (-rear if reversed_[1] else rear)
            rpm = (self.rotor(rpm[0], front, dt), self.rotor(rpm[1], rear, dt))
            if stalled:
                rpm = (0.0 if stalled[0] else rpm[0], 0.0 if stalled[1] else rpm[1])
            speeds.append(rpm)
            t += dt
        return speeds

    def _thruster_faults(
        self, t_s: float
    ) -> tuple[tuple[bool, bool] | None, tuple[bool, bool] | None]:
        """(stalled, reversed) per thruster in the sample from ``t_s``; None: neither is."""
        f, on = self.faults, t_s + EVENT_TIME_TOL_S
        stalled = (on >= f.stall_s[0], on >= f.stall_s[1])
        reversed_ = (on >= f.reversed_s[0], on >= f.reversed_s[1])
        return (stalled if any(stalled) else None, reversed_ if any(reversed_) else None)

    def step(self, state: VehicleState, command: Command, dt_s: float) -> VehicleState:
        """Advance by dt_s (one sample) with ``command`` held, in steps of ``substep_s``."""
        t_s, on = state.t_s, state.t_s + EVENT_TIME_TOL_S
        surplus, applied = state.buoyancy_surplus_n, state.applied_steps
        steps = self.sim.buoyancy_steps
        while applied < len(steps) and steps[applied].time_s <= on:
            surplus += steps[applied].change_n
            applied += 1
        faults, sizes = self.faults, self.sim.faults
        flooded = state.flooded_n
        if on >= faults.leak_s and flooded < sizes.leak_max_n:
            inflow = min(sizes.leak_n_per_s * dt_s, sizes.leak_max_n - flooded)
            flooded += inflow
            surplus -= inflow
        dropped = state.weight_dropped
        if not dropped and on >= command.release_s + self.sim.drop_weight.release_time_s:
            dropped = True
            surplus += self.drop_weight_n
        dt = dt_s / self.substeps(dt_s)
        b = state.body
        y = (b.depth_m, b.heave_m_s, b.pitch_rad, b.pitch_rate_rad_s)
        speeds = self.rotor_speeds(state.rpm, command, t_s, dt_s)
        thrust, body = self.thrust_map.thrust_scalar, self.body
        surge, fin, setpoint = state.surge_m_s, state.sternplane_deg, state.propeller_setpoint
        propeller_w = 0.0
        if self.plane is None:
            for rpm in speeds:
                y = self._bounded(rk4_step(body, y, thrust(rpm[0]), thrust(rpm[1]), surplus, dt))
        else:
            y, surge, fin, setpoint, propeller_w = self._plane_substeps(
                state, command, y, speeds, surplus, dt
            )
        sag_v = 0.0
        if on >= faults.battery_sag_s:
            elapsed_s = t_s + dt_s - faults.battery_sag_s
            sag_v = min(sizes.battery_sag_v_per_s * elapsed_s, sizes.battery_sag_max_v)
        heat_w = sizes.overheat_w if on >= faults.overheat_s else 0.0
        power = state.power if state.power is not None else self.power.initial()
        power = self.power.step(power, speeds, dt_s, sag_v, heat_w, propeller_w)
        return VehicleState(
            t_s + dt_s,
            RigidBody(*y),
            speeds[-1],
            surplus,
            applied,
            power,
            flooded,
            dropped,
            surge,
            fin,
            setpoint,
        )

    @staticmethod
    def sternplane(
        fins: SternplaneParams, angle_deg: float, command_deg: float, dt: float
    ) -> float:
        """The servos over dt: toward the command, clipped to their range, at their rate."""
        target = min(max(command_deg, fins.min_deg), fins.max_deg)
        limit = fins.rate_deg_per_s * dt
        return angle_deg + max(-limit, min(limit, target - angle_deg))

    def _plane_substeps(
        self,
        state: VehicleState,
        command: Command,
        y: tuple[float, float, float, float],
        speeds: list[tuple[float, float]],
        surplus: float,
        dt: float,
    ) -> tuple[tuple[float, float, float, float], float, float, float, float]:
        """The substeps of one sample with the vertical plane: the servos move, the propeller
        turns at its set-point (clipped to the board's range; stale, it stops as the ESCs do),
        then one RK4 step of (z, w, θ, q, u). Returns the body, u, δ, the set-point and the
        propeller's electrical power (W): the mean of the substeps', each at the thrust it flies."""
        plane = self.plane
        if plane is None:
            raise ValueError("a hover-only vehicle has no vertical plane to step")
        thrust, body = self.thrust_map.thrust_scalar, self.body
        timeout = self.sim.thruster.command_timeout_s
        top = plane.params.propeller.max_setpoint
        u, fin = state.surge_m_s, state.sternplane_deg
        setpoint = state.propeller_setpoint
        t = state.t_s
        propeller_w = 0.0
        for rpm in speeds:
            stale = t - command.received_s > timeout
            setpoint = 0.0 if stale else min(max(command.propeller_setpoint, 0.0), top)
            fin = self.sternplane(plane.params.sternplanes, fin, command.sternplane_deg, dt)
            propeller_n = plane.propeller_thrust(setpoint, u)
            propeller_w += self.power.propeller_w(setpoint, u)
            full = plane_rk4_step(
                body, plane, (*y, u), thrust(rpm[0]), thrust(rpm[1]), surplus, propeller_n, fin, dt
            )
            y, u = self._bounded(full[:4]), full[4]
            t += dt
        return y, u, fin, setpoint, propeller_w / len(speeds)
