"""Fly the envelope's cases (the transit, the vehicle's at-speed test) with the envelope MPC and
the old software's hand-over scheme, over seeds, each as a mission through the vehicle's control
sample in the offline closed loop (:mod:`sitl.flight_loop`); print the figures.

    python -m autopilot_tools.flights --seeds 1-5 --noise 0.01
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Sequence

from autopilot.config import VehicleConfig, load_config
from autopilot.core.control.envelope.controller import EnvelopeController
from autopilot.resources import DEFAULT_CONFIG
from autopilot_tools.handover import HandoverController
from sitl.flight_loop import CASES, Verdict, fly, judge, with_noise

CONTROLLERS = {"envelope": EnvelopeController, "handover": HandoverController}


def verdict(config: VehicleConfig, case: str, controller: str, seed: int) -> Verdict:
    """One run of ``case`` flown by ``controller`` with the noise generator's ``seed``."""
    legs = CASES[case]
    rows = list(fly(config, legs, CONTROLLERS[controller](config), seed=seed))
    return judge(config, legs, rows)


def _seeds(text: str) -> list[int]:
    if "-" in text:
        first, last = text.split("-", 1)
        return list(range(int(first), int(last) + 1))
    return [int(part) for part in text.split(",")]


def table(results: dict[tuple[str, str], list[Verdict]]) -> str:
    """A markdown table: per case and controller, the mean over seeds and the worst seed."""
    lines = [
        "| case | controller | depth RMS m (mean) | peak m (worst) | peak at a speed change m "
        "(worst) | overshoot of a depth change m (worst) | samples out of the band once in "
        "| pitch peak ° (worst) | samples beyond a limit | failed solves | complete |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (case, controller), verdicts in results.items():
        legs = CASES[case]
        speed_legs = [i for i in range(1, len(legs)) if legs[i].depth_m == legs[i - 1].depth_m]
        depth_legs = [i for i in range(len(legs)) if i not in speed_legs]
        at_speed = max(v.leg_peaks_m[i] for v in verdicts for i in speed_legs)
        overshoot = max(v.leg_overshoots_m[i] for v in verdicts for i in depth_legs)
        lines.append(
            f"| {case} | {controller} | {statistics.mean(v.rms_error_m for v in verdicts):.3f} "
            f"| {max(v.peak_error_m for v in verdicts):.3f} | {at_speed:.3f} | {overshoot:.3f} "
            f"| {sum(v.excursions for v in verdicts)} "
            f"| {max(v.peak_pitch_deg for v in verdicts):.1f} "
            f"| {sum(v.beyond_limits for v in verdicts)} "
            f"| {sum(v.failed_solves for v in verdicts)} "
            f"| {sum(v.complete for v in verdicts)}/{len(verdicts)} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(DEFAULT_CONFIG))
    parser.add_argument("--cases", default=",".join(CASES), help="default: %(default)s")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS), help="default: %(default)s")
    parser.add_argument("--seeds", default="1-5", help="default: %(default)s")
    parser.add_argument("--noise", type=float, default=0.01, help="depth noise, m (%(default)s)")
    args = parser.parse_args(argv)
    config = with_noise(load_config(args.config), args.noise)
    results: dict[tuple[str, str], list[Verdict]] = {}
    for case in args.cases.split(","):
        for controller in args.controllers.split(","):
            for seed in _seeds(args.seeds):
                v = verdict(config, case, controller, seed)
                print(f"{case} {controller} seed {seed}: {v}", flush=True)
                results.setdefault((case, controller), []).append(v)
    print(table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
