"""What a benchmark figure depends on besides the code: the machine, its load, and a calibration.

A figure alone says little: the same step measures several times slower on a slower machine or
a busier one. Three things go beside every run so that a reader can tell code from machine:

* the machine (CPU model, cores, OS and kernel, Python, library versions, which path the
  drag-aware kernels take) and the code (``git describe`` in a checkout, else the version);
* its load: the load average, how busy the CPUs were over the run (and how much of that was
  this bench, and time the hypervisor stole), and the busiest other processes, from ``/proc``;
* a calibration: a fixed pure-Python loop and a fixed numpy kernel, each timed a few times.
  Their ratio between two machines is the factor to expect in code that is interpreter and
  numpy-call bound, as the controller step is.

Linux's ``/proc`` supplies the load figures; elsewhere they are reported as unknown.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

import autopilot_tools
from autopilot.core.control.drag_aware import kernels

VERSIONED = ("numpy", "scipy", "osqp", "daqp", "cvxpy", "do-mpc", "casadi", "pymavlink")
"""The libraries whose speed the figures include."""
DISTRIBUTION = "delphin-autopilot"
PROC = Path("/proc")
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
BUSIEST_SHOWN = 5
"""Other processes listed by CPU share over the run, those of at least BUSIEST_SHARE."""
BUSIEST_SHARE = 0.01
"""Of one core."""

PYTHON_LOOP_ITERATIONS = 10_000_000
"""The pure-Python calibration: ``total += i % 7`` this many times (interpreter speed)."""
NUMPY_PRODUCTS = 100_000
NUMPY_SHAPE = (64, 16)
"""The numpy calibration: this many products of a matrix of this shape with a vector. Arrays
the size of the MPC's QP, where numpy's cost per call dominates, as in the controller step."""
CALIBRATION_REPEATS = 5
QUICK_CALIBRATION_REPEATS = 3


def python_loop(iterations: int = PYTHON_LOOP_ITERATIONS) -> int:
    """The pure-Python calibration kernel."""
    total = 0
    for i in range(iterations):
        total += i % 7
    return total


def numpy_kernel(products: int = NUMPY_PRODUCTS) -> float:
    """The numpy calibration kernel."""
    rng = np.random.default_rng(0)
    matrix = rng.standard_normal(NUMPY_SHAPE)
    vector = rng.standard_normal(NUMPY_SHAPE[1])
    out = np.empty(NUMPY_SHAPE[0])
    for _ in range(products):
        np.matmul(matrix, vector, out=out)
    return float(out[0])


@dataclass(frozen=True)
class Timing:
    best_s: float
    median_s: float
    repeats: int


def _time(kernel: Callable[[], object], repeats: int) -> Timing:
    seconds = []
    for _ in range(repeats):
        started = time.perf_counter()
        kernel()
        seconds.append(time.perf_counter() - started)
    return Timing(min(seconds), statistics.median(seconds), repeats)


def calibrate(repeats: int = CALIBRATION_REPEATS) -> dict[str, Timing]:
    """Both calibration kernels, each timed ``repeats`` times."""
    return {"python_loop": _time(python_loop, repeats), "numpy": _time(numpy_kernel, repeats)}


def calibration_fields(calibration: dict[str, Timing]) -> dict[str, object]:
    fields: dict[str, object] = {}
    for name, timing in calibration.items():
        fields[f"calib_{name}_best_s"] = timing.best_s
        fields[f"calib_{name}_median_s"] = timing.median_s
    return fields


def _read(path: Path) -> str | None:
    try:
        return path.read_text()
    except OSError:
        return None


def cpu_model() -> str:
    for line in (_read(PROC / "cpuinfo") or "").splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def os_name() -> str:
    for line in (_read(Path("/etc/os-release")) or "").splitlines():
        if line.startswith("PRETTY_NAME="):
            return line.split("=", 1)[1].strip().strip('"')
    return platform.system()


def virtual_machine() -> str:
    """Whether the CPU flags say a hypervisor runs this machine (its CPUs may be shared)."""
    info = _read(PROC / "cpuinfo")
    if info is None:
        return "unknown"
    return "yes" if " hypervisor" in info else "no"


def memory_gb() -> float:
    for line in (_read(PROC / "meminfo") or "").splitlines():
        if line.startswith("MemTotal:"):
            return int(line.split()[1]) / 1024.0**2
    return float("nan")


def commit() -> str:
    """``git describe`` of the checkout the tools run from, or the installed version."""
    root = Path(autopilot_tools.__file__).resolve().parent.parent
    if (root / ".git").exists():
        try:
            described = subprocess.run(
                ["git", "-C", str(root), "describe", "--always", "--dirty"],
                capture_output=True,
                text=True,
                check=True,
                timeout=10,
            )
            return described.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    try:
        return f"{DISTRIBUTION}-{metadata.version(DISTRIBUTION)}"
    except metadata.PackageNotFoundError:
        return "unknown"


def versions() -> dict[str, str]:
    found = {}
    for package in VERSIONED:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = "absent"
    return found


@dataclass(frozen=True)
class Machine:
    """The machine and the code a run measured."""

    cpu: str
    cores: int
    virtual: str
    memory_gb: float
    os: str
    kernel: str
    python: str
    """The interpreter's version; ``implementation`` says which (CPython, PyPy)."""
    implementation: str
    kernels: str
    """Which path the drag-aware kernels take: compiled or Python."""
    commit: str
    versions: dict[str, str]

    def fields(self) -> dict[str, object]:
        """The fields of the ``BENCH machine`` line."""
        fields: dict[str, object] = {
            "cpu": f'"{self.cpu}"',
            "cores": self.cores,
            "os": f'"{self.os}"',
            "kernel": self.kernel,
            "virtual": self.virtual,
            "python": self.python,
            "kernels": self.kernels,
            "commit": self.commit,
        }
        fields.update({p.replace("-", "_"): v for p, v in self.versions.items()})
        return fields


