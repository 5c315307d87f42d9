"""HTML reports of ``nmsctl run`` results: one self-contained page per run, a cohort page over
several, and plain numeric metric tables.

Reads only a run's ``results.h5`` and ``metrics.json`` (plus, when named, a ``calibration.json``
and a ``decomposition.h5``), so a report can be made wherever the results were copied to.
matplotlib is an optional dependency (``pip install "nmsctl[plot]"``).
"""
from __future__ import annotations

import os
from pathlib import Path

from nmsctl.check import check_name
from nmsctl.errors import InputError, Issue
from nmsctl.report.build import CSV_FIELDS, cohort_page, cohort_stats, metric_rows, run_page, write_csv
from nmsctl.report.data import RunData, calibration_mismatch, read_calibration, read_decomposition, read_run

__all__ = ["make_report", "read_run", "metric_rows", "cohort_stats", "RunData"]

COHORT_FIELDS = ["dof", "n"] + [f"{k}_{s}" for k in ("r2", "rmse_nm", "nrmse", "pearson_r") for s in ("mean", "sd")]


def make_report(results_dirs, out_dir, *, names=None, calibration=None, decomposition=None, events=None,
                setup_events=None, window_s=6.0, progress=None, warn=None) -> list[Path]:
    """Write the report of one run, or of a cohort, into ``out_dir`` (replaced as a whole).

    Parameters
    ----------
    results_dirs : list of path-like
        Results directories of ``nmsctl run`` (each with results.h5 and metrics.json).
    out_dir : path-like
        Report directory: ``<run>.html`` per run, ``metrics.csv`` (one row per run, trial and DOF);
        with several runs also ``cohort.html`` and ``cohort_metrics.csv`` (mean and sd per DOF).
    names : list of str, optional
        Run names (default: the results directories' names); they become file names.
    calibration, decomposition : path-like, optional
        A calibration.json / decomposition.h5 (or their directories) shown on the (first) run page.
    events : array_like, optional
        Cycle start times (s) for every trial, instead of cycles detected from the joint angles.
    setup_events : list of dict, optional
        Per run, ``{trial: cycle start times}`` (a setup's ``<cycleStarts>``); ``events`` wins.
    window_s : float
        Length of the time-view windows.
    progress : callable, optional
        Called with a short label before each page part.
    warn : callable, optional
        Called with each warning (e.g. a calibration whose model did not make the first run), which
        the page shows too.

    Returns
    -------
    list of Path
        The files written (at their final place).
    """
    from nmsctl.io.commit import results_transaction

    names = list(names) if names else [Path(d).resolve().name for d in results_dirs]
    issues = []
    for n in names:
        check_name(n, "run name (results directory name)", element="report", issues=issues)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        issues.append(Issue(None, None, "report", f"two runs are named {', '.join(dup)} (the names of their results "
                            "directories); give them distinct results directories"))
    if issues:
        raise InputError(issues)
    for d, n in zip(results_dirs, names):
        if not all((Path(d) / f).is_file() for f in ("results.h5", "metrics.json")):
            read_run(d, n)  # raises the message that says which command makes them, before anything is created
    cal = read_calibration(calibration) if calibration else None
    dec = read_decomposition(decomposition) if decomposition else None
    inputs = [Path(d).resolve() / f for d in results_dirs for f in ("results.h5", "metrics.json")]
    if cal:
        inputs.append(Path(cal["_path"]))
    if dec:
        inputs.append(Path(dec["path"]))
    written = []
    # a report written inside a run's results (the default) holds that run's lock, and reads the
    # runs under it: a run replacing them meanwhile would take the half-built report with it
    out_real = Path(os.path.realpath(out_dir))
    hold = [d for d in results_dirs if out_real == Path(os.path.realpath(d))
            or Path(os.path.realpath(d)) in out_real.parents]
    with results_transaction(out_dir, command="report", inputs=inputs, where="report directory",
                             hold=hold) as stage:
        runs = [read_run(d, n) for d, n in zip(results_dirs, names)]
        for i, run in enumerate(runs):
            run.events = ({t: list(events) for t in run.trials} if events is not None
                          else (setup_events[i] if setup_events else None))
        if cal:
            cal["_warning"] = calibration_mismatch(runs[0], cal)
            if cal["_warning"] and warn:
                warn(cal["_warning"])
        rows = [row for r in runs for row in metric_rows(r)]
        links = {}
        for i, run in enumerate(runs):
            html = run_page(run, events=run.events, window_s=window_s, calibration=cal if i == 0 else None,
                            decomposition=dec if i == 0 else None, progress=progress)
            (stage / f"{run.name}.html").write_text(html, encoding="utf-8")
            links[run.name] = f"{run.name}.html"
            written.append(f"{run.name}.html")
        write_csv(stage / "metrics.csv", rows, CSV_FIELDS)
        written.append("metrics.csv")
        if len(runs) > 1:
            stats = cohort_stats(rows)
            write_csv(stage / "cohort_metrics.csv", stats, COHORT_FIELDS)
            if progress:
                progress("cohort")
            (stage / "cohort.html").write_text(cohort_page(runs, rows, stats, links), encoding="utf-8")
            written += ["cohort_metrics.csv", "cohort.html"]
    out = Path(out_dir).resolve()
    return [out / w for w in written]
