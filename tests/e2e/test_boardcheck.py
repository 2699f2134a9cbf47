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
    SKIP,
    Expectations,
    Recording,
    check,
)
from autopilot_tools.processes import Process, running_sitl, sitl_args
from tests.support import ROOT
from tests.support.nullmodem import BAUD, SITL_READY, Cable

PHASES = ("--idle-s", "0.5", "--commanded-s", "2.0", "--reverse-s", "1.5", "--silent-s", "2.0")
RULES = 17
MACHINE_TIMED = {"jitter"}
"""Arrival jitter on the checker's clock is the test machine's scheduling as much as the board's:
with a real-time SITL on a loaded shared machine its p99 passes 0.3 h. The rule is judged on
recordings here (:func:`test_the_rules_on_recordings`); against a process it is reported, and
only a fault that breaks it is asserted on."""
CHECK_TIMEOUT_S = 60.0
H = 0.1
EXPECT = Expectations(sample_period_s=H, command_timeout_s=0.5, max_rpm=2500.0)
LEAK = 0x02
"""MAV_SYS_STATUS_SENSOR_LEAK, in SYS_STATUS's extended bits."""
LEAK_PRESENT = 0x80000000
"""MAV_SYS_STATUS_EXTENSION_USED: the extended bits are in use."""


def run_check(url: str, *extra: str) -> tuple[int, dict[str, dict[str, str]], str]:
    proc = subprocess.run(
        [sys.executable, "-m", "autopilot_tools.boardcheck", url, *PHASES, "--json", *extra],
        capture_output=True,
        text=True,
        timeout=CHECK_TIMEOUT_S,
        cwd=ROOT,
        check=False,
    )
    verdicts = {}
    for line in proc.stdout.splitlines():
        v = json.loads(line)
        verdicts[v["rule"]] = v
    return proc.returncode, verdicts, proc.stderr


def test_the_sitl_board_conforms(tmp_path: Path) -> None:
    with running_sitl(tmp_path, lockstep=False) as (_, port):
        code, verdicts, stderr = run_check(f"udpout:127.0.0.1:{port}")
    failed = {k: v for k, v in verdicts.items() if v["status"] == FAIL and k not in MACHINE_TIMED}
    assert not failed, (failed, stderr)
    assert code == (1 if verdicts["jitter"]["status"] == FAIL else 0), "exit status 0: conforms"
    judged = {k for k, v in verdicts.items() if v["status"] != SKIP}
    assert judged == set(verdicts) - {"drop-weight"}, "every rule judged"
    assert verdicts["drop-weight"]["status"] == SKIP, "one-way: checked by hand, never faked"
    assert len(verdicts) == RULES


@pytest.mark.parametrize(
    ("sitl", "rule"),
    [
        (("--fault", "slow-rate"), "sample-rate"),
        (("--rate-hz", "20"), "sample-rate"),
        (("--fault", "frozen-timestamp"), "timestamps"),
        (("--fault", "no-esc-timeout"), "esc-timeout"),
        (("--fault", "stuck-pressure@1"), "alive"),
        (("--fault", "stuck-attitude@1"), "alive"),
        (("--fault", "no-battery"), "battery"),
        (("--fault", "no-leak-report"), "leak"),
        (("--fault", "leak@1"), "leak"),
        (("--fault", "no-hull-report"), "hull"),
        (("--fault", "thruster-stall-front"), "command-followed"),
        (("--fault", "thruster-reversed-rear"), "reverse-followed"),
    ],
)
def test_a_faulty_board_breaks_the_rule(tmp_path: Path, sitl: tuple[str, ...], rule: str) -> None:
    with running_sitl(tmp_path, *sitl, lockstep=False) as (_, port):
        code, verdicts, stderr = run_check(f"udpout:127.0.0.1:{port}")
    assert code == 1, stderr
    assert verdicts[rule]["status"] == FAIL, verdicts[rule]


def test_without_spinning_the_command_rules_are_skipped(tmp_path: Path) -> None:
    with running_sitl(tmp_path, lockstep=False) as (_, port):
        _, verdicts, stderr = run_check(f"udpout:127.0.0.1:{port}", "--rpm", "0")
    failed = {k: v for k, v in verdicts.items() if v["status"] == FAIL and k not in MACHINE_TIMED}
    assert not failed, (failed, stderr)
    skipped = {k for k, v in verdicts.items() if v["status"] == SKIP}
    assert skipped == {
        "command-followed",
        "reverse-followed",
        "answer-latency",
        "esc-timeout",
        "drop-weight",
    }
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
    # Arrival jitter here is the rig's too: the null modem is a Python process relaying between
    # two pseudo-terminals on a shared machine (tens of ms under load).
    failed = {k: v for k, v in verdicts.items() if v["status"] == FAIL and k not in MACHINE_TIMED}
    assert not failed, (failed, stderr)
    assert len(verdicts) == RULES and code in (0, 1)


