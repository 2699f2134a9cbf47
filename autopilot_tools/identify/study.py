"""The figures of docs/identification.md: what excitation the fit needs, and interval coverage.

    python -m autopilot_tools.identify.study excitation   # interval widths, duration and amplitude
    python -m autopilot_tools.identify.study coverage N   # true values inside their 95 % intervals
    python -m autopilot_tools.identify.study goals        # the test vehicles: errors and intervals
    python -m autopilot_tools.identify.study manoeuvre    # the shipped identify mission on each one
    python -m autopilot_tools.identify.study closing [TUNING …]  # the MPC on the shipped and fitted

Deterministic (seeded); minutes on two cores. Vehicles and logs as in tests/unit/test_identify.py:
goals, coverage and manoeuvre fly the tank test and the shipped identification mission
(configs/missions/identify.yaml); excitation varies a synthetic excitation's length and size.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

from autopilot.config import VehicleConfig, load_config
from autopilot_tools.identify.fit import fit
from autopilot_tools.identify.logs import Run
from autopilot_tools.identify.synthetic import (
    VEHICLES,
    Excitation,
    as_run,
    designs,
    excitation,
    identify_mission,
    tank_metrics,
    tank_test,
    true_vehicle,
    truth,
    with_seed,
)
from sitl.vehicle import BodyCoefficients
from tests.support import CONFIG_PATH

NAMES = {
    "mass_heave_kg": "m_z",
    "buoyancy_surplus_n": "B−W",
    "heave_drag_n_s2_m2": "C_Dw",
    "inertia_pitch_kg_m2": "I_y",
    "restoring_n_m": "z_gW",
    "pitch_drag_n_m_s2": "C_Dq",
}


def widths(runs: list[Run], config: VehicleConfig, true: VehicleConfig) -> str:
    result = fit(runs, config)
    want = truth(true) | {"pitch_drag_n_m_s2": result.estimates["pitch_drag_n_m_s2"].value}
    cells = []
    for key in NAMES:
        e = result.estimates[key]
        half = 1.96 * e.std
        if key == "buoyancy_surplus_n":
            cells.append(f"±{half:.3f} N")
        else:
            cells.append(f"±{100 * half / want[key]:.1f} %")
    return " | ".join(cells) + f" | {result.seconds:.1f}"


def excitation_study(config: VehicleConfig) -> None:
    plans = {
        "tank test only": None,
        "60 s, sum ±1.2 N, difference ±1.0 N": Excitation(duration_s=60.0),
        "120 s, sum ±1.2 N, difference ±1.0 N": Excitation(duration_s=120.0),
        "240 s, sum ±1.2 N, difference ±1.0 N": Excitation(duration_s=240.0),
        "120 s, sum ±0.6 N, difference ±0.5 N": Excitation(
            duration_s=120.0, sum_amplitude_n=0.6, difference_amplitude_n=0.5
        ),
        "240 s, sum ±0.6 N, difference ±0.5 N": Excitation(
            duration_s=240.0, sum_amplitude_n=0.6, difference_amplitude_n=0.5
        ),
        "120 s, sum ±2.0 N, difference ±1.5 N": Excitation(
            duration_s=120.0, sum_amplitude_n=2.0, difference_amplitude_n=1.5
        ),
    }
    print("| vehicle | logs | " + " | ".join(NAMES.values()) + " | fit s |")
    print("| --- | --- |" + " --- |" * (len(NAMES) + 1))
    for vehicle, (factors, seed) in VEHICLES.items():
        true = true_vehicle(config, factors)
        tank = as_run("tank", tank_test(with_seed(true, seed), config))
        for label, plan in plans.items():
            flown = ""
            if plan is None:
                runs = [tank]
            else:
                samples = excitation(with_seed(true, seed + 100), config, replace(plan, seed=seed))
                depth = np.array([s.true_depth_m for s in samples])
                pitch = np.degrees([s.true_pitch_rad for s in samples])
                flown = (
                    f" (depth {depth.min():.2f}–{depth.max():.2f} m, "
                    f"pitch ±{abs(pitch).max():.0f}°)"
                )
                runs = [as_run("excitation", samples)]
            print(f"| {vehicle} | {label}{flown} | {widths(runs, config, true)} |", flush=True)
        both = [
            tank,
            as_run(
                "excitation", excitation(with_seed(true, seed + 100), config, Excitation(seed=seed))
            ),
        ]
        print(f"| {vehicle} | tank test + 240 s | {widths(both, config, true)} |", flush=True)


def goals_study(config: VehicleConfig) -> None:
    """The cases of tests/unit/test_identify.py: error (and 95 % half-width) of each parameter."""
    print("| vehicle | " + " | ".join(NAMES.values()) + " | all inside 95 % | fit s |")
    print("| --- |" + " --- |" * (len(NAMES) + 2))
    for vehicle, (factors, seed) in VEHICLES.items():
        true = true_vehicle(config, factors)
        runs = [
            as_run("tank", tank_test(with_seed(true, 1000 * seed), config)),
            as_run("identify", identify_mission(with_seed(true, 1000 * seed + 1), config)),
        ]
        result = fit(runs, config)
        c = BodyCoefficients.of(true.vehicle)
        want = truth(true) | {"pitch_drag_n_m_s2": c.pitch_drag_n_m_s2}
        cells, inside = [], True
        for key in NAMES:
            e = result.estimates[key]
            inside &= e.low <= want[key] <= e.high
            if key == "buoyancy_surplus_n":
                cells.append(f"{e.value - want[key]:+.3f} N (±{1.96 * e.std:.3f})")
            else:
                error = 100 * (e.value - want[key]) / want[key]
                cells.append(f"{error:+.2f} % (±{100 * 1.96 * e.std / want[key]:.2f})")
        print(
            f"| {vehicle} | " + " | ".join(cells) + f" | {'yes' if inside else 'NO'} | "
            f"{result.seconds:.1f} |",
            flush=True,
        )


def coverage_study(config: VehicleConfig, seeds: int) -> None:
    inside = total = 0
    worst = 0.0
    times = []
    for vehicle, (factors, _) in VEHICLES.items():
        true = true_vehicle(config, factors)
        want = truth(true)
        for seed in range(1, seeds + 1):
            runs = [
                as_run("tank", tank_test(with_seed(true, 1000 * seed), config)),
                as_run("identify", identify_mission(with_seed(true, 1000 * seed + 1), config)),
            ]
            result = fit(runs, config)
            times.append(result.seconds)
            for key, value in want.items():
                e = result.estimates[key]
                total += 1
                inside += e.low <= value <= e.high
                worst = max(worst, abs(e.value - value) / e.std)
            print(f"{vehicle} seed {seed}: {inside}/{total} inside so far", flush=True)
    print(
        f"{inside} of {total} true values inside their 95 % intervals "
        f"({100 * inside / total:.1f} %); largest error {worst:.2f} standard deviations; "
        f"fit {np.median(times):.1f} s median, {max(times):.1f} s longest"
    )


def manoeuvre_study(config: VehicleConfig) -> None:
    """What the shipped identification mission flies on each vehicle (the shipped one too)."""
    print(
        "| vehicle | mission s | steps s | guarded s | depth while stepping | pitch | sum "
        "| difference |"
    )
    print("| --- |" + " --- |" * 7)
    vehicles = {"shipped": ({}, 1), **VEHICLES}
    for vehicle, (factors, seed) in vehicles.items():
        true = true_vehicle(config, factors)
        rows = identify_mission(with_seed(true, 1000 * seed + 1), config)
        h = config.controller.sample_time_s
        stepped = [i for i, r in enumerate(rows) if r.solver_status == "excitation"]
        span = rows[stepped[0] : stepped[-1] + 1]
        depth = np.array([r.true_depth_m for r in span])
        pitch = np.degrees([r.true_pitch_rad for r in span])
        u = np.array([(r.u_front_n, r.u_rear_n) for r in span if r.solver_status == "excitation"])
        total, difference = u.sum(axis=1), u[:, 1] - u[:, 0]
        print(
            f"| {vehicle} | {len(rows) * h:.0f} | {len(u) * h:.0f} | "
            f"{(len(span) - len(u)) * h:.0f} | {depth.min():.2f}–{depth.max():.2f} m | "
            f"±{abs(pitch).max():.0f}° | {total.min():.2f}–{total.max():.2f} N | "
            f"{difference.min():+.2f}–{difference.max():+.2f} N |",
            flush=True,
        )


def closing_study(config: VehicleConfig, tunings: list[str]) -> None:
    """The closing study: the tank test on each test vehicle under the MPC designed on each of
    :func:`designs`, one noise seed (the tests' + 2)."""
    print(
        "| vehicle | tuning | designed on | overshoot m (1 m / 3 m / 2 m) | settle Σ s "
        "| hold err mm | rms Δu N | failsafe |"
    )
    print("| --- |" + " --- |" * 7)
    for vehicle, (factors, seed) in VEHICLES.items():
        true = true_vehicle(config, factors)
        for label, design in designs(config, true, seed).items():
            for tuning in tunings:
                tuned = replace(design, controller=replace(design.controller, tuning=tuning))
                m = tank_metrics(true, tuned, 1000 * seed + 2)
                overshoot = " / ".join(f"{m[f'overshoot_m_{i}']:.3f}" for i in range(3))
                print(
                    f"| {vehicle} | {tuning} | {label} | {overshoot} | {m['settle_total_s']:.1f} "
                    f"| {1000 * m['ss_error_max_m']:.0f} | {m['rms_du_n']:.3f} "
                    f"| {'DISTURBANCE' if m['failsafe'] else '—'} |",
                    flush=True,
                )


def main() -> int:
    config = load_config(CONFIG_PATH)
    started = time.perf_counter()
    if sys.argv[1:2] == ["excitation"]:
        excitation_study(config)
    elif sys.argv[1:2] == ["goals"]:
        goals_study(config)
    elif sys.argv[1:2] == ["closing"]:
        closing_study(config, sys.argv[2:] or [config.controller.tuning])
    elif sys.argv[1:2] == ["manoeuvre"]:
        manoeuvre_study(config)
    elif sys.argv[1:2] == ["coverage"]:
        coverage_study(config, int(sys.argv[2]) if len(sys.argv) > 2 else 10)
    else:
        print(__doc__)
        return 2
    print(f"({time.perf_counter() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
