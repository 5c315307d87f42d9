"""``nmsctl warmup``: compile and cache the numerical kernels once, before the first real run."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import click

import nmsctl
from nmsctl.cli.common import error_boundary, info


def _stop(running) -> None:
    """Terminate the parts still compiling and reap them (on a signal or an error of the parent)."""
    for proc, _ in running.values():
        if proc.poll() is None:
            proc.terminate()
    for proc, _ in running.values():
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@click.command()
@click.option("-j", "--jobs", type=click.IntRange(1, 64), default=None,
              help="Parts compiled at the same time, each in its own process (default: the CPU count, at most 3).")
@click.pass_context
@error_boundary
def warmup(ctx, jobs):
    """Compile the numerical kernels for this installation and cache them.

    The first calibration or run on a machine otherwise spends about a minute of CPU compiling
    them. Run it once after installing (on a cluster: once per node type, before submitting a
    job array, with the cache on a shared filesystem or NUMBA_CACHE_DIR set). Later commands,
    and a second warmup, load the cache.
    """
    from nmsctl.cli.common import kernels_cached
    from nmsctl.io.commit import OutputError
    from nmsctl.warmup import PARTS

    if nmsctl.NUMBA_CACHE_REDIRECT is not None:  # the folder wanted, not the temporary stand-in
        cache, problem, _ = nmsctl.NUMBA_CACHE_REDIRECT
    else:  # checked at import; again in case no stand-in could be made either
        cache = os.environ["NUMBA_CACHE_DIR"]
        problem = nmsctl.cache_dir_problem(cache)
    if problem:  # numba would cache inside the installed package instead, and warmup would keep nothing
        raise OutputError(f"numba's cache directory {cache} cannot be written ({problem}), so the compiled kernels "
                          "could not be kept; set NUMBA_CACHE_DIR to a writable folder")
    jobs = jobs or max(1, min(len(PARTS), os.cpu_count() or 1))
    t0 = time.perf_counter()
    pending, running, failed = list(PARTS), {}, []
    try:
        while pending or running:
            started_now = []
            while pending and len(running) < jobs:
                part = pending.pop(0)
                cmd = [sys.executable, "-c", f"from nmsctl.warmup import main; main({part!r})"]
                running[part] = (subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True),
                                 time.perf_counter())
                started_now.append(part)
            if started_now:
                info(ctx, f"warmup: compiling {', '.join(started_now)}")
            part, (proc, started) = next(iter(running.items()))
            _, err = proc.communicate()
            del running[part]
            if proc.returncode != 0:
                last = (err or "").strip().splitlines()
                failed.append((proc.returncode, f"{part}: {last[-1] if last else f'exit {proc.returncode}'}"))
            else:
                info(ctx, f"warmup: {part} ready ({time.perf_counter() - started:.1f} s)")
    except BaseException:
        _stop(running)
        raise
    written = [msg for code, msg in failed if code == 3]
    if written:
        raise OutputError("warmup could not write the compiled kernels: " + "; ".join(written))
    if failed:
        click.echo("nmsctl: internal error: warmup failed: " + "; ".join(msg for _, msg in failed)
                   + " (please report it)", err=True)
        sys.exit(1)
    if not kernels_cached():
        raise OutputError(f"the kernels were compiled but are not in numba's cache directory {cache}; set "
                          "NUMBA_CACHE_DIR to a writable folder and run warmup again")
    info(ctx, f"warmup: kernels compiled and cached in {time.perf_counter() - t0:.1f} s")
