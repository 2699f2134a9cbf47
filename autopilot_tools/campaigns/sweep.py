"""``autopilot-sitl sweep``: a campaign on every local core or on a Dask cluster, resumable.

    autopilot-sitl sweep CAMPAIGN.yaml [--out DIR] [--workers N] [--scheduler tcp://host:8786]
                                       [--resume] [--retry-failed]

Runs go to a process pool of ``--workers`` processes (default: every core) or, with
``--scheduler``, to an existing Dask distributed cluster, whose workers must have this package
installed. Each finished run is appended to ``DIR/results.csv`` at once, one row per run keyed
by the hash of its parameters (:mod:`autopilot_tools.campaigns.spec`). ``--resume`` skips every key
already in the file, so an interrupted campaign picks up where it stopped; failed runs count as
finished unless ``--retry-failed``. Progress (runs done of total, failures, ETA) goes to stderr; the
summary (:mod:`autopilot_tools.campaigns.report`) is printed and written beside the results
when the runs are done.

Exit status: 0 when every run has a row, 1 when some run failed (an exception: the summary
lists them; a mission that did not complete is a measured outcome, not a failure), 2 for a bad
campaign file or option, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import logging
import math
import multiprocessing
import os
import platform
import signal
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import IO, Any, TypeVar

from autopilot import cli
from autopilot.errors import ConfigError
from autopilot_tools.campaigns import flight, flight_report
from autopilot_tools.campaigns.digest import code_digest
from autopilot_tools.campaigns.results import (
    RESULTS_NAME,
    CampaignError,
    CampaignRun,
    ResultsFile,
    Row,
    columns,
    row_for,
)
from autopilot_tools.campaigns.runner import (
    STATUS_ERROR,
    STATUS_INCOMPLETE,
    execute,
)
from autopilot_tools.campaigns.spec import Campaign, RunSpec, load_campaign

log = logging.getLogger(__name__)

LOCK_NAME = ".sweep.lock"
DEFAULT_OUT_ROOT = Path("runs") / "campaigns"
PROGRESS_INTERVAL_S = 10.0
"""How often a progress line is printed when stderr is not a terminal."""
EXIT_DONE, EXIT_FAILURES, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

Engine = Callable[[Sequence[Any]], Iterator[Row]]
"""Runs (:class:`RunSpec` or :class:`~.flight.FlightRun`) in, their rows out as they finish."""


class Progress:
    """Runs done of total, failures and an ETA from this session's rate, on one line."""

    def __init__(
        self,
        total: int,
        already: int,
        stream: IO[str],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total, self.already = total, already
        self.done = self.failed = self.incomplete = 0
        self.stream, self.clock = stream, clock
        self.started = self.printed = clock()
        self.tty = bool(getattr(stream, "isatty", lambda: False)())

    def line(self) -> str:
        elapsed = self.clock() - self.started
        finished = self.already + self.done
        remaining = self.total - finished
        eta = elapsed / self.done * remaining if self.done else math.nan
        return (
            f"sweep: {finished}/{self.total} runs ({self.done} this session), "
            f"{self.failed} failed, {self.incomplete} incomplete, "
            f"elapsed {_clock(elapsed)}, ETA {_clock(eta)}"
        )

    def update(self, row: Row) -> None:
        self.done += 1
        self.failed += row.get("status") == STATUS_ERROR
        self.incomplete += row.get("status") == STATUS_INCOMPLETE
        now = self.clock()
        last = self.done + self.already == self.total
        if self.tty:
            self.stream.write("\r" + self.line() + ("\n" if last else ""))
        elif last or now - self.printed >= PROGRESS_INTERVAL_S:
            self.stream.write(self.line() + "\n")
            self.printed = now
        self.stream.flush()


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    minutes, secs = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def _infrastructure_error(spec: RunSpec, exc: BaseException) -> Row:
    return {
        "key": spec.key,
        "status": STATUS_ERROR,
        "error": f"worker failed: {type(exc).__name__}: {exc}"[:300],
        "elapsed_s": math.nan,
    }


def local_engine(workers: int, work: Callable[[Any], Row] = execute) -> Engine:
    """A process pool of ``workers`` fresh (spawned) interpreters, each run given to ``work``
    (a closed-loop run's :func:`~.runner.execute`, a flight's :func:`~.flight.execute_flight`)."""

    def run(specs: Sequence[Any]) -> Iterator[Row]:
        context = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context)
        try:
            futures = {pool.submit(work, spec): spec for spec in specs}
            for future in as_completed(futures):
                try:
                    yield future.result()
                except BrokenProcessPool as exc:
                    raise CampaignError(f"the process pool broke: {exc}") from exc
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    return run


