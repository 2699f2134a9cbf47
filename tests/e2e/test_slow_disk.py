"""A slow state directory never holds up the control samples.

The daemon runs with every fsync() delayed (a small LD_PRELOAD shim, built here with the
machine's C compiler, so the daemon's own code is untouched) against the SITL board in real
time. While a mission upload is written, each board sample must still be answered before the
next one is due, which is what the board counts (sitl/board.py, CommandTiming).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.processes import stop_cleanly
from tests.support import ROOT
from tests.support.flight import flight

SLOW_FSYNC_S = 1.5
"""A slow disk: 1.5 s per fsync."""
SHIM = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdlib.h>
#include <time.h>

static void slow(void) {
    const char *text = getenv("SLOW_FSYNC_S");
    double s = text ? atof(text) : 0.0;
    struct timespec pause = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    nanosleep(&pause, NULL);
}

int fsync(int fd) {
    static int (*real)(int);
    if (!real) real = (int (*)(int))dlsym(RTLD_NEXT, "fsync");
    slow();
    return real(fd);
}

int fdatasync(int fd) {
    static int (*real)(int);
    if (!real) real = (int (*)(int))dlsym(RTLD_NEXT, "fdatasync");
    slow();
    return real(fd);
}
"""
UNANSWERED = re.compile(r"(\d+) unanswered")


@pytest.fixture(scope="module")
def slow_fsync(tmp_path_factory: pytest.TempPathFactory) -> Path:
    compiler = shutil.which("cc") or shutil.which("gcc")
    assert compiler is not None, "this test builds its fsync shim with the C compiler"
    where = tmp_path_factory.mktemp("shim")
    source = where / "slow_fsync.c"
    source.write_text(SHIM)
    library = where / "libslowfsync.so"
    subprocess.run(
        [compiler, "-shared", "-fPIC", "-O1", "-o", str(library), str(source), "-ldl"],
        check=True,
        capture_output=True,
    )
    return library


def test_an_upload_on_a_slow_disk_leaves_no_board_sample_unanswered(
    tmp_path: Path, slow_fsync: Path
) -> None:
    items = load_mission(ROOT / "configs" / "missions" / "tank_test.yaml")
    env = {"LD_PRELOAD": str(slow_fsync), "SLOW_FSYNC_S": str(SLOW_FSYNC_S)}
    with flight(tmp_path, lockstep=False, daemon_env=env) as f:
        gcs = f.gcs
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        started = time.monotonic()
        assert gcs.upload(items) == MAV_MISSION_ACCEPTED
        took_s = time.monotonic() - started
        # The file and its directory are each fsynced: the ACK waits for both.
        assert took_s >= 2 * SLOW_FSYNC_S, f"the upload took {took_s:.2f} s: no slow disk?"
        assert gcs.download() == items
        assert gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        stop_cleanly(f.sitl)  # the board first: its count must end while the daemon answers
        stop_cleanly(f.daemon)
    counts = UNANSWERED.findall(f.sitl.log())
    assert counts, f"the board printed no command timing; log:\n{f.sitl.log()}"
    assert int(counts[-1]) == 0, f.sitl.log()[-2000:]
    assert "stalled" not in f.daemon.log()
