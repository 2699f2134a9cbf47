"""A row of the bench section "controller": one timed call over a run's samples, as a BENCH line's
fields and as a line of the printed table; and the BENCH line's format, for every section."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.config.control import Tuning


@dataclass(frozen=True)
class Row:
    """One line of the table and one BENCH line."""

    kind: str
    tuning: Tuning
    tuning_name: str
    solver: str
    timed: str
    wall_us: NDArray[np.float64]
    own_us: NDArray[np.float64]
    iterations: NDArray[np.float64]
    max_error_n: float
    active_share: float
    ratio: float
    failed: int
    extra: dict[str, object] = dataclasses.field(default_factory=dict)

    def fields(self) -> dict[str, object]:
        wall, own = self.wall_us, self.own_us
        finite_own = own[np.isfinite(own)]
        values: dict[str, object] = {
            "np": self.tuning.np,
            "nc": self.tuning.nc,
            "r_w": self.tuning.r_w,
            "tuning": self.tuning_name,
            "solver": self.solver,
            "timed": self.timed,
            "steps": len(wall),
            "median_us": float(np.median(wall)),
            "p99_us": float(np.percentile(wall, 99)),
            "max_us": float(np.max(wall)),
            "own_median_us": float(np.median(finite_own)) if finite_own.size else float("nan"),
            "own_p99_us": float(np.percentile(finite_own, 99)) if finite_own.size else float("nan"),
            "iter_median": float(np.median(self.iterations)),
            "max_first_move_error_n": self.max_error_n,
            "active_share": self.active_share,
            "failed": self.failed,
            "ratio_vs_ours": self.ratio,
        }
        values.update(self.extra)
        return values


HEADER = (
    f"{'Np':>4} {'r_w':>4} {'solver':<13} {'timed':<23} {'n':>5} {'median µs':>10} "
    f"{'p99 µs':>9} {'max µs':>8} {'cpu med µs':>10} {'own med µs':>10} {'iter':>5} {'active':>6} "
    f"{'fail':>4} {'max err N':>9} {'× ours':>7} tuning"
)


LEGEND = (
    "loop rows: Controller.step in the closed loop (observer + QP + eq. (3)); other rows: the "
    "same QPs replayed to each solver's timed call",
    "cpu med: this thread's CPU time per step; own med: the solver's own reported time; iter: "
    "median iterations",
    "active: samples with a constraint active at the exact optimum; fail: solves not accepted; "
    "max err: largest |Δu(k) − Δu*(k)| of accepted solves against DAQP solved cold",
    "× ours: median over the OSQP loop row's median on the same samples",
)


def table_line(row: Row) -> str:
    f = row.fields()
    label = ("loop " if row.kind == "controller_step" else "") + str(f["solver"])
    cpu = f"{f['cpu_median_us']:>10.1f}" if "cpu_median_us" in f else f"{'-':>10}"
    return (
        f"{f['np']:>4} {f['r_w']:>4g} {label:<13} {f['timed']!s:<23} {f['steps']:>5} "
        f"{f['median_us']:>10.1f} {f['p99_us']:>9.1f} {f['max_us']:>8.0f} {cpu} "
        f"{f['own_median_us']:>10.1f} {f['iter_median']:>5.0f} {f['active_share']:>6.0%} "
        f"{f['failed']:>4} {f['max_first_move_error_n']:>9.1e} {f['ratio_vs_ours']:>7.1f} "
        f"{f['tuning']}"
    )


def cell(value: object) -> str:
    """A figure as a BENCH line and the page show it: four significant digits, no spaces."""
    return f"{value:.4g}" if isinstance(value, float) else str(value).replace(" ", "_")


def format_bench_line(kind: str, fields: dict[str, object]) -> str:
    parts = " ".join(f"{key}={cell(value)}" for key, value in fields.items())
    return f"BENCH {kind} {parts}"
