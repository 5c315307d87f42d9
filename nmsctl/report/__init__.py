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
from nmsctl.errors import DataFileError, InputError, Issue
from nmsctl.report.build import (
    CALIBRATION_CSV_FIELDS,
    CSV_FIELDS,
    calibration_rows,
    cohort_page,
    cohort_stats,
    metric_rows,
    run_page,
    write_csv,
)
from nmsctl.report.data import (
    RunData,
    calibration_mismatch,
    calibration_run,
    read_calibration,
    read_decomposition,
    read_run,
)

__all__ = ["make_report", "read_run", "metric_rows", "cohort_stats", "RunData"]

COHORT_FIELDS = ["dof", "n"] + [f"{k}_{s}" for k in ("r2", "rmse_nm", "nrmse", "pearson_r") for s in ("mean", "sd")]


def make_report(results_dirs, out_dir, *, names=None, calibration=None, decomposition=None, events=None,
                setup_events=None, window_s=6.0, progress=None, warn=None, setups=None) -> list[Path]:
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
    calibration : path-like or list of path-like, optional
        calibration.json files (or their directories). Each is shown on the page of the run computed
        with its calibrated model (found by the SHA-256 in the run's provenance); one calibration
        that matches no run is shown on the first page with a warning, several such are only in
        the tables. Every calibration gives rows of ``calibrations.csv`` (one per calibrated DOF:
        held out, fit, counts; :func:`~nmsctl.report.build.calibration_rows`) and, for a cohort, a
        section of ``cohort.html``.
    decomposition : path-like, optional
        A decomposition.h5 (or its directory) shown on the first run page.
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
    setups : list of path-like or None, optional
        Per run, the run setup it is reported as (None: a results directory named directly): the
        results must have been made from it (:func:`~nmsctl.report.data.read_run`).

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
    if not all((Path(d) / f).is_file() for d in results_dirs for f in ("results.h5", "metrics.json")):
        # the messages that say which command makes them, before anything is created; with the
        # problems of the other runs, so that one pass names every run that cannot be shown
        _read_runs(results_dirs, names, setups)
    if calibration is None:
        calibration = []
    elif isinstance(calibration, (str, os.PathLike)):
        calibration = [calibration]
    cals = [read_calibration(c) for c in calibration]
    _name_calibrations(cals)
    dec = read_decomposition(decomposition) if decomposition else None
    inputs = [Path(d).resolve() / f for d in results_dirs for f in ("results.h5", "metrics.json")]
    inputs += [Path(c["_path"]) for c in cals]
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
        runs = _read_runs(results_dirs, names, setups)
        for run in runs:
            for w in run.warnings:
                if warn:
                    warn(w)
        for i, run in enumerate(runs):
            run.events = ({t: list(events) for t in run.trials} if events is not None
                          else (setup_events[i] if setup_events else None))
        if events is not None and warn:
            _warn_events_outside(runs, events, warn)
        on_page = _place_calibrations(runs, cals, warn)
        rows = [row for r in runs for row in metric_rows(r)]
        links = {}
        for i, run in enumerate(runs):
            html = run_page(run, events=run.events, window_s=window_s, calibration=on_page.get(i),
                            decomposition=dec if i == 0 else None, progress=progress)
            (stage / f"{run.name}.html").write_text(html, encoding="utf-8")
            links[run.name] = f"{run.name}.html"
            written.append(f"{run.name}.html")
        write_csv(stage / "metrics.csv", rows, CSV_FIELDS)
        written.append("metrics.csv")
        cal_rows = [row for c in cals for row in calibration_rows(c, c["_name"])]
        if cals:
            write_csv(stage / "calibrations.csv", cal_rows, CALIBRATION_CSV_FIELDS)
            written.append("calibrations.csv")
        if len(runs) > 1:
            stats = cohort_stats(rows)
            write_csv(stage / "cohort_metrics.csv", stats, COHORT_FIELDS)
            if progress:
                progress("cohort")
            (stage / "cohort.html").write_text(cohort_page(runs, rows, stats, links, cal_rows), encoding="utf-8")
            written += ["cohort_metrics.csv", "cohort.html"]
    out = Path(out_dir).resolve()
    return [out / w for w in written]


def _read_runs(results_dirs, names, setups=None) -> list:
    """Every run read; the problems of all unreadable ones (a damaged results.h5 or metrics.json in
    a cohort) raised together, so one pass names each of them.
    """
    runs, issues = [], []
    for d, n, s in zip(results_dirs, names, setups or [None] * len(results_dirs), strict=True):
        try:
            runs.append(read_run(d, n, setup=s))
        except InputError as e:
            issues += e.issues
    if issues:
        raise DataFileError(issues)
    return runs


def _name_calibrations(cals) -> None:
    """``_name`` of each calibration: its directory's name, or its path when two share one; a
    calibration.json named twice is an error.
    """
    paths = [c["_path"] for c in cals]
    twice = sorted({p for p in paths if paths.count(p) > 1})
    if twice:
        raise InputError([Issue(p, None, "--calibration", "named twice; name each calibration once") for p in twice])
    names = [Path(p).parent.name for p in paths]
    for c, n in zip(cals, names):
        c["_name"] = n if names.count(n) == 1 else c["_path"]


def _place_calibrations(runs, cals, warn) -> dict:
    """{run index: calibration} for the run pages: each calibration on the page of the run made
    with its calibrated model; a single unmatched one on the first page, with the mismatch warning.
    """
    on_page = {}
    for c in cals:
        i, why = calibration_run(runs, c)
        if i is not None and i not in on_page:
            c["_warning"] = None
            on_page[i] = c
            continue
        if i is not None:
            w = (f"{c['_path']} and {on_page[i]['_path']} are both calibrations of the model of run {runs[i].name}; "
                 "the first is shown on its page, both are in calibrations.csv")
        elif len(cals) == 1:
            c["_warning"] = w = calibration_mismatch(runs[0], c)
            on_page[0] = c
        else:
            w = f"{c['_path']}: {why}; it is in calibrations.csv and the cohort page only"
        if w and warn:
            warn(w)
    return on_page


def _warn_events_outside(runs, events, warn) -> None:
    """--events times are for every trial: a trial that holds fewer than two of them gets no
    cycles from them, which the page says; say it on the terminal too, with the counts (times
    in milliseconds, or from another recording, are the usual cause).
    """
    import numpy as np

    ev = np.asarray(events, float)
    for run in runs:
        for tname, trial in run.trials.items():
            t = np.asarray(trial["time"], float)
            if not t.size:
                continue
            inside = int(np.count_nonzero((ev >= t[0]) & (ev <= t[-1])))
            if inside < 2:
                warn(f"--events: {inside} of the {ev.size} cycle start times fall inside trial {tname} of run "
                     f"{run.name} ({t[0]:g}-{t[-1]:g} s; the times run {ev.min():g}-{ev.max():g}), so it gets no "
                     "cycles from them; give the times in seconds of that trial's clock")
