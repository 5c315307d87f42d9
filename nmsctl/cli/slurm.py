"""``nmsctl slurm``: a SLURM job array, one task per setup, and (optionally) its submission."""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import click

from nmsctl.cli.common import error_boundary, info

SCRIPT = """#!/bin/bash
# nmsctl SLURM job array: task i runs line i of {list_name} (command<TAB>setup<TAB>results directory).
# It needs a file system shared with the submit host: the Python interpreter, this job folder,
# the setups and the results directories are used by their absolute paths (docs/cohorts.md).
# Written by: {command}
#SBATCH --job-name={job_name}
#SBATCH --array=1-{n}%{parallel}
#SBATCH --cpus-per-task={cpus}
#SBATCH --mem={mem}
#SBATCH --time={time}
#SBATCH --output={logs}/%A_%a.out
#SBATCH --error={logs}/%A_%a.err
{extra}set -euo pipefail
LIST={list_path}
PYTHON={python}
fail() {{ echo "nmsctl: error: $*" >&2; exit 2; }}
# a path the submit host wrote or used is not on this node: the job needs the shared file system
missing() {{
    fail "$1 not found on node ${{HOSTNAME:-$(uname -n)}}: this job needs a file system shared with the submit" \\
         "host, with the nmsctl installation, the job folder, the setups and the results directories at the" \\
         "same absolute paths (see docs/cohorts.md)"
}}
TASK="${{SLURM_ARRAY_TASK_ID:-}}"
if [ -z "$TASK" ]; then
    fail "SLURM_ARRAY_TASK_ID is not set: submit this script with sbatch (a job array of tasks 1 to {n})"
fi
case "$TASK" in
    *[!0-9]*) fail "SLURM_ARRAY_TASK_ID '$TASK' is not a task number (this array has tasks 1 to {n})" ;;
esac
[ -x "$PYTHON" ] || missing "the Python interpreter $PYTHON"
[ -r "$LIST" ] || missing "the task list $LIST"
# not 'read < <(sed ...)': under set -e a task without a line would end here silently (exit 1)
LINE="$(sed -n "${{TASK}}p" "$LIST" 2>/dev/null)" || LINE=""
if [ -z "$LINE" ]; then
    fail "task $TASK has no line in $LIST (this array has tasks 1 to {n}); submit the script nmsctl wrote with it"
fi
IFS=$'\\t' read -r KIND SETUP OUT <<< "$LINE" || true
case "${{KIND:-}}" in
    run|calibrate) ;;
    *) fail "line $TASK of $LIST does not start with run or calibrate; write the list again with nmsctl slurm" ;;
esac
[ -f "${{SETUP:-}}" ] || missing "the setup ${{SETUP:-}} (task $TASK)"
# one thread per allocated CPU (numba kernels, BLAS)
export NUMBA_NUM_THREADS="${{SLURM_CPUS_PER_TASK:-1}}" OMP_NUM_THREADS="${{SLURM_CPUS_PER_TASK:-1}}"
export OPENBLAS_NUM_THREADS="${{SLURM_CPUS_PER_TASK:-1}}" MKL_NUM_THREADS="${{SLURM_CPUS_PER_TASK:-1}}"
echo "nmsctl task $TASK: $KIND $SETUP -> $OUT" >&2
# exec: SLURM's SIGTERM at the time limit reaches nmsctl itself, which stops cleanly (exit 143)
# and leaves the results directory as it was before the task
exec "$PYTHON" -m nmsctl {verbosity}"$KIND" "$SETUP" -o "$OUT"
"""

# fullmatch: a regex '$' also matches before a final newline ('2G\n' passed and broke the script)
_MEM = re.compile(r"\d+[KMGT]?")
_TIME = re.compile(r"(\d+-)?\d+(:\d{1,2}){0,2}")


def control_character(text: str) -> str | None:
    """The first control character of ``text`` (shown escaped, e.g. a newline as ``'\\n'``), or None.

    Nothing with one is written into the array script: a newline would end a ``#SBATCH`` comment
    line and turn the rest of the value into shell commands that every task runs.
    """
    bad = next((c for c in str(text) if ord(c) < 32 or ord(c) == 127), None)
    return None if bad is None else repr(bad)


@click.command()
@click.argument("setups", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--output", "jobs_dir", type=click.Path(file_okay=False), required=True,
              help="Job folder: the array script, the setup list and logs/ go here (replaced as a whole).")
@click.option("--results-root", type=click.Path(file_okay=False), default=None,
              help="Put each setup's results in DIR/<setup file name without .xml> (default: each setup's "
                   "<resultsDirectory>).")
