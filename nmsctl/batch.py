"""Many run setups on one machine: up-to-date checks against provenance hashes, and the
per-setup job list shared by ``nmsctl batch`` and ``nmsctl slurm``.

Each setup is run by its own ``python -m nmsctl run SETUP -o DIR`` process, so one failing or
crashing setup cannot take the others down, and each writes its results directory atomically.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from nmsctl import interrupts
from nmsctl._version import __version__
from nmsctl.provenance import file_sha256, sources_sha256

__all__ = ["Job", "classify", "plan_jobs", "replan", "producers", "dependency_cycle", "redirected_reads", "up_to_date", "why_not_up_to_date", "run_job", "summary_record"]


@dataclass
class Job:
    """One setup to run. ``status``: pending, ok, failed, skipped, interrupted (by a SIGINT/SIGTERM
    of the batch: not started, or stopped).
    """

    setup: Path
    results_dir: Path | None
    command: str = "run"
    status: str = "pending"
    reason: str = ""
    seconds: float = 0.0
    exit_code: int | None = None
    inputs: list = field(default_factory=list)
    log: str = ""  # the child's stderr (shown with -vv, not in the summary)
    declared_dir: Path | None = None  # its <resultsDirectory>, when -o sends the results elsewhere
    outputs: list = field(default_factory=list)  # files it makes that others read (a calibrated model)
    given: Path | None = None  # the setup path as given (a symlink keeps its own name under -o)


def shown(path) -> str:
    """``path`` for a one-line message: as it is, or quoted with escapes when it holds control
    characters (a newline in a file name would split the message).
    """
    text = str(path)
    return repr(text) if any(ord(c) < 32 or ord(c) == 127 for c in text) else text


def results_names(setups, option: str = "-o") -> list[str]:
    """The results directory name of each setup under ``option DIR``: its file name without the
    extension (the name the user gave: a symlinked setup keeps its own name, not its target's).

    Each must pass the rules of trial names (:func:`nmsctl.check.check_name`): a setup file
    ``...xml`` (stem ``..``) would put its results in DIR's parent, replacing another run's, and
    ``..xml`` (stem ``.``) would write into DIR itself.

    Raises
    ------
    InputError
        Naming every setup whose name is not a safe folder name, and the fix.
    """
    from nmsctl.check import check_name
    from nmsctl.errors import InputError, Issue

    names, issues = [], []
    for s in setups:
        name = Path(s).stem
        found = []
        if check_name(name, "its results directory name", issues=found) is None:
            issues.append(Issue(shown(Path(s)), None, None, f"with {option} DIR its results go to DIR/<setup file "
                                f"name without .xml>, and {found[0].message}; rename the setup file, or run it "
                                f"without {option} (into its own <resultsDirectory>)"))
        names.append(name)
    if issues:
        raise InputError(issues)
    return names


def plan_jobs(setups, output_root=None, option: str = "-o") -> list[Job]:
    """Read each setup for its results directory and inputs; a setup that cannot be read is a
    failed job (with the one-line reason), not an error of the whole batch.

    Parameters
    ----------
    setups : list of path-like
    output_root : path-like, optional
        Results go to ``output_root/<setup file stem>`` instead of each setup's
        ``<resultsDirectory>``; every stem must be a safe folder name (:func:`results_names`).
    option : str
        How ``output_root`` was given, for messages (``-o``, ``--results-root``).

    Raises
    ------
    InputError
        With ``output_root``, a setup file name that is not a safe results directory name.
    """
    from nmsctl.errors import NmsctlError

    names = results_names(setups, option) if output_root else [None] * len(setups)
    jobs = []
    for s, name in zip(setups, names, strict=True):
        p = Path(s).resolve()
        rd = Path(output_root).resolve() / name if output_root else None
        declared = _declared_results_dir(p) if output_root else None
        try:
            command, setup = read_any_setup(p, rd)
        except NmsctlError as e:
            # the files it names, so that a run of a calibrated model that a calibration of the
            # same batch has not made yet is known to wait for it (and is read again after it)
            from nmsctl.setup.xml import named_files

            # and where it will write (as far as the setup says), so that a setup reading it waits too
            jobs.append(Job(setup=p, results_dir=rd or _declared_results_dir(p), status="failed",
                            reason=one_line(str(e)), exit_code=e.exit_code, inputs=named_files(p), given=Path(s)))
            continue
        made = [Path(setup.calibrated_model).resolve()] if command == "calibrate" else []
        jobs.append(Job(setup=p, results_dir=Path(setup.results_dir).resolve(), command=command,
                        inputs=[Path(f).resolve() for f in setup.input_files], declared_dir=declared, outputs=made,
                        given=Path(s)))
    return jobs


def _declared_results_dir(path: Path):
    """The results directory a setup names (``<resultsDirectory>``, default ``results``), or None."""
    from nmsctl.errors import NmsctlError
    from nmsctl.setup.xml import parse_xml, resolve, text

    try:
        el = parse_xml(path).getroot().find("resultsDirectory")
    except NmsctlError:
        return None
    return Path(os.path.realpath(resolve(path, text(el) if el is not None and text(el) else "results")))


def redirected_reads(jobs, option: str = "-o") -> list:
    """Issues for setups that read a file inside the ``<resultsDirectory>`` of another setup of
    the batch whose results ``-o`` sends elsewhere: they would read that setup's earlier results
    (an old calibrated model) while this batch writes the new ones beside, and be run, or judged
    up to date, against the old ones.
    """
    from nmsctl.errors import Issue

    issues = []
    for i, j in enumerate(jobs):
        for k, o in enumerate(jobs):
            if k == i or o.declared_dir is None or o.results_dir is None:
                continue
            if Path(os.path.realpath(o.results_dir)) == o.declared_dir:
                continue
            hit = next((p for p in j.inputs if o.declared_dir in Path(os.path.realpath(p)).parents), None)
            if hit is not None:
                issues.append(Issue(j.setup, None, None, f"reads {hit}, inside the results directory that "
                                    f"{o.setup} names ({o.declared_dir}), but {option} writes its results to "
                                    f"{o.results_dir}: this setup would use its earlier results; name "
                                    f"{Path(o.results_dir) / hit.relative_to(o.declared_dir)} in this setup, "
                                    f"or run these setups without {option}"))
                break
    return issues


def replan(job: Job, output_root=None) -> Job:
    """``job`` read again (after the setups it reads the results of have run): the same job with
    its results directory and inputs, or failed with the reason it still cannot be read.
    """
    fresh = plan_jobs([job.given or job.setup], output_root)[0]
    for k in ("results_dir", "command", "status", "reason", "exit_code", "inputs", "outputs"):
        setattr(job, k, getattr(fresh, k))
    return job


def producers(jobs) -> dict[int, list[int]]:
    """For each job (by index), the other jobs whose results directory holds one of its inputs.

    A run setup whose model is the calibrated model of a calibration setup in the same batch
    depends on it: it must run after it, and whether it is up to date can only be decided once
    its input has been made (before, the old calibrated model would make it look up to date).
    """
    dirs = {k: Path(os.path.realpath(j.results_dir)) for k, j in enumerate(jobs) if j.results_dir is not None}
    out = {}
    for i, j in enumerate(jobs):
        ins = [Path(os.path.realpath(p)) for p in j.inputs]
        out[i] = [k for k, rd in dirs.items() if k != i and any(p == rd or rd in p.parents for p in ins)]
    return out


def dependency_cycle(deps) -> list[int] | None:
    """Job indices forming a cycle of ``deps`` (each reads the next one's results), or None."""
    state = {}

    def visit(k, path):
        state[k] = 1
        path.append(k)
        for d in deps.get(k, []):
            if state.get(d) == 1:
                return path[path.index(d):]
            if d not in state:
                found = visit(d, path)
                if found:
                    return found
        state[k] = 2
        path.pop()
        return None

    for k in deps:
        if k not in state:
            found = visit(k, [])
            if found:
                return found
    return None


def read_any_setup(path: Path, results_dir=None):
    """(command, setup) for a run setup (``<nmsctlRun>``) or a calibration setup (``<nmsctlCalibration>``)."""
    from nmsctl.errors import SetupError
    from nmsctl.setup.xml import parse_xml

    if not path.is_file():
        hint = " (a shell pattern that matched no file is passed on as it is)" if any(c in path.name for c in "*?[") else ""
        raise SetupError.at(None, None, None, f"setup not found (looked for {path}){hint}; check the path")
    tag = parse_xml(path).getroot().tag
    if tag == "nmsctlCalibration":
        from nmsctl.setup.calibrate_xml import read_calibration_setup

        return "calibrate", read_calibration_setup(path, results_dir=results_dir)
    if tag == "nmsctlRun":
        from nmsctl.setup.run_xml import read_run_setup

        return "run", read_run_setup(path, results_dir=results_dir)
    raise SetupError.at(path, 1, tag, f"<{tag}> is neither a run setup (<nmsctlRun>) nor a calibration setup "
                        "(<nmsctlCalibration>); batch and slurm take those two")


def one_line(text: str) -> str:
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    if not lines:
        return ""
    return lines[0] + (f" (+{len(lines) - 1} more)" if len(lines) > 1 else "")


def up_to_date(job: Job) -> bool:
    """True when ``job``'s results are those of exactly this setup and inputs (:func:`why_not_up_to_date`)."""
    return why_not_up_to_date(job) is None


def why_not_up_to_date(job: Job) -> str | None:
    """Why ``job`` must run (again), in a few words, or None when its results are up to date.

    Up to date means: the results directory holds exactly the files its commit wrote (every file
    of the manifest in its ``.nmsctl-results`` marker, same size and SHA-256: a truncated
    results.h5, another setup's results.h5 copied in, a deleted .sto, an edited metrics.json or
    calibrated model are found), among them ``metrics.json`` (``calibration.json`` and the
    calibrated model for a calibration) and ``results.h5`` for a run; and their provenance names
    this setup (its SHA-256), the same set of input files with the same SHA-256, this nmsctl
    version and the same sources (:func:`~nmsctl.provenance.sources_sha256`).
    """
    from nmsctl.io.commit import manifest_problems, read_marker

    if job.results_dir is None:
        return "its results directory is not known"
    rd = job.results_dir
    if not rd.exists():
        return "no results yet"
    marker = read_marker(rd)
    problems = manifest_problems(rd, marker)
    if problems is None:
        return f"{rd} has no manifest of its files (results of an older nmsctl, or not written by nmsctl)"
    if problems:
        return problems[0] + (f" (+{len(problems) - 1} more)" if len(problems) > 1 else "")
    summary = "calibration.json" if job.command == "calibrate" else "metrics.json"
    needed = [summary] + (["results.h5"] if job.command == "run" else [])
    needed += [Path(f).resolve().relative_to(rd.resolve()).as_posix() for f in job.outputs
               if Path(f).resolve().is_relative_to(rd.resolve())]
    missing = [n for n in needed if n not in marker["files"]]
    if missing or not all(Path(f).is_file() for f in job.outputs):
        return f"{(missing or [str(f) for f in job.outputs])[0]} is not among its results"
    try:
        prov = json.loads((rd / summary).read_text(encoding="utf-8")).get("provenance", {})
        if not isinstance(prov, dict):
            return f"{summary} has no provenance"
        if prov.get("setup_sha256") != file_sha256(job.setup):
            return f"the setup changed since (or the results are another setup's: {summary} names {prov.get('setup')})"
        if prov.get("nmsctl_version") != __version__:  # made by another nmsctl: its results may differ
            return f"made by nmsctl {prov.get('nmsctl_version')}, this is {__version__}"
        if prov.get("nmsctl_sources_sha256") != sources_sha256():  # the same version, other code
            return "made by other nmsctl sources (nmsctl_sources_sha256 differs)"
    # not ours, hand-edited or damaged (not UTF-8, not an object, nested too deeply): run it again
    except (OSError, ValueError, AttributeError, TypeError, RecursionError):
        return f"{summary} cannot be read"
    recorded = {Path(k[len("input:"):]): v for k, v in prov.items() if k.startswith("input:")}
    current = {p for p in job.inputs if p.is_file()}
    if set(recorded) != current:
        changed = sorted(str(p) for p in set(recorded) ^ current)
        return f"its input files are not the same (e.g. {changed[0]})"
    for p, h in recorded.items():
        if file_sha256(p) != h:
            return f"input {p} changed since"
    return None


def child_env(threads: int) -> dict:
    env = dict(os.environ)
    for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[k] = str(max(1, threads))
    return env


def run_job(job: Job, *, threads: int = 1, register=None, extra_args=(), verbosity: int = -1) -> Job:
    """Run one setup in a child process; fill in status, reason, time and exit code.

    ``register(proc)`` / ``register(None)`` lets the caller track the child (to stop it on SIGTERM).
    ``verbosity`` is passed on (-1: -q, 1: -v, 2: -vv); the child's stderr is kept in ``job.log``.
    """
    vflag = ["-q"] if verbosity < 0 else (["-" + "v" * verbosity] if verbosity > 0 else [])
    cmd = [sys.executable, "-m", "nmsctl", *vflag, job.command, str(job.setup), *extra_args]
    if job.results_dir is not None:
        cmd += ["-o", str(job.results_dir)]
    t0 = time.perf_counter()
    # the child starts with SIGINT/SIGTERM/SIGHUP held until its handlers are installed: one
    # forwarded while its Python is still importing is handled (exit 130/143), not fatal (-15)
    with interrupts.held_for_children():
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=child_env(threads))
    if register:
        register(proc)
    try:
        out, err = proc.communicate()
    finally:
        if register:
            register(None, proc)
    job.seconds = time.perf_counter() - t0
    return classify(job, proc.returncode, err)


#: the last line of a command signalled during or after its commit (nmsctl.cli.common)
_COMPLETE = "received after the results were written; they are complete"


def classify(job: Job, returncode: int, err: str) -> Job:
    """Fill in ``job``'s status, reason and exit code from its child's exit code and stderr.

    A child stopped by a signal during or just after its commit exits 128 + n but says its
    results are complete: that setup is ``ok`` (its results are in place), the reason says so.
    """
    job.exit_code = returncode
    job.log = err
    last = next((ln.strip() for ln in reversed(err.splitlines()) if ln.strip()), "")
    if returncode == 0:
        job.status = "ok"
    elif returncode > 128 and _COMPLETE in last:
        job.status = "ok"
        job.reason = last.removeprefix("nmsctl: ")
    elif returncode < 0:  # killed by a signal it could not handle: the last stderr line is not why
        job.status = "failed"
        job.reason = (f"killed by {_signal_name(-returncode)} (out of memory, or stopped by another process); "
                      "no results were written, and the next nmsctl command on its results directory cleans up")
    else:
        job.status = "failed"
        msgs = [ln.strip() for ln in err.splitlines() if ln.strip()]
        errs = [m for m in msgs if m.startswith("nmsctl: ")]
        reason = (errs[0] if errs else (msgs[-1] if msgs else f"exit code {returncode}"))
        job.reason = reason.removeprefix("nmsctl: error: ").removeprefix("nmsctl: ")
        if len(errs) > 1:
            job.reason += f" (+{len(errs) - 1} more)"
    return job


def _signal_name(signum: int) -> str:
    import signal

    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def summary_record(jobs, seconds: float) -> dict:
    """The batch summary: counts and one entry per setup."""
    def entry(j):
        d = asdict(j)
        d["setup"], d["results_dir"] = str(j.setup), (str(j.results_dir) if j.results_dir else None)
        d.pop("inputs")
        d.pop("log")
        d.pop("declared_dir")
        d.pop("outputs")
        d.pop("given")
        d["seconds"] = round(j.seconds, 3)
        return d
    counts = {s: sum(j.status == s for j in jobs) for s in ("ok", "failed", "skipped", "interrupted")}
    return {"n_setups": len(jobs), **counts, "seconds": round(seconds, 3), "setups": [entry(j) for j in jobs]}
