"""Shared test support."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

from autopilot_tools.campaigns.runner import execute
from autopilot_tools.campaigns.spec import RunSpec
from autopilot_tools.campaigns.sweep import Row
from tests.support import CONFIG_PATH

TINY = f"""\
config: {CONFIG_PATH}
max_duration_s: 40.0
solver_time_limit_s: 1.0
scenarios:
  dive:
    mission: short.yaml
  dive_lighter:
    mission: short.yaml
    buoyancy_steps: [{{time_s: 12.0, change_n: 3.0}}]
studies:
  - name: paper
    controller: mpc
    tunings: [aggressive, conservative]
    scenarios: [dive, dive_lighter]
  - name: broken
    controller: mpc
    tunings: [aggressive]
    scenarios: [dive]
    grid: {{np: [4], nc: [8]}}
  - name: pid
    controller: pid
    scenarios: [dive]
    grid:
      kp_depth: [20.0]
      ki_depth: [1.0]
      kd_depth: [150.0]
      zone_depth_m: [0.3]
      kp_pitch: [60.0]
      ki_pitch: [5.0]
      kd_pitch: [60.0]
      zone_pitch_rad: [0.05]
      d_filter_s: [1.0]
report:
  scenarios: [dive]
  traces: [dive_lighter]
  compare:
    - {{label: aggressive, study: paper, setting: aggressive}}
    - {{label: conservative, study: paper, setting: conservative}}
    - {{label: PID, study: pid}}
  overlays:
    - {{name: step, scenario: dive_lighter, pairs: [[conservative, aggressive]], start_s: 10.0,
       end_s: 30.0}}
"""


TINY_RUNS = 6
"""2 tunings × 2 scenarios, the broken one, the PID."""


def write_campaign(directory: Path, text: str = TINY, name: str = "tiny.yaml") -> Path:
    """The campaign file and its mission in ``directory``; returns the campaign's path."""
    (directory / "short.yaml").write_text(SHORT_MISSION, encoding="utf-8")
    path = directory / name
    path.write_text(text, encoding="utf-8")
    return path


class Serial:
    """An in-process engine that records which runs it was given."""

    def __init__(self, stop_after: int | None = None) -> None:
        self.keys: list[str] = []
        self.stop_after = stop_after

    def __call__(self, specs: Sequence[RunSpec]) -> Iterator[Row]:
        for spec in specs:
            if self.stop_after is not None and len(self.keys) == self.stop_after:
                raise KeyboardInterrupt
            self.keys.append(spec.key)
            yield execute(spec)


SHORT_MISSION = "setpoints:\n  - {depth_m: 1.0, hold_s: 5.0, band_m: 0.2}\n"
