"""End-to-end benchmarks: the real processes over real UDP.

* ``e2e_lockstep``: the paper's tank test flown over MAVLink with the lockstep SITL and the
  daemon as processes, a pymavlink ground station uploading and starting it; simulated seconds
  per wall second from mission start to MISSION_STATE_COMPLETE (goal: at least
  :data:`~autopilot_tools.bench.goals.E2E_REAL_TIME_GOAL`).
* ``footprint``: the daemon's time from exec to READY=1 (read from a real NOTIFY_SOCKET the
  benchmark binds, as systemd would) and its resident set size while it flies at 10 Hz wall
  clock against the real-time SITL, with its CPU share over the same window.
* ``under_load``: the daemon at 10 Hz wall clock with a datagram flood on its ground-station port
  and a CPU hog on the other core: lateness and missed samples.

Each gives the fields of a ``BENCH …`` line; nothing here is a test.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.resources import config_dir
from autopilot_tools.bench.goals import (
    E2E_REAL_TIME_GOAL,
    FOOTPRINT_CPU_GOAL_PERCENT,
    FOOTPRINT_RSS_GOAL_MB,
)
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.processes import start_daemon, start_sitl, stop

TANK_TEST = config_dir() / "missions" / "tank_test.yaml"
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def lockstep_mission(runs: int = 3) -> dict[str, object]:
    """Simulated seconds per wall second of the tank test over MAVLink, best and median of runs."""
    items = load_mission(TANK_TEST)
    rates, walls, simulated = [], [], []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            sitl, port = start_sitl()
            gcs = GroundStation()
            daemon = start_daemon(port, gcs.port, Path(tmp))
            try:
                gcs.wait_heartbeat(30)
                gcs.wait("HEARTBEAT", 30, lambda m: m.system_status == mavlink2.MAV_STATE_STANDBY)
                gcs.upload(items)
                gcs.arm(True)
                start = gcs.wait("GLOBAL_POSITION_INT", 5)
                started = time.perf_counter()
                gcs.mission_start()
                done = gcs.wait(
                    "MISSION_CURRENT",
                    300,
                    lambda m: m.mission_state == mavlink2.MISSION_STATE_COMPLETE,
                )
                wall = time.perf_counter() - started
                end = gcs.wait("GLOBAL_POSITION_INT", 5)
                if done is None or start is None or end is None:
                    raise RuntimeError("the mission did not complete")
                sim_s = (end.time_boot_ms - start.time_boot_ms) / 1000.0
            finally:
                stop(daemon)
                stop(sitl)
                gcs.close()
        rates.append(sim_s / wall)
        walls.append(wall)
        simulated.append(sim_s)
    order = sorted(range(runs), key=lambda i: rates[i])
    median = order[runs // 2]
    return {
        "runs": runs,
        "sim_s": round(simulated[median], 1),
        "wall_s": round(walls[median], 3),
        "median_sim_per_wall": round(rates[median], 1),
        "best_sim_per_wall": round(max(rates), 1),
        "goal": E2E_REAL_TIME_GOAL,
    }


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def footprint(window_s: float = 30.0) -> dict[str, object]:
    """Start → READY=1, then RSS and CPU share while holding depth at 10 Hz wall clock."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        notify.bind(str(work / "notify.sock"))
        notify.settimeout(30.0)
        sitl, port = start_sitl(lockstep=False)
        gcs = GroundStation()
        launched = time.perf_counter()
        daemon = start_daemon(
            port, gcs.port, work, env={"NOTIFY_SOCKET": str(work / "notify.sock")}
        )
        try:
            ready_s = None
            while ready_s is None:
                if b"READY=1" in notify.recv(4096):
                    ready_s = time.perf_counter() - launched
            gcs.wait_heartbeat(30)
            gcs.wait("HEARTBEAT", 30, lambda m: m.system_status == mavlink2.MAV_STATE_STANDBY)
            gcs.arm(True)
            gcs.set_mode(2)
            gcs.command(mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE, -1.0)
            cpu0, t0 = _cpu_s(daemon.pid), time.perf_counter()
            deadline = t0 + window_s
            peak_rss = 0.0
            while time.perf_counter() < deadline:
                gcs.heartbeat()
                gcs.wait("HEARTBEAT", 1.0)
                peak_rss = max(peak_rss, _rss_mb(daemon.pid))
            cpu_share = (_cpu_s(daemon.pid) - cpu0) / (time.perf_counter() - t0)
        finally:
            stop(daemon)
            stop(sitl)
            gcs.close()
            notify.close()
    return {
        "ready_s": round(ready_s, 3),
        "rss_mb": round(peak_rss, 1),
        "cpu_percent_of_one_core": round(100.0 * cpu_share, 2),
        "window_s": window_s,
        "goal_cpu_percent": FOOTPRINT_CPU_GOAL_PERCENT,
        "goal_rss_mb": FOOTPRINT_RSS_GOAL_MB,
    }


