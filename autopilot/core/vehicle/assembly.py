"""The vehicle assembled from its config: the controller and the settings a sample runs with (pure).

One assembly for every loop: the service builds its :class:`~autopilot.core.vehicle.sample.Context`
here at start and again in a worker for every accepted parameter set; the offline loop, and so
every campaign and benchmark, builds the same from the config it designs on, with a tuning,
limits or solver settings of its own, or another controller of the same shape (the PID
baseline).
"""

from __future__ import annotations

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits, SolverSettings, Tuning
from autopilot.config.failsafe import FailsafeParams
from autopilot.core.control.controller import Controller
from autopilot.core.control.envelope.tuned import EnvelopeTuning
from autopilot.core.vehicle import excitation as ex
from autopilot.core.vehicle import surface as sf
from autopilot.core.vehicle.params import Resolved, tuning_label
from autopilot.core.vehicle.sample import Context, SampleController

CUSTOM_TUNING = "custom"
"""The name of a tuning that is none of the config's."""


def tuning_name(config: VehicleConfig, tuning: Tuning) -> str:
    """The name of ``tuning`` in the config (:data:`CUSTOM_TUNING` if it is none of them)."""
    if config.active_tuning() == tuning:
        return config.controller.tuning
    named = [n for n, t in config.controller.tunings.items() if t == tuning]
    return named[0] if named else CUSTOM_TUNING


def resolved(
    config: VehicleConfig,
    tuning: Tuning | None = None,
    limits: Limits | None = None,
    solver: SolverSettings | None = None,
    failsafe: FailsafeParams | None = None,
) -> Resolved:
    """The settings in force: the config's own, or with the given parts in their place."""
    tuning = tuning if tuning is not None else config.active_tuning()
    return Resolved(
        tuning_name(config, tuning),
        tuning,
        limits if limits is not None else config.limits,
        failsafe if failsafe is not None else config.failsafe,
        solver if solver is not None else config.controller.solver,
    )


def controller(config: VehicleConfig, settings: Resolved) -> Controller | EnvelopeTuning:
    """The MPC of a set of settings: its tuning's formulation, limits and solver."""
    if settings.tuning.formulation == "envelope":
        fallback = settings.failsafe.solver_fallback_samples
        return EnvelopeTuning.of(config, settings.tuning, settings.limits, fallback)
    return Controller(
        config,
        tuning=settings.tuning,
        limits=settings.limits,
        solver=settings.solver,
        max_fallback=settings.failsafe.solver_fallback_samples,
    )


def assemble(
    config: VehicleConfig,
    settings: Resolved,
    surface_hpa: float | None,
    flying: SampleController | None = None,
    label: str | None = None,
) -> Context:
    """The context a sample runs with: ``flying`` (default: the MPC of ``settings``) and the
    config's sensing constants and surface settings. ``surface_hpa`` is a known surface pressure
    (the config's, or a simulator's), or None to calibrate (:mod:`autopilot.core.vehicle.surface`).
    ``label`` names the controller in the run log (default: the tuning's name and values)."""
    svc = config.service
    surface = sf.SurfaceSettings(
        configured_hpa=surface_hpa,
        samples=svc.calibration_samples,
        atmospheric_hpa=svc.atmospheric_hpa,
        recalibrate_within_m=svc.recalibrate_within_m,
        steady_within_m=svc.calibration_steady_m,
        rho_kg_m3=config.vehicle.rho_kg_m3,
        gravity_m_s2=svc.gravity_m_s2,
    )
    if flying is None:
        flying = controller(config, settings)
    if label is None:
        label = tuning_label(settings.tuning_name, settings.tuning)
    return Context(
        controller=flying,
        resolved=settings,
        surface=surface,
        plausible_depth_m=config.vehicle.depth_rating_m,
        label=label,
        geometry=ex.Geometry.of(config.vehicle),
        sample_time_s=config.controller.sample_time_s,
        plane=isinstance(flying, EnvelopeTuning),
    )