def test_silence_and_bad_input() -> None:
    # Nothing listens on this port: no samples at all, a broken board, not a crash.
    code, verdicts, _ = run_check("udpout:127.0.0.1:9")
    assert code == 1 and verdicts["sample-rate"]["status"] == FAIL
    bad = subprocess.run(
        [sys.executable, "-m", "autopilot_tools.boardcheck", "udp:nowhere"],
        capture_output=True,
        text=True,
        timeout=CHECK_TIMEOUT_S,
        cwd=ROOT,
        check=False,
    )
    assert bad.returncode == 2 and "bad link URL" in bad.stderr


def recording(samples: int = 60, stamp_step_ms: int = 100) -> Recording:
    """A board that does everything right: 10 Hz, stamps in step, ESC following both ways and
    timing out, health reported with every sample."""
    rec = Recording(test_rpm=800.0, started_s=0.0)
    rpm = 0.0
    for k in range(samples):
        t = 0.05 + k * H
        t_ms = k * stamp_step_ms
        target = 800.0 if 10 <= k < 25 else -800.0 if 25 <= k < 40 else 0.0
        if k < 40:
            rpm += 0.5 * (target - rpm)
        elif k >= 47:
            rpm *= 0.3
        rec.attitude.append((t, t_ms, 0.001 * (k % 7), 0.0001 * (k % 5)))
        rec.esc.append((t, t_ms * 1000, rpm, rpm))
        rec.hull.append((t, t_ms, 1013.0 + 0.01 * (k % 3), 2000 + k % 4))
        rec.battery.append((t, 26.5 - 0.001 * k, 2.3 + 0.01 * (k % 3)))
        rec.sys_status.append((t, LEAK_PRESENT, LEAK, LEAK, LEAK))
        rec.pressure.append((t, t_ms, 1013.25 + 0.01 * (k % 3), 1500))
        if k < 40:
            sent = t + 0.001
            rec.commands.append((sent, target, target))
            if k == 10:
                rec.step_s = sent - H  # the step goes out one sample before it shows
            if k == 25:
                rec.reverse_s = sent - H
    rec.heartbeats = [0.5 + i for i in range(6)]
    rec.stopped_commanding_s = rec.commands[-1][0]
    rec.ended_s = 0.05 + samples * H
    return rec


def test_the_rules_on_recordings() -> None:
    verdicts = check(recording(), EXPECT)
    assert all(v.status == PASS for v in verdicts if v.rule != "drop-weight"), verdicts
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
    jittery = recording()
    jittery.pressure = [
        (t + (0.04 if k % 3 == 0 else 0.0), ms, p, c)
        for k, (t, ms, p, c) in enumerate(jittery.pressure)
    ]
    assert {v.rule: v for v in check(jittery, EXPECT)}["jitter"].status == FAIL, "40 ms late"
    early = recording()
    last = early.commands[-1][0]
    early.esc = [(t, us, *((0.0, 0.0) if t > last else (a, b))) for t, us, a, b in early.esc]
    assert {v.rule: v for v in check(early, EXPECT)}["esc-timeout"].status == FAIL, (
        "a board that stops on the first missed command"
    )


def test_the_health_rules_on_recordings() -> None:
    def rule(rec: Recording, name: str) -> str:
        return {v.rule: v for v in check(rec, EXPECT)}[name].status

    millivolts = recording()
    millivolts.battery = [(t, 1000.0 * v, a) for t, v, a in millivolts.battery]
    assert rule(millivolts, "battery") == FAIL
    unmeasured = recording()
    unmeasured.battery = [(t, v, -0.01) for t, v, _ in unmeasured.battery]
    assert rule(unmeasured, "battery") == FAIL, "current_battery -1: not measured"
    sparse = recording()
    sparse.battery = sparse.battery[::20]  # once every 2 s
    assert rule(sparse, "battery") == FAIL
    once_a_second = recording()
    once_a_second.battery = once_a_second.battery[::10]
    assert rule(once_a_second, "battery") == PASS
    stopped = recording()
    stopped.sys_status = stopped.sys_status[:30]
    assert rule(stopped, "leak") == FAIL, "a detector report that stops"
    no_extension = recording()
    no_extension.sys_status = [(t, 0, LEAK, LEAK, LEAK) for t, *_ in no_extension.sys_status]
    assert rule(no_extension, "leak") == FAIL, "extended bits without the flag that says so"
    disabled = recording()
    disabled.sys_status = [(t, LEAK_PRESENT, LEAK, 0, LEAK) for t, *_ in disabled.sys_status]
    assert rule(disabled, "leak") == FAIL
    pascals = recording()
    pascals.hull = [(t, ms, 100.0 * p, c) for t, ms, p, c in pascals.hull]
    assert rule(pascals, "hull") == FAIL


def test_the_rate_rule_fails_a_board_too_fast_as_well_as_too_slow() -> None:
    def rate(rec: Recording) -> str:
        return {v.rule: v for v in check(rec, EXPECT)}["sample-rate"].status

    assert rate(recording()) == PASS
    for factor in (0.5, 0.9, 1.1, 2.0):  # the board's rate over 1/h: arrivals 1/factor apart
        rec = recording()
        rec.pressure = [(t / factor, ms, p, c) for t, ms, p, c in rec.pressure]
        rec.attitude = [(t / factor, ms, p, q) for t, ms, p, q in rec.attitude]
        rec.esc = [(t / factor, us, a, b) for t, us, a, b in rec.esc]
        assert rate(rec) == FAIL, factor
