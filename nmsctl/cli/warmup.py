"""``nmsctl warmup``: compile and cache the numerical kernels once, before the first real run."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import click

from nmsctl.cli.common import error_boundary, info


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
    from nmsctl.warmup import PARTS

    jobs = jobs or max(1, min(len(PARTS), os.cpu_count() or 1))
    t0 = time.perf_counter()
    pending, running, failed = list(PARTS), {}, []
    while pending or running:
        while pending and len(running) < jobs:
            part = pending.pop(0)
            cmd = [sys.executable, "-c", f"from nmsctl.warmup import warm; warm({part!r})"]
            running[part] = (subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True),
                             time.perf_counter())
        part, (proc, started) = next(iter(running.items()))
        _, err = proc.communicate()
        del running[part]
        if proc.returncode != 0:
            last = (err or "").strip().splitlines()
            failed.append(f"{part}: exit {proc.returncode}: {last[-1] if last else 'no message'}")
        else:
            info(ctx, f"warmup: {part} ready ({time.perf_counter() - started:.1f} s)")
    if failed:
        raise click.ClickException("warmup failed: " + "; ".join(failed))
    info(ctx, f"warmup: kernels compiled and cached in {time.perf_counter() - t0:.1f} s")
