"""``--state-dir``: an unusable one stops ``autopilot`` with exit 2 naming it; a read-only one is
reported and the service runs.

A file, or a missing directory under a read-only mount, must not give a traceback and exit 1,
which systemd would restart forever. The read-only mount is made in a private mount namespace
(``unshare -m``), where the sandbox allows it.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot_tools.processes import child_env
from tests.support import ROOT

START_TIMEOUT_S = 60.0
WARNING = "cannot be written"


def _autopilot(state_dir: Path, tmp_path: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "autopilot",
        "--state-dir",
        str(state_dir),
        "--log-dir",
        str(tmp_path / "logs"),
        "--vehicle",
        "udpout:127.0.0.1:9",
        "--gcs",
        "udpout:127.0.0.1:9",
    ]


def _run(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        args,
        capture_output=True,
        text=True,
        timeout=START_TIMEOUT_S,
        cwd=ROOT,
        env=child_env(),
        check=False,
    )


def _can_mount_read_only(tmp_path: Path) -> bool:
    if shutil.which("unshare") is None:
        return False
    target = tmp_path / "probe"
    target.mkdir()
    probe = subprocess.run(
        ["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o ro tmpfs {target}"],
        capture_output=True,
        check=False,
    )
    return probe.returncode == 0


def _in_read_only_mount(mount: Path, command: list[str], prepare: str = "") -> list[str]:
    """``command`` in a private mount namespace where ``mount`` is a read-only tmpfs; the shell
    runs ``prepare`` while it is still writable."""
    script = (
        f"mount -t tmpfs tmpfs {mount} && {prepare or 'true'} && "
        f'mount -o remount,ro {mount} && exec "$@"'
    )
    return ["unshare", "-m", "sh", "-c", script, "sh", *command]


@pytest.mark.parametrize("kind", ["a file", "under a file"])
def test_an_unusable_state_dir_exits_2_naming_it(tmp_path: Path, kind: str) -> None:
    blocker = tmp_path / "state"
    blocker.write_text("not a directory\n")
    state_dir = blocker if kind == "a file" else blocker / "sub"
    done = _run(_autopilot(state_dir, tmp_path))
    assert done.returncode == 2, done.stderr
    assert f"--state-dir {state_dir}:" in done.stderr
    assert "not a directory" in done.stderr.lower()
    assert "Traceback" not in done.stderr


def test_a_missing_state_dir_under_a_read_only_mount_exits_2(tmp_path: Path) -> None:
    if not _can_mount_read_only(tmp_path):
        pytest.skip("no private mount namespace here (unshare -m and mount need privileges)")
    mount = tmp_path / "ro"
    mount.mkdir()
    state_dir = mount / "state"
    done = _run(_in_read_only_mount(mount, _autopilot(state_dir, tmp_path)))
    assert done.returncode == 2, done.stderr
    assert f"--state-dir {state_dir}: does not exist and cannot be created" in done.stderr
    assert "Read-only file system" in done.stderr and "Traceback" not in done.stderr


def test_a_read_only_state_dir_is_reported_and_the_service_runs(tmp_path: Path) -> None:
    if not _can_mount_read_only(tmp_path):
        pytest.skip("no private mount namespace here (unshare -m and mount need privileges)")
    mount = tmp_path / "ro"
    mount.mkdir()
    state_dir = mount / "state"
    # With a temporary an interrupted write left, which a read-only directory cannot lose.
    prepare = f"mkdir {state_dir} && echo '{{' > {state_dir}/.mission.json.abc.tmp"
    command = _in_read_only_mount(mount, _autopilot(state_dir, tmp_path), prepare)
    proc = subprocess.Popen(
        command,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=child_env(),
        start_new_session=True,
    )
    try:
        assert proc.stderr is not None
        seen = []
        for line in proc.stderr:
            seen.append(line)
            if "link open" in line:
                break
        text = "".join(seen)
        assert WARNING in text and str(state_dir) in text, text
        assert proc.poll() is None, "still running"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(START_TIMEOUT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
