"""Flight campaigns: the envelope's controllers over speed × vertical-plane mismatch × seed.

A campaign file with ``kind: flight`` (``configs/campaigns/envelope.yaml``) names the legs of one
flight (:class:`sitl.flight_loop.Leg`; a leg with ``cruise: true`` flies at the run's speed), the
speeds, named mismatch sets and seeds, and the controllers (``envelope``: the envelope MPC,
``handover``: the old software's scheme, :mod:`autopilot_tools.handover`). Every combination is
one run of the offline flight loop (:func:`sitl.flight_loop.fly`), judged by
:func:`sitl.flight_loop.judge`. A mismatch set scales coefficients of the *simulated* vehicle's
``vertical_plane`` (:data:`FACTORS`); the controller keeps the nominal model.

``autopilot-sitl sweep`` runs it on the local process pool as it runs any campaign: the same
results file (``results.csv``, one row per run keyed by the hash of what decides it, resumable
with ``--resume``) and a summary (``summary.md``, also printed), here the tables of
:mod:`autopilot_tools.campaigns.flight_report`. The file is strict, like every campaign file: a
bad key stops the command with file, line, key and reason.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from autopilot.config import VehicleConfig, load_config
from autopilot.config.vertical_plane import VerticalPlaneParams
from autopilot.core.control.envelope.controller import EnvelopeController
from autopilot.errors import ConfigError
from autopilot.typedyaml import load_yaml_document
from autopilot.typedyaml.building import Invalid, dump_dataclass
from autopilot.typedyaml.reading import DEFAULT_LIMITS, check_structure, read_text, yaml_loader
from autopilot_tools.campaigns.digest import code_digest
from autopilot_tools.campaigns.spec import run_key
from autopilot_tools.handover import HandoverController
from sitl.flight_loop import DEFAULT_BAND_M, FlightRow, Leg, fly, judge, with_noise

KIND = "flight"
CONTROLLERS = ("envelope", "handover")
FACTORS = (
    "sternplane_lift",
    "sternplane_moment",
    "hull_lift",
    "hull_moment",
    "surge_drag",
    "thruster_loss",
)
"""What a mismatch set may scale in the simulated vehicle: C_lδ, C_mδ, C_lα, C_mα, X_uu, and the
thrusters' loss rate 1/u_η (×1.3: η = exp(−1.3 |u|/u_η), the thrust falls faster with speed)."""
MAX_FLIGHT_RUNS = 5000
FLIGHT_MODULES = (
    "autopilot.core.control",
    "autopilot.core.control.envelope",
    "autopilot.core.vehicle",
    "autopilot.config",
    "autopilot_tools.handover",
    "autopilot_tools.campaigns.flight",
    "sitl.flight_loop",
    "sitl.sensors",
    "sitl.vehicle",
)
"""The source that decides a flight run's row (its key's code digest)."""
STATUS_OK, STATUS_INCOMPLETE, STATUS_ERROR = "ok", "incomplete", "error"
MAX_ERROR_CHARS = 300
AT_SETPOINT_M = 0.01
"""A leg's depth counts as reached once the vehicle is this close to it or has crossed it (the
goals' 1 cm noise; the band's ±0.2 m would count the approach as error)."""
METRICS = (
    "rms_error_m",
    "worst_error_m",
    "worst_error_flight_m",
    "peak_error_m",
    "peak_pitch_deg",
    "beyond_limits",
    "failed_solves",
    "excursions",
    "duration_s",
    "top_surge_m_s",
    "top_setpoint",
)
COLUMNS = (
    "key",
    "code",
    "controller",
    "speed_m_s",
    "mismatch",
    "seed",
    "status",
    "error",
    *METRICS,
    "elapsed_s",
)


@dataclass(frozen=True)
class LegSpec:
    """One leg of the flight; ``cruise`` legs fly at the run's speed, not ``speed_m_s``."""

    depth_m: float = field(metadata={"ge": 0.0, "le": 100.0})
    hold_s: float = field(metadata={"gt": 0.0})
    speed_m_s: float = field(default=0.0, metadata={"ge": 0.0, "le": 10.0})
    cruise: bool = False
    settle: bool = False
    band_m: float = field(default=DEFAULT_BAND_M, metadata={"gt": 0.0})


SCALE = {"gt": 0.0, "le": 10.0}


@dataclass(frozen=True)
class MismatchSet:
    """Scales of the simulated vehicle's coefficients (:data:`FACTORS`); 1: as the config."""

    sternplane_lift: float = field(default=1.0, metadata=SCALE)
    sternplane_moment: float = field(default=1.0, metadata=SCALE)
    hull_lift: float = field(default=1.0, metadata=SCALE)
    hull_moment: float = field(default=1.0, metadata=SCALE)
    surge_drag: float = field(default=1.0, metadata=SCALE)
    thruster_loss: float = field(default=1.0, metadata=SCALE)

    def changed(self) -> dict[str, float]:
        """The factors that differ from the config's, by name."""
        return {name: getattr(self, name) for name in FACTORS if getattr(self, name) != 1.0}


