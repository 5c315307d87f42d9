"""``nmsctl batch``: run many setups on this machine, in parallel, past failures."""
from __future__ import annotations

import json
import os
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import click

from nmsctl.cli.common import error_boundary
from nmsctl.interrupts import Terminated

#: exit code when at least one setup failed (the others ran; the summary says which and why)
EXIT_SOME_FAILED = 4


@click.command()
@click.argument("setups", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Setups run at the same time (one process each).")
@click.option("-o", "--output", "output_root", type=click.Path(file_okay=False), default=None,
              help="Put each setup's results in DIR/<setup file name without .xml> (default: each "
                   "setup's <resultsDirectory>).")
@click.option("--force", is_flag=True, help="Run every setup, even those whose results are up to date.")
@click.option("--summary", "summary_path", type=click.Path(dir_okay=False, allow_dash=True), default=None,
              help="Summary JSON file, or - for standard output (default: DIR/batch_summary.json with -o; "
                   "without -o it goes to standard output, so nothing is written outside the results "
                   "directories).")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Threads per setup (default: CPUs / jobs).")
@click.pass_context
@error_boundary
def batch(ctx, setups, jobs, output_root, force, summary_path, threads):
    """Run every SETUP (run or calibration XML), --jobs at a time; continue past failures.

    A run of a calibrated model waits for the calibration setup in the same batch that makes it.
    A setup is skipped when its results directory holds exactly the files its commit wrote (the
    manifest of sizes and SHA-256) made from exactly this setup and these input files (SHA-256
    in metrics.json's / calibration.json's provenance), unless --force; otherwise one line says
    why it runs again (docs/cohorts.md). Prints one line
    per setup (on standard error) and writes a summary JSON (succeeded / failed with the
    one-line reason / skipped, times): DIR/batch_summary.json with -o, else to standard output
    unless --summary names a file. Exit code 0 when nothing failed, 4 when any setup failed.
    """
    from nmsctl.batch import dependency_cycle, plan_jobs, producers, redirected_reads, summary_record
    from nmsctl.check import results_dir_clashes
    from nmsctl.errors import InputError, Issue

    t0 = time.perf_counter()
    plan = plan_jobs(setups, output_root)
    # (a setup that cannot be read is checked for where it writes when it is read again)
    dup = results_dir_clashes((j.setup, j.results_dir) for j in plan if j.status != "failed" or output_root)
    dup += redirected_reads(plan)
    if dup:
        raise InputError(dup)
    # without -o there is no one results directory to hold the summary: standard output, not the cwd
    if summary_path == "-" or (summary_path is None and output_root is None):
        spath = None
    else:
        spath = Path(summary_path) if summary_path else Path(output_root) / "batch_summary.json"
        _check_summary_path(spath, plan)
    n_threads = threads or max(1, (os.cpu_count() or 1) // jobs)
    running: set = set()
    lock = threading.Lock()
    stopping = threading.Event()

    def register(proc, done=None):
        with lock:
            if proc is not None:
                running.add(proc)
                if stopping.is_set():
                    proc.terminate()
            elif done is not None:
                running.discard(done)

    # setups that read another setup's results (a run of a calibrated model) wait for it: waves
    deps = producers(plan)
    cycle = dependency_cycle(deps)
    if cycle:  # no order works: each would read the other's earlier results while they are replaced
        names = " -> ".join(str(plan[k].setup) for k in [*cycle, cycle[0]])
        raise InputError([Issue(plan[cycle[0]].setup, None, None, f"reads its own results through other setups of "
                                f"the batch ({names}, each reading the next one's results); break the cycle")])
    # a setup that could not be read but names files another setup of the batch makes (its
    # calibrated model, on a fresh cohort) is read again once they have run
    reread = {k for k, j in enumerate(plan) if j.status == "failed" and deps[k]}
    pending = [k for k, j in enumerate(plan) if j.status != "failed" or k in reread]
    try:
        _run_waves(ctx, plan, deps, reread, pending, jobs, force, output_root, n_threads, register, lock, running,
                   stopping)
    except (KeyboardInterrupt, Terminated) as exc:
        # Ctrl-C / SIGTERM: the children were stopped (each left its results directory as it
        # was); the summary still says what finished and what did not
        name = signal.Signals(signal.SIGINT if isinstance(exc, KeyboardInterrupt) else exc.signum).name
        _mark_interrupted(plan, name)
        try:
            rec = summary_record(plan, time.perf_counter() - t0)
            _write_summary(rec, spath, interrupted=True)
            click.echo(f"batch: interrupted ({name}): {rec['ok']} ok, {rec['failed']} failed, {rec['skipped']} "
                       f"skipped, {rec['interrupted']} not run or stopped of {rec['n_setups']}; summary "
                       f"{spath.resolve() if spath else 'on standard output'}", err=True)
        except OSError:
            pass  # a full disk: the interruption is what gets reported
        raise
    rec = summary_record(plan, time.perf_counter() - t0)
    _write_summary(rec, spath)
    v = ctx.find_root().obj.get("verbosity", 0)
    if v >= 0:
        click.echo(f"batch: {rec['ok']} ok, {rec['failed']} failed, {rec['skipped']} skipped of {rec['n_setups']} "
                   f"in {rec['seconds']:.1f} s; summary {spath.resolve() if spath else 'on standard output'}", err=True)
    if rec["failed"]:
        ctx.exit(EXIT_SOME_FAILED)


def _write_summary(rec: dict, spath, interrupted: bool = False) -> None:
    """The summary JSON to ``spath`` (atomically), or to standard output when ``spath`` is None.

    ``interrupted``: written after a SIGINT/SIGTERM on purpose (the summary of what was done),
    where a results commit would refuse to complete.
    """
    from nmsctl.io.atomic import atomic_write

    if spath is None:
        click.echo(json.dumps(rec, indent=2))
        return
    spath.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(spath, after_signal=interrupted) as fh:
        json.dump(rec, fh, indent=2)
        fh.write("\n")


def _mark_interrupted(plan, name: str) -> None:
    """After a SIGINT/SIGTERM: setups not started, and those stopped by it, are ``interrupted``."""
    for j in plan:
        if j.status == "pending":
            j.status, j.exit_code = "interrupted", None
            j.reason = f"not run: the batch was interrupted ({name})"
        elif j.status == "failed" and j.exit_code is not None and (j.exit_code < 0 or j.exit_code in (129, 130, 143)):
            j.status = "interrupted"  # the child's own line says whether its results were written
            j.reason = f"stopped: the batch was interrupted ({name}): {j.reason}"


def _run_waves(ctx, plan, deps, reread, pending, jobs, force, output_root, n_threads, register, lock, running,
               stopping) -> None:
    """Run the plan wave by wave (a setup after those whose results it reads), ``jobs`` at a time."""
    from nmsctl.batch import one_line, replan, run_job, why_not_up_to_date
    from nmsctl.check import results_dir_clashes
    from nmsctl.cli.progress import Progress, verbosity

    with Progress(ctx, total=len(plan), desc="batch", unit="setup") as bar:
        for k, j in enumerate(plan):
            if j.status == "failed" and k not in reread:
                bar.advance(f"FAILED  {j.setup}: {j.reason}")
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            child_v = -1 if verbosity(ctx) < 2 else verbosity(ctx) - 1  # -vv: the children's -v output too
            while pending:
                wave = [k for k in pending if not any(d in pending for d in deps[k])]  # no cycle: never empty
                pending = [k for k in pending if k not in wave]
                todo = []
                for k in wave:
                    j = plan[k]
                    failed = [plan[d] for d in deps[k] if plan[d].status == "failed"]
                    if failed:
                        j.status, j.exit_code = "failed", None
                        j.reason = (f"not run: it reads the results of {failed[0].setup}, which failed "
                                    f"({failed[0].results_dir})")
                        bar.advance(f"FAILED  {j.setup}: {j.reason}")
                        continue
                    if k in reread and replan(j, output_root).status != "failed":
                        clash = [c for c in results_dir_clashes([(o.setup, o.results_dir) for o in plan if o is not j]
                                                                + [(j.setup, j.results_dir)]) if c.path == j.setup]
                        if clash:  # read only now: its results directory was not known at the start
                            j.status, j.reason, j.exit_code = "failed", one_line(str(clash[0])), 2
                    if j.status == "failed":
                        bar.advance(f"FAILED  {j.setup}: {j.reason}")
                        continue
                    why = None if force else why_not_up_to_date(j)
                    if not force and why is None:
                        j.status, j.reason = "skipped", "up to date (same setup and input hashes)"
                        bar.advance(f"skipped {j.setup} (up to date: {j.results_dir})")
                        continue
                    if why is not None and j.results_dir is not None and j.results_dir.exists():
                        bar.write(f"not up to date: {j.setup}: {why}; running it again")
                    todo.append(j)
                futs = {pool.submit(run_job, j, threads=n_threads, register=register, verbosity=child_v): j
                        for j in todo}
                try:
                    for f in as_completed(futs):
                        j = f.result()
                        bar.detail(f"{j.setup}: {j.command} exited {j.exit_code} after {j.seconds:.1f} s")
                        if j.log.strip():
                            bar.detail(j.log.rstrip(), level=2)
                        if j.status == "ok":
                            bar.advance(f"ok      {j.setup} -> {j.results_dir} ({j.seconds:.1f} s)")
                        else:
                            bar.advance(f"FAILED  {j.setup}: {j.reason}")
                except BaseException:  # Ctrl-C / SIGTERM: stop the children (each leaves its results as they were)
                    stopping.set()
                    for f in futs:
                        f.cancel()
                    with lock:
                        for p in list(running):
                            p.send_signal(signal.SIGTERM)
                    raise


def _check_summary_path(spath: Path, plan) -> None:
    """The summary may replace only an earlier summary: never a setup, an input or a results folder."""
    from nmsctl.errors import InputError, Issue

    where = "--summary"
    real = Path(os.path.realpath(spath))
    problems = []
    if real.suffix.lower() != ".json":
        problems.append(f"{spath} must end with .json (it is a JSON summary)")
    if real.is_dir():
        problems.append(f"{spath} is a directory")
    for j in plan:
        if Path(os.path.realpath(j.setup)) == real:
            problems.append(f"{spath} is one of the setups")
        if j.results_dir is not None:
            rd = Path(os.path.realpath(j.results_dir))
            if real == rd or rd in real.parents:
                problems.append(f"{spath} lies inside the results directory {rd} of {j.setup}, which is replaced")
    if real.is_file() and not problems:
        try:
            earlier = json.loads(real.read_text())
            ours = isinstance(earlier, dict) and "n_setups" in earlier
        except (OSError, UnicodeDecodeError, ValueError):
            ours = False
        if not ours:
            problems.append(f"{spath} exists and is not an earlier batch summary; nmsctl never replaces "
                            "other files: choose another --summary path")
    if problems:
        raise InputError([Issue(None, None, where, m) for m in problems])