def machine() -> Machine:
    return Machine(
        cpu=cpu_model(),
        cores=os.cpu_count() or 1,
        virtual=virtual_machine(),
        memory_gb=memory_gb(),
        os=os_name(),
        kernel=platform.release(),
        python=platform.python_version(),
        implementation=platform.python_implementation(),
        kernels=kernels.IMPLEMENTATION,
        commit=commit(),
        versions=versions(),
    )


@dataclass(frozen=True)
class Process:
    comm: str
    started: int
    """Start time in clock ticks after boot: with the pid, names one process."""
    cpu_ticks: int


@dataclass(frozen=True)
class LoadSnapshot:
    """The machine's counters at one moment."""

    monotonic_s: float
    loadavg: tuple[float, float, float]
    cpu_ticks: tuple[int, ...] | None
    """The first line of /proc/stat: user nice system idle iowait irq softirq steal ..."""
    processes: dict[int, Process]
    own_cpu_s: float
    """This process's CPU time and that of its children it has waited for."""


def _processes() -> dict[int, Process]:
    found: dict[int, Process] = {}
    if not PROC.is_dir():
        return found
    for entry in PROC.iterdir():
        if not entry.name.isdigit():
            continue
        stat = _read(entry / "stat")
        if stat is None:
            continue  # gone since the listing, or not ours to read
        comm = stat[stat.find("(") + 1 : stat.rfind(")")]
        rest = stat[stat.rfind(")") + 2 :].split()
        # proc(5)'s fields 14 and 15 (utime, stime) and 22 (starttime); ``rest`` starts at 3.
        found[int(entry.name)] = Process(comm, int(rest[19]), int(rest[11]) + int(rest[12]))
    return found


def snapshot() -> LoadSnapshot:
    stat = _read(PROC / "stat")
    ticks = tuple(int(v) for v in stat.splitlines()[0].split()[1:]) if stat else None
    times = os.times()
    own = times.user + times.system + times.children_user + times.children_system
    return LoadSnapshot(time.monotonic(), os.getloadavg(), ticks, _processes(), own)


@dataclass(frozen=True)
class Load:
    """The machine's load over a run, from the snapshots at its start and end."""

    loadavg_start: tuple[float, float, float]
    loadavg_end: tuple[float, float, float]
    wall_s: float
    busy_share: float
    """Share of all CPUs' time spent running this machine's processes over the run (NaN
    without /proc/stat)."""
    steal_share: float
    """Share of all CPUs' time the hypervisor gave to other guests."""
    bench_share: float
    """Share of all CPUs' time this bench and the processes it started and waited for used."""
    cores: int
    busiest: tuple[tuple[str, float], ...]
    """Other processes alive at the end by CPU share of one core over the run (name, share)."""
    alive_others: float
    """All other processes alive at the end: their CPU share of one core over the run."""

    def fields(self) -> dict[str, object]:
        return {
            "loadavg_1m_start": self.loadavg_start[0],
            "loadavg_1m_end": self.loadavg_end[0],
            "cpu_busy_share": self.busy_share,
            "cpu_steal_share": self.steal_share,
            "bench_cpu_share": self.bench_share,
        }


IDLE_COLUMNS = (3, 4)
"""idle and iowait in /proc/stat's cpu line."""
STEAL_COLUMN = 7
GUEST_COLUMNS = slice(8, None)
"""guest and guest_nice: already counted in user and nice."""


def load_between(start: LoadSnapshot, end: LoadSnapshot) -> Load:
    wall_s = end.monotonic_s - start.monotonic_s
    busy = steal = float("nan")
    if start.cpu_ticks and end.cpu_ticks:
        delta = [b - a for a, b in zip(start.cpu_ticks, end.cpu_ticks, strict=True)]
        total = sum(delta) - sum(delta[GUEST_COLUMNS])
        if total > 0:
            busy = 1.0 - (sum(delta[c] for c in IDLE_COLUMNS) + delta[STEAL_COLUMN]) / total
            steal = delta[STEAL_COLUMN] / total
    cores = os.cpu_count() or 1
    bench = (end.own_cpu_s - start.own_cpu_s) / (wall_s * cores) if wall_s > 0 else float("nan")
    shares = []
    for pid, process in end.processes.items():
        if pid == os.getpid():
            continue
        before = start.processes.get(pid)
        # A process started during the run spent all its CPU time in it.
        same = before is not None and before.started == process.started
        ticks = process.cpu_ticks - (before.cpu_ticks if before is not None and same else 0)
        shares.append((process.comm, ticks / CLOCK_TICKS / wall_s if wall_s > 0 else 0.0))
    shares.sort(key=lambda s: s[1], reverse=True)
    busiest = tuple(s for s in shares[:BUSIEST_SHOWN] if s[1] >= BUSIEST_SHARE)
    alive = sum(share for _, share in shares)
    return Load(start.loadavg, end.loadavg, wall_s, busy, steal, bench, cores, busiest, alive)