@dataclass(frozen=True)
class FlightCampaignFile:
    """The whole flight campaign file."""

    kind: str = field(metadata={"choices": (KIND,)})
    config: str
    """The vehicle config, relative to the campaign file; it needs ``vertical_plane``."""
    depth_noise_m: float = field(metadata={"ge": 0.0, "le": 1.0})
    max_duration_s: float = field(metadata={"gt": 0.0})
    legs: tuple[LegSpec, ...]
    speeds_m_s: tuple[float, ...]
    mismatch: dict[str, MismatchSet]
    """Set name → the scales of the simulated vehicle's coefficients ({}: nominal)."""
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]

    def validate(self) -> None:
        for i, speed in enumerate(self.speeds_m_s):
            if not 0.0 <= speed <= 10.0:
                raise Invalid(f"speeds_m_s.{i}", f"must be within 0-10 m/s, got {speed:g}")
        for i, controller in enumerate(self.controllers):
            if controller not in CONTROLLERS:
                raise Invalid(f"controllers.{i}", f"not one of {', '.join(CONTROLLERS)}")
        for i, seed in enumerate(self.seeds):
            if seed < 0:
                raise Invalid(f"seeds.{i}", f"must be at least 0, got {seed}")
        if not any(leg.cruise for leg in self.legs):
            raise Invalid("legs", "no leg flies at the run's speed (cruise: true)")
        runs = len(self.speeds_m_s) * len(self.mismatch) * len(self.controllers) * len(self.seeds)
        if runs > MAX_FLIGHT_RUNS:
            raise Invalid(
                "seeds", f"the campaign expands to {runs} runs, more than {MAX_FLIGHT_RUNS}"
            )


@dataclass(frozen=True)
class FlightRun:
    """One flight, resolved: what a worker needs."""

    key: str
    controller: str
    speed_m_s: float
    mismatch: str
    seed: int
    design: VehicleConfig
    """The config the controller is built on (nominal, with the campaign's noise)."""
    plant: VehicleConfig
    """The config the simulated vehicle flies: the design with the mismatch set applied."""
    legs: tuple[Leg, ...]
    max_duration_s: float
    cruise_leg: int
    """The first leg at the run's speed: ``worst_error_flight_m`` counts from it."""


@dataclass(frozen=True)
class FlightCampaign:
    path: Path
    spec: FlightCampaignFile
    runs: tuple[FlightRun, ...]

    @property
    def unique_runs(self) -> tuple[FlightRun, ...]:
        return self.runs


def is_flight_campaign(path: str | Path) -> bool:
    """Whether the campaign file says ``kind: flight`` at its top (any other file, a bad one
    included, is a closed-loop campaign's to load and report). Read within the loader's limits,
    and its top keys only looked at, never built."""
    name = str(path)
    try:
        text = read_text(path, DEFAULT_LIMITS.max_bytes)
        check_structure(text, name, DEFAULT_LIMITS)
        node = yaml_loader(text, name).get_single_node()
    except (ConfigError, OSError, yaml.YAMLError):
        return False
    if not isinstance(node, yaml.MappingNode):
        return False
    return any(
        isinstance(key, yaml.ScalarNode)
        and key.value == "kind"
        and isinstance(value, yaml.ScalarNode)
        and value.value == KIND
        for key, value in node.value
    )


def mismatched(plane: VerticalPlaneParams, factors: Mapping[str, float]) -> VerticalPlaneParams:
    """The vertical plane with each factor's coefficient scaled (:data:`FACTORS`)."""
    fins, hull, surge = plane.sternplanes, plane.hull, plane.surge
    fins = replace(
        fins,
        lift_per_deg=fins.lift_per_deg * factors.get("sternplane_lift", 1.0),
        moment_per_deg=fins.moment_per_deg * factors.get("sternplane_moment", 1.0),
    )
    hull = replace(
        hull,
        lift_per_deg=hull.lift_per_deg * factors.get("hull_lift", 1.0),
        moment_per_deg=hull.moment_per_deg * factors.get("hull_moment", 1.0),
    )
    surge = replace(surge, drag_kg_m=surge.drag_kg_m * factors.get("surge_drag", 1.0))
    loss_speed = plane.thruster_loss_speed_m_s / factors.get("thruster_loss", 1.0)
    return replace(
        plane, sternplanes=fins, hull=hull, surge=surge, thruster_loss_speed_m_s=loss_speed
    )


def legs_at(spec: FlightCampaignFile, speed_m_s: float) -> tuple[Leg, ...]:
    return tuple(
        Leg(
            leg.depth_m,
            speed_m_s if leg.cruise else leg.speed_m_s,
            leg.hold_s,
            leg.settle,
            leg.band_m,
        )
        for leg in spec.legs
    )


