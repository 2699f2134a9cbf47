"""``autopilot-board-check`` against the real-time SITL board, sound and with injected faults.

Real processes over UDP on 127.0.0.1 ephemeral ports (and one over a pseudo-terminal null
modem): the SITL board passes every rule, and each fault of ``--fault`` breaks the rule that
docs/board.md says it breaks, by name, with exit status 1.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot_tools.boardcheck.rules import (
    FAIL,
    PASS,
    Expectations,
    Recording,
    check,
)
from autopilot_tools.processes import Process, running_sitl, sitl_args
from tests.support import ROOT
from tests.support.nullmodem import BAUD, SITL_READY, Cable

PHASES = ("--idle-s", "0.5", "--commanded-s", "2.0", "--silent-s", "2.0")
CHECK_TIMEOUT_S = 60.0
H = 0.1
EXPECT = Expectations(sample_period_s=H, command_timeout_s=0.5, max_rpm=2500.0)


def run_check(url: str, *extra: str) -> tuple[int, dict[str, dict[str, str]], str]:
    proc = subprocess.run(
        [sys.executable, "-m", "autopilot_tools.boardcheck", url, *PHASES, "--json", *extra],
        capture_output=True, text=True, timeout=CHECK_TIMEOUT_S, cwd=ROOT, check=False,
    )  # fmt: skip
    verdicts = {}
    for line in proc.stdout.splitlines():
        v = json.loads(line)
        verdicts[v["rule"]] = v
    return proc.returncode, verdicts, proc.stderr


def test_the_sitl_board_conforms(tmp_path: Path) -> None:
    with running_sitl(tmp_path, lockstep=False) as (_, port):
        code, verdicts, stderr = run_check(f"udpout:127.0.0.1:{port}")
    failed = {k: v for k, v in verdicts.items() if v["status"] == FAIL}
    assert code == 0 and not failed, (failed, stderr)
    assert {v["status"] for v in verdicts.values()} == {PASS}, "every rule judged"
    assert len(verdicts) == 12


@pytest.mark.parametrize(
    ("fault", "rule"),
    [
        ("slow-rate", "sample-rate"),
        ("frozen-timestamp", "timestamps"),
        ("no-esc-timeout", "esc-timeout"),
        ("stuck-pressure@1", "alive"),
        ("stuck-attitude@1", "alive"),
    ],
)
def test_a_faulty_board_breaks_the_rule(tmp_path: Path, fault: str, rule: str) -> None:
    with running_sitl(tmp_path, "--fault", fault, lockstep=False) as (_, port):
        code, verdicts, stderr = run_check(f"udpout:127.0.0.1:{port}")
    assert code == 1, stderr
    assert verdicts[rule]["status"] == FAIL, verdicts[rule]


def test_without_spinning_the_command_rules_are_skipped(tmp_path: Path) -> None:
    with running_sitl(tmp_path, lockstep=False) as (_, port):
        code, verdicts, _ = run_check(f"udpout:127.0.0.1:{port}", "--rpm", "0")
    assert code == 0
    assert verdicts["esc-timeout"]["status"] == "skip"
    assert verdicts["sample-rate"]["status"] == PASS


def test_a_board_on_a_serial_line_conforms(tmp_path: Path) -> None:
    board, checker = tmp_path / "board-tty", tmp_path / "checker-tty"
    cable = Cable(tmp_path, board, checker)
    cable.plug()
    args = [a for a in sitl_args("--link", f"serial:{board}:{BAUD}") if a != "--lockstep"]
    sitl = Process(args, tmp_path / "sitl.log")
    try:
        assert SITL_READY.search(sitl.read_line()), sitl.log()
        sitl.drain_stdout()
        code, verdicts, stderr = run_check(f"serial:{checker}:{BAUD}")
    finally:
        sitl.stop()
        cable.pull()
    # Arrival jitter here is the rig's: the null modem is a Python process relaying between two
    # pseudo-terminals on a shared machine (tens of ms under load). Every other rule must hold.
    failed = {k: v for k, v in verdicts.items() if v["status"] == FAIL and k != "jitter"}
    assert not failed, (failed, stderr)
    assert len(verdicts) == 12 and code in (0, 1)


def test_silence_and_bad_input() -> None:
    # Nothing listens on this port: no samples at all, a broken board, not a crash.
    code, verdicts, _ = run_check("udpout:127.0.0.1:9")
    assert code == 1 and verdicts["sample-rate"]["status"] == FAIL
    bad = subprocess.run(
        [sys.executable, "-m", "autopilot_tools.boardcheck", "udp:nowhere"],
        capture_output=True, text=True, timeout=CHECK_TIMEOUT_S, cwd=ROOT, check=False,
    )  # fmt: skip
    assert bad.returncode == 2 and "bad link URL" in bad.stderr


def recording(samples: int = 60, stamp_step_ms: int = 100) -> Recording:
    """A board that does everything right: 10 Hz, stamps in step, ESC following, timing out."""
    rec = Recording(test_rpm=800.0, started_s=0.0)
    rpm = 0.0
    for k in range(samples):
        t = 0.05 + k * H
        t_ms = k * stamp_step_ms
        if 10 <= k < 40:
            rpm += 0.5 * (800.0 - rpm)
        elif k >= 47:
            rpm *= 0.3
        rec.attitude.append((t, t_ms, 0.001 * (k % 7), 0.0001 * (k % 5)))
        rec.esc.append((t, t_ms * 1000, rpm, rpm))
        rec.pressure.append((t, t_ms, 1013.25 + 0.01 * (k % 3), 1500))
        if k < 40:
            sent = t + 0.001
            rec.commands.append((sent, 800.0 if k >= 10 else 0.0, 800.0 if k >= 10 else 0.0))
            if k == 10:
                rec.step_s = sent - H  # the step goes out one sample before it shows
    rec.heartbeats = [0.5 + i for i in range(6)]
    rec.stopped_commanding_s = rec.commands[-1][0]
    rec.ended_s = 0.05 + samples * H
    return rec


def test_the_rules_on_recordings() -> None:
    assert all(v.status == PASS for v in check(recording(), EXPECT)), check(recording(), EXPECT)
    by_rule = {v.rule: v for v in check(recording(stamp_step_ms=50), EXPECT)}
    assert by_rule["board-clock"].status == FAIL, "a clock at half speed"
    degrees = recording()
    degrees.attitude = [(t, ms, 57.3 * p, q) for t, ms, p, q in degrees.attitude]
    degrees.attitude[5] = (*degrees.attitude[5][:2], 3.0, 0.0)
    by_rule = {v.rule: v for v in check(degrees, EXPECT)}
    assert by_rule["units"].status == FAIL and "degrees" in by_rule["units"].measured
    pascals = recording()
    pascals.pressure = [(t, ms, 100.0 * p, c) for t, ms, p, c in pascals.pressure]
    assert {v.rule: v for v in check(pascals, EXPECT)}["units"].status == FAIL
    early = recording()
    last = early.commands[-1][0]
    early.esc = [(t, us, *((0.0, 0.0) if t > last else (a, b))) for t, us, a, b in early.esc]
    assert {v.rule: v for v in check(early, EXPECT)}["esc-timeout"].status == FAIL, (
        "a board that stops on the first missed command"
    )