@click.option("--cpus", type=click.IntRange(min=1), default=1, show_default=True, help="CPUs per task.")
@click.option("--mem", default="2G", show_default=True, help="Memory per task (SLURM syntax: 2G, 500M).")
@click.option("--time", "time_limit", default="01:00:00", show_default=True,
              help="Time limit per task (SLURM syntax: minutes, HH:MM:SS, D-HH:MM:SS).")
@click.option("--max-parallel", type=click.IntRange(min=1), default=10, show_default=True,
              help="At most this many tasks at once (--array=1-N%K).")
@click.option("--partition", default=None, help="SLURM partition.")
@click.option("--account", default=None, help="SLURM account.")
@click.option("--job-name", default="nmsctl", show_default=True)
@click.option("--force", is_flag=True, help="Include setups whose results are already up to date.")
@click.option("--submit", is_flag=True, help="Submit the array with sbatch and print the job id.")
@click.pass_context
@error_boundary
def slurm(ctx, setups, jobs_dir, results_root, cpus, mem, time_limit, max_parallel, partition, account, job_name,
          force, submit):
    """Write a SLURM job array running each SETUP (run or calibration XML) as one task.

    Writes -o DIR/nmsctl_array.sbatch, DIR/setups.tsv (the list the array indexes) and DIR/logs/
    (per-task logs %A_%a.out/.err). Setups whose results are up to date (every result file as
    committed, same setup and input hashes) are left out unless --force. --submit runs `sbatch
    DIR/nmsctl_array.sbatch`. The nodes must see the submit host's files at the same absolute
    paths (a shared file system: docs/cohorts.md); each task checks that first.
    """
    from nmsctl.batch import plan_jobs, producers, redirected_reads, shown, why_not_up_to_date
    from nmsctl.check import check_name, results_dir_clashes
    from nmsctl.errors import InputError, Issue
    from nmsctl.io.commit import results_transaction
    from nmsctl.provenance import command_line

    issues = []
    for opt, value in (("-o", jobs_dir), ("--results-root", results_root)):
        if value is not None:
            full = os.path.abspath(os.path.expanduser(value))  # the current folder's name goes into the script too
            if control_character(full):
                issues.append(Issue(None, None, opt, f"{shown(full)} contains a control character "
                                    f"({control_character(full)}), which would break the array script (or run "
                                    "part of the path as a command); use a path without one"))
    if control_character(sys.executable):
        issues.append(Issue(None, None, None, f"the Python interpreter's path {shown(sys.executable)} contains a "
                            f"control character ({control_character(sys.executable)}), which the array script "
                            "cannot hold; install nmsctl in a folder without one"))
    if not _MEM.fullmatch(mem):
        issues.append(Issue(None, None, "--mem", f"{mem!r} is not a SLURM memory size; write e.g. 2G or 500M"))
    if not _TIME.fullmatch(time_limit):
        issues.append(Issue(None, None, "--time", f"{time_limit!r} is not a SLURM time; write minutes (30), "
                            "HH:MM:SS (01:30:00) or D-HH:MM:SS"))
    check_name(job_name, "job name", element="--job-name", issues=issues)
    for opt, value in (("--partition", partition), ("--account", account)):
        # written into '#SBATCH' lines: a newline or a space would inject or break directives
        if value is not None and not re.fullmatch(r"[A-Za-z0-9_.,+\-]+", value):
            issues.append(Issue(None, None, opt, f"{value!r} is not a SLURM {opt[2:]} name; use letters, digits "
                                "and _ . , + - (a comma-separated list for several)"))
    if re.fullmatch(r"0+[KMGT]?", mem.strip(), re.I):
        issues.append(Issue(None, None, "--mem", f"{mem!r}: a task needs memory; write e.g. 2G"))
    try:
        plan = plan_jobs(setups, results_root, "--results-root")
    except InputError as e:  # a setup file name that is no safe results directory name: all problems at once
        raise InputError(issues + e.issues) from None
    deps = producers(plan)
    for i, j in enumerate(plan):
        made = [plan[k] for k in deps[i] if plan[k].status != "failed"]
        if j.status == "failed" and made:  # its calibrated model is made by a task of this array
            issues.append(Issue(j.setup, None, None, f"cannot be read until {made[0].setup} has run ({j.reason}); "
                                f"make two arrays: first `nmsctl slurm {made[0].setup} ...`, then this setup "
                                "with `sbatch --dependency=afterok:<job id>`"))
        elif j.status == "failed":
            issues.append(Issue(j.setup, None, None, j.reason))
        else:
            for what, path in (("setup", j.setup), ("results directory", j.results_dir)):
                if control_character(str(path)):
                    issues.append(Issue(shown(j.setup), None, None, f"its {what} path {shown(path)} contains a "
                                        f"control character ({control_character(str(path))}), which the task list "
                                        "and the array script cannot hold; rename it"))
                    break
    issues += results_dir_clashes((j.setup, j.results_dir) for j in plan if j.status != "failed")
    issues += redirected_reads(plan, "--results-root")
    if issues:
        raise InputError(issues)
    why = {id(j): None if force else why_not_up_to_date(j) for j in plan}
    tasks = [j for j in plan if force or why[id(j)] is not None]
    # array tasks run at the same time: a setup that reads what another task writes (a run of a
    # calibrated model) would read the old version, or be left out as up to date against it
    for i, ks in deps.items():
        for k in ks:
            if plan[k] in tasks:
                issues.append(Issue(plan[i].setup, None, None,
                                    f"reads {plan[k].results_dir} (the results of {plan[k].setup}), which a task of "
                                    "this array writes while the others run; make two arrays: first `nmsctl slurm "
                                    f"{plan[k].setup} ...`, then this setup with `sbatch --dependency=afterok:<job id>`"))
                break
    if issues:
        raise InputError(issues)
    for j in plan:
        if j not in tasks:
            info(ctx, f"skipped {j.setup} (up to date: {j.results_dir})")
        elif why[id(j)] is not None and j.results_dir is not None and j.results_dir.exists():
            info(ctx, f"not up to date: {j.setup}: {why[id(j)]}; it is a task of the array")
    if not tasks:
        info(ctx, "nothing to do: every setup is up to date (use --force to run them anyway)")
        old_list = Path(jobs_dir) / "setups.tsv"
        if old_list.is_file():  # an earlier script there would run them all again: say so, keep its logs
            info(ctx, f"warning: {Path(jobs_dir).resolve() / 'nmsctl_array.sbatch'} is from an earlier call and lists "
                      "setups that are now up to date; do not submit it")
        return
    jd = Path(jobs_dir).resolve()
    # the job folder is replaced as a whole by the next `nmsctl slurm`: results inside it would go too
    # (and each task refuses such a results directory, after waiting in the queue)
    inside = [j for j in tasks if j.results_dir is not None and (j.results_dir == jd or jd in j.results_dir.parents)]
    if inside:
        raise InputError([Issue(j.setup, None, None, f"results directory {j.results_dir} lies inside the job folder "
                                f"{jd}, which the next `nmsctl slurm` replaces; give --results-root outside it")
                          for j in inside])
    extra = "".join(f"#SBATCH --{k}={v}\n" for k, v in (("partition", partition), ("account", account)) if v)
    v = ctx.find_root().obj.get("verbosity", 0)
    # the command line is a comment: its control characters escaped (they were refused in the values used)
    command = "".join(repr(c)[1:-1] if ord(c) < 32 or ord(c) == 127 else c for c in command_line())
    script = SCRIPT.format(list_name="setups.tsv", command=command, job_name=job_name, n=len(tasks),
                           parallel=min(max_parallel, len(tasks)), cpus=cpus, mem=mem, time=time_limit,
                           # '%' starts a SLURM filename pattern (%j: the job id): doubled, it is a '%'
                           logs=shlex.quote(str(jd / "logs").replace("%", "%%")), extra=extra,
                           list_path=shlex.quote(str(jd / "setups.tsv")), python=shlex.quote(sys.executable),
                           verbosity="-v " if v >= 1 else "")
    with results_transaction(jd, command="slurm", inputs=[j.setup for j in tasks], where="job folder") as stage:
        (stage / "logs").mkdir()
        (stage / "setups.tsv").write_text("".join(f"{j.command}\t{j.setup}\t{j.results_dir}\n" for j in tasks))
        (stage / "nmsctl_array.sbatch").write_text(script)
        (stage / "nmsctl_array.sbatch").chmod(0o755)
    info(ctx, f"wrote {jd / 'nmsctl_array.sbatch'} ({len(tasks)} tasks) and {jd / 'setups.tsv'}")
    if submit:
        sb = shutil.which("sbatch")
        if sb is None:
            raise InputError.at(None, None, "--submit", "sbatch not found on PATH; run this on a SLURM login node, "
                                f"or submit later with: sbatch {jd / 'nmsctl_array.sbatch'}")
        p = subprocess.run([sb, "--parsable", str(jd / "nmsctl_array.sbatch")], capture_output=True, text=True)
        if p.returncode != 0:
            raise InputError.at(None, None, "--submit", f"sbatch failed: {p.stderr.strip() or p.stdout.strip()}; "
                                "check the options (--partition, --account, --mem, --time) against your cluster")
        job_id = p.stdout.strip().split(";")[0]
        (jd / "job_id").write_text(job_id + "\n")
        click.echo(job_id)