def load_flight_campaign(path: str | Path) -> FlightCampaign:
    """Load, check and expand a flight campaign; raises ConfigError naming file, line and key."""
    file = Path(path)
    spec, lines = load_yaml_document(FlightCampaignFile, file)
    try:
        config = load_config(file.resolve().parent / spec.config)
    except ConfigError as exc:
        raise lines.error(("config",), f"the vehicle config is bad: {exc}") from None
    if config.vertical_plane is None or config.controller.envelope is None:
        raise lines.error(("config",), "needs vertical_plane and controller.envelope")
    design = with_noise(config, spec.depth_noise_m)
    code = code_digest(FLIGHT_MODULES)
    cruise = next(i for i, leg in enumerate(spec.legs) if leg.cruise)
    runs = []
    for controller in spec.controllers:
        for speed in spec.speeds_m_s:
            legs = legs_at(spec, speed)
            for name, factors in spec.mismatch.items():
                plane = mismatched(design.vertical_plane, factors.changed())  # type: ignore[arg-type]
                for seed in spec.seeds:
                    sensors = replace(design.simulator.sensors, seed=seed)
                    plant = replace(
                        design,
                        vertical_plane=plane,
                        simulator=replace(design.simulator, sensors=sensors),
                    )
                    key = run_key(
                        {
                            "code": code,
                            "controller": controller,
                            "design": dump_dataclass(design),
                            "plant": dump_dataclass(plant),
                            "legs": dump_dataclass(legs),
                            "seed": seed,
                            "max_duration_s": spec.max_duration_s,
                        }
                    )
                    runs.append(
                        FlightRun(
                            key,
                            controller,
                            speed,
                            name,
                            seed,
                            design,
                            plant,
                            legs,
                            spec.max_duration_s,
                            cruise,
                        )
                    )
    return FlightCampaign(file, spec, tuple(runs))


def flight_rows(run: FlightRun) -> list[FlightRow]:
    """Every sample of the run: the controller built on the nominal config, the vehicle flying
    the mismatched one."""
    kind = HandoverController if run.controller == "handover" else EnvelopeController
    controller = kind(run.design)
    return list(
        fly(run.plant, run.legs, controller, seed=run.seed, max_duration_s=run.max_duration_s)
    )


def worst_error_m(legs: Sequence[Leg], rows: Sequence[FlightRow], from_leg: int = 0) -> float:
    """The largest |depth error| from the sample each leg first reached its depth (within
    :data:`AT_SETPOINT_M` or across it; a leg at the depth of the one before, from its start),
    over the legs from ``from_leg`` on."""
    worst, reached, start = 0.0, set[int](), dict[int, float]()
    for row in rows:
        if row.leg < from_leg:
            reached.add(row.leg)  # the leg before ``from_leg`` counts as reached
            continue
        error = row.depth_m - row.depth_setpoint_m
        first = start.setdefault(row.leg, error)
        same = row.leg > 0 and legs[row.leg - 1].depth_m == legs[row.leg].depth_m
        if abs(error) <= AT_SETPOINT_M or error * first < 0.0 or (same and row.leg - 1 in reached):
            reached.add(row.leg)
        if row.leg in reached:
            worst = max(worst, abs(error))
    return worst if reached else math.nan


def execute_flight(run: FlightRun) -> dict[str, Any]:
    """The results row of one flight; never raises (a failed run is a row with its error)."""
    started = time.perf_counter()
    row: dict[str, Any] = {"key": run.key, "status": STATUS_ERROR, "error": ""}
    row["code"] = ""
    try:
        row["code"] = code_digest(FLIGHT_MODULES)
        rows = flight_rows(run)
        verdict = judge(run.design, run.legs, rows)
        row |= {name: getattr(verdict, name) for name in METRICS if hasattr(verdict, name)}
        row["worst_error_m"] = worst_error_m(run.legs, rows)
        row["worst_error_flight_m"] = worst_error_m(run.legs, rows, run.cruise_leg)
        row["top_surge_m_s"] = max((r.surge_m_s for r in rows), default=math.nan)
        row["top_setpoint"] = max((r.propeller_setpoint for r in rows), default=math.nan)
        row["status"] = STATUS_OK if verdict.complete else STATUS_INCOMPLETE
    except Exception as exc:  # a failed run is a result, not the end of the campaign
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:MAX_ERROR_CHARS]
    row["elapsed_s"] = round(time.perf_counter() - started, 3)
    return row


def row_for(run: FlightRun, result: dict[str, Any]) -> dict[str, Any]:
    identity = {"controller": run.controller, "speed_m_s": run.speed_m_s}
    return {**identity, "mismatch": run.mismatch, "seed": run.seed, **result}