def dask_engine(address: str) -> Engine:
    """An existing Dask distributed cluster at ``address`` (its workers run :func:`execute`)."""

    def run(specs: Sequence[RunSpec]) -> Iterator[Row]:
        from distributed import Client  # noqa: PLC0415 - the campaign extra
        from distributed import as_completed as dask_completed  # noqa: PLC0415

        session = uuid.uuid4().hex[:8]
        with Client(address) as client:  # type: ignore[no-untyped-call]
            keys = [f"sweep-{session}-{spec.key}" for spec in specs]
            by_key = dict(zip(keys, specs, strict=True))
            futures = client.map(execute, specs, key=keys, pure=False)
            try:
                for future in dask_completed(futures):  # type: ignore[no-untyped-call]
                    try:
                        yield future.result()
                    except Exception as exc:  # a killed worker; the run itself never raises
                        yield _infrastructure_error(by_key[future.key], exc)
            finally:
                client.cancel(futures)

    return run


@contextlib.contextmanager
def _exclusive(out_dir: Path) -> Iterator[None]:
    """Hold the results directory's lock: two sweeps appending to one file would mix rows."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / LOCK_NAME, "w", encoding="utf-8") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CampaignError(f"another sweep is writing {out_dir}") from None
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def run_campaign(
    campaign: Campaign,
    out_dir: Path,
    engine: Engine,
    engine_name: str,
    resume: bool = False,
    retry_failed: bool = False,
    stream: IO[str] | None = None,
) -> CampaignRun:
    """Run every run of the campaign that has no row yet; rows are appended as they finish.

    Progress goes to ``stream`` (default: stderr).
    """
    with _exclusive(out_dir):
        return _run_locked(campaign, out_dir, engine, engine_name, resume, retry_failed, stream)


def _run_locked(
    campaign: Campaign,
    out_dir: Path,
    engine: Engine,
    engine_name: str,
    resume: bool,
    retry_failed: bool,
    stream: IO[str] | None,
) -> CampaignRun:
    results = ResultsFile(out_dir / RESULTS_NAME, columns(campaign))
    done: dict[str, Row] = {}
    if results.path.exists():
        if not resume:
            raise CampaignError(
                f"{results.path} exists: pass --resume to continue it, or choose another --out"
            )
        done = results.read()
        if retry_failed:
            done = {k: r for k, r in done.items() if r["status"] != STATUS_ERROR}
        results.rewrite(done.values())  # new header, and no partial or retried lines
    unique = campaign.unique_runs
    keys = {spec.key for spec in unique}
    already = sum(1 for key in done if key in keys)
    todo = [spec for spec in unique if spec.key not in done]
    by_key = {spec.key: spec for spec in todo}
    log.info("campaign %s: %d runs, %d to do", campaign.path, len(unique), len(todo))
    progress = Progress(len(unique), already, stream if stream is not None else sys.stderr)
    started = time.perf_counter()
    with results:
        code = code_digest()
        for result in engine(todo) if todo else iter(()):
            if result.get("code") not in ("", code):
                raise CampaignError(
                    f"a worker runs other code ({result['code']}, here {code}): install the "
                    "same version of this package on every worker"
                )
            row = row_for(by_key[result["key"]], result)
            results.append(row)
            done[row["key"]] = row
            progress.update(row)
    return CampaignRun(
        done,
        progress.done,
        progress.failed,
        progress.incomplete,
        time.perf_counter() - started,
        engine_name,
    )


def machine() -> str:
    """The machine a campaign ran on, for the summary."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as stream:
            names = [
                line.split(":", 1)[1].strip() for line in stream if line.startswith("model name")
            ]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return (
        f"{platform.system()} {platform.machine()}, {cpu}, {os.cpu_count()} logical cores, "
        f"Python {platform.python_version()}"
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("campaign", metavar="CAMPAIGN.yaml", help="campaign file")
    parser.add_argument("--out", help="results directory (default: runs/campaigns/<name>)")
    parser.add_argument(
        "--workers",
        type=int,
        help=f"local worker processes (default: every core, {os.cpu_count()} here)",
    )
    parser.add_argument(
        "--scheduler", metavar="tcp://host:8786", help="run on this Dask distributed cluster"
    )
    parser.add_argument("--resume", action="store_true", help="continue a campaign in --out")
    parser.add_argument(
        "--retry-failed", action="store_true", help="with --resume: run failed runs again"
    )


def _fail(message: object) -> int:
    print(f"autopilot-sitl sweep: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run_flights(
    campaign: flight.FlightCampaign,
    out_dir: Path,
    engine: Engine,
    resume: bool = False,
    retry_failed: bool = False,
    stream: IO[str] | None = None,
) -> tuple[dict[str, Row], int]:
    """Every flight of the campaign that has no row yet, appended as it finishes; every row, and
    how many runs this session flew."""
    with _exclusive(out_dir):
        results = ResultsFile(out_dir / RESULTS_NAME, flight.COLUMNS)
        done: dict[str, Row] = {}
        if results.path.exists():
            if not resume:
                raise CampaignError(
                    f"{results.path} exists: pass --resume to continue it, or choose another --out"
                )
            done = results.read()
            if retry_failed:
                done = {k: r for k, r in done.items() if r["status"] != STATUS_ERROR}
            results.rewrite(done.values())
        todo = [run for run in campaign.runs if run.key not in done]
        by_key = {run.key: run for run in todo}
        already = len(campaign.runs) - len(todo)
        progress = Progress(len(campaign.runs), already, stream if stream else sys.stderr)
        with results:
            for result in engine(todo) if todo else iter(()):
                row = flight.row_for(by_key[result["key"]], result)
                results.append(row)
                done[row["key"]] = row
                progress.update(row)
    return done, len(todo)


T = TypeVar("T")


def _interruptible(out: Path, run: Callable[[], T]) -> T | int:
    """``run``'s result, or the exit status when it is interrupted (Ctrl-C, or SIGTERM from kill
    or systemd, which clean up alike: pool shut down, rows kept) or fails."""
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return run()
    except KeyboardInterrupt:
        print(
            f"\nautopilot-sitl sweep: interrupted; finished runs are in {out / RESULTS_NAME}, "
            "run again with --resume to continue",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except (CampaignError, OSError) as exc:
        return _fail(exc)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _sweep_flights(args: argparse.Namespace) -> int:
    """``sweep`` of a flight campaign (:mod:`autopilot_tools.campaigns.flight`)."""
    try:
        campaign = flight.load_flight_campaign(args.campaign)
    except ConfigError as exc:
        return _fail(exc)
    if args.scheduler is not None:
        return _fail("a flight campaign runs on the local pool (--workers), not on --scheduler")
    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers must be at least 1, got {args.workers}")
    out = Path(args.out) if args.out else DEFAULT_OUT_ROOT / Path(args.campaign).stem
    workers = args.workers or os.cpu_count() or 1
    started = time.perf_counter()
    engine = local_engine(workers, flight.execute_flight)
    flights = _interruptible(
        out, lambda: run_flights(campaign, out, engine, args.resume, args.retry_failed)
    )
    if isinstance(flights, int):
        return flights
    rows, flown = flights
    wall = time.perf_counter() - started
    worker_s = sum(float(r["elapsed_s"] or 0.0) for r in rows.values())
    text = flight_report.summary(campaign, rows) + (
        f"\nThis session flew {flown} runs in {_clock(wall)} wall time on {workers} local worker "
        f"processes; all rows: {worker_s:.0f} s of worker time; {machine()}.\n"
    )
    (out / "summary.md").write_text(text, encoding="utf-8")
    print(text, end="")
    print(
        f"autopilot-sitl sweep: wrote {out / RESULTS_NAME}, {out / 'summary.md'}", file=sys.stderr
    )
    statuses = [rows[run.key]["status"] for run in campaign.runs]
    return EXIT_FAILURES if STATUS_ERROR in statuses else EXIT_DONE


def sweep(args: argparse.Namespace) -> int:
    """The ``sweep`` subcommand."""
    if flight.is_flight_campaign(args.campaign):
        return _sweep_flights(args)
    needs = [("matplotlib", "a campaign's report (its figures)")]
    if args.scheduler is not None:
        needs.append(("distributed", "--scheduler"))
    for module, what in needs:
        if missing := cli.missing_extra(module, "campaign", what):
            return _fail(missing)
    try:
        campaign = load_campaign(args.campaign)
    except ConfigError as exc:
        return _fail(exc)
    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers must be at least 1, got {args.workers}")
    if args.scheduler is not None and args.workers is not None:
        return _fail("--workers is for the local pool; a Dask cluster has its own workers")
    out = Path(args.out) if args.out else DEFAULT_OUT_ROOT / Path(args.campaign).stem
    if args.scheduler is not None:
        engine, name = dask_engine(args.scheduler), f"Dask cluster at {args.scheduler}"
    else:
        workers = args.workers or os.cpu_count() or 1
        engine, name = local_engine(workers), f"{workers} local worker processes"
    result = _interruptible(
        out, lambda: run_campaign(campaign, out, engine, name, args.resume, args.retry_failed)
    )
    if isinstance(result, int):
        return result
    from autopilot_tools.campaigns.figures import write_report  # noqa: PLC0415 - matplotlib is the plot extra

    text, written = write_report(campaign, result, out, machine())
    print(text, end="")
    files = ", ".join(str(path) for path in [out / RESULTS_NAME, *written])
    print(f"autopilot-sitl sweep: wrote {files}", file=sys.stderr)  # stdout is the summary
    statuses = [result.rows[s.key]["status"] for s in campaign.unique_runs]
    return EXIT_FAILURES if STATUS_ERROR in statuses else EXIT_DONE