HOG = "while True: pass"


def _pin(pid: int, cpu: int) -> bool:
    try:
        os.sched_setaffinity(pid, {cpu})
    except (AttributeError, OSError):
        return False
    return True


def under_load(seconds: float = 300.0, rate: float = 10_000.0) -> dict[str, object]:
    """Flying depth hold at 10 Hz wall clock, a flood on the GCS port, a CPU hog.

    The daemon (and the SITL, standing in for the board) are pinned to CPU 0; a busy-loop
    process and the flooder, which stands for traffic from elsewhere, to CPU 1 (the "other
    core"). Lateness is what the board sees: the
    wall time from publishing a sample to the command that answers it (the SITL's report);
    missed samples are gaps in the daemon's run log; unanswered samples are those the board had
    to advance without a command.
    """
    from autopilot_tools.bench import flood as bench_flood  # noqa: PLC0415 - only this section needs it

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        sitl, port = start_sitl(lockstep=False, log=work / "sitl.log")
        gcs = GroundStation()
        daemon = start_daemon(port, gcs.port, work, log=work / "daemon.log")
        hog = subprocess.Popen([sys.executable, "-c", HOG])
        # The vehicle computer's core: the daemon (and, here, the SITL standing in for the board).
        # The other core: the CPU hog, and the flooder, which stands for traffic from elsewhere.
        pinned = _pin(daemon.pid, 0) and _pin(sitl.pid, 0) and _pin(hog.pid, 1)
        try:
            gcs.wait_heartbeat(30)
            gcs.wait("HEARTBEAT", 30, lambda m: m.system_status == mavlink2.MAV_STATE_STANDBY)
            gcs.arm(True)
            gcs.set_mode(2)
            gcs.command(mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE, -1.0)
            address = next(iter(gcs.conn.clients))  # the daemon's ground-station socket
            flooder = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "autopilot_tools.bench.flood",
                    "flood",
                    "--target",
                    f"{address[0]}:{address[1]}",
                    "--rate",
                    str(rate),
                    "--seconds",
                    str(seconds),
                    "--sources",
                    "64",
                    "--kind",
                    "param-list",
                ],
                stdout=subprocess.PIPE,
                text=True,
            )
            pinned = _pin(flooder.pid, 1) and pinned
            report = flooder.communicate()[0].strip()
            kernel = bench_flood._kernel_drops(int(address[1]))
        finally:
            hog.kill()
            hog.wait()
            stop(sitl)  # the board first: samples after that are not the daemon's to answer
            stop(daemon)
            gcs.close()
        figures = bench_flood.figures_from_logs("load", report, kernel, work)
    lateness = dict(re.findall(r"(p50|p99|max) ([\d.]+) ms", figures.latency))
    rate_match = re.search(r"\((\d+)/s\)", report)
    return {
        "seconds": seconds,
        "flood_datagrams_per_s": int(rate_match.group(1)) if rate_match else -1,
        "pinned": "yes" if pinned else "no",
        "samples": figures.samples,
        "missed": figures.missed,
        "unanswered": figures.unanswered,
        "lateness_p50_ms": float(lateness.get("p50", "nan")),
        "lateness_p99_ms": float(lateness.get("p99", "nan")),
        "lateness_max_ms": float(lateness.get("max", "nan")),
        "parsed": figures.parsed,
        "dropped": figures.dropped,
        "kernel_drops": figures.kernel_drops,
        "tracebacks": figures.tracebacks,
    }
