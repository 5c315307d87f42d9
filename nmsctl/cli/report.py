"""``nmsctl report``: self-contained HTML report and metric tables of run results."""
from __future__ import annotations

from pathlib import Path

import click

from nmsctl.cli.common import FiniteFloat, error_boundary, info


def _read_events(path):
    """Cycle start times, one number per line (blank lines and # comments ignored)."""
    from nmsctl.check import parse_number
    from nmsctl.errors import InputError, Issue
    from nmsctl.io.text import TextProblem, decode_text

    p = Path(path)
    out, issues = [], []
    try:
        text = decode_text(p.read_bytes())
    except TextProblem as exc:
        raise InputError(Issue(p.resolve(), exc.line, "--events", f"{exc.reason}; save it as UTF-8 (or plain ASCII) "
                               "text, one cycle start time (s) per line")) from None
    for i, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].strip()
        if s:
            v = parse_number(s, "event time (s)", path=p.resolve(), line=i, element="--events", issues=issues)
            if v is not None:
                if out and v <= out[-1][1]:  # as <cycleStarts>: unsorted or repeated times are a mistake
                    issues.append(Issue(p.resolve(), i, "--events", f"event time {v:g} s is not after the one on "
                                        f"line {out[-1][0]} ({out[-1][1]:g} s); cycle start times must increase"))
                out.append((i, v))
    if not out and not issues:
        issues.append(Issue(p.resolve(), None, "--events", "no event times in the file; give one cycle start time "
                            "(s) per line"))
    if issues:
        raise InputError(issues)
    return [v for _, v in out]


@click.command()
@click.argument("setups", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), default=None,
              help="Where the report goes (default: <results directory>/report, of the first setup).")
@click.option("--results", "results_override", type=click.Path(file_okay=False), default=None,
              help="Results directory of a single setup, when it was run with -o.")
@click.option("--calibration", type=click.Path(), multiple=True,
              help="calibration.json (or its directory) to show: objective history, parameters and bounds, on the "
                   "page of the run made with its calibrated model; repeat for a cohort (calibrations.csv: held-out "
                   "and fit R² per calibration and DOF).")
@click.option("--decomposition", type=click.Path(), default=None,
              help="decomposition.h5 (or its directory) to show: raster, rates, SIL, MUAPs, CST vs force.")
@click.option("--events", type=click.Path(dir_okay=False, exists=True), default=None,
              help="Text file of cycle start times (s), one per line, for every trial (instead of the setups' "
                   "<cycleStarts> or cycles detected from the knee angle).")
@click.option("--window", "window_s", type=FiniteFloat(min=0.5), default=6.0, show_default=True,
              help="Length (s) of the selectable windows of the time view.")
@click.pass_context
@error_boundary
def report(ctx, setups, output, results_override, calibration, decomposition, events, window_s):
    """HTML report of the results of one or more run SETUPS (several: a cohort).

    Writes into -o DIR: <run>.html per setup (self-contained: figures inline, opens offline),
    metrics.csv (one row per run, trial and DOF: R2, RMSE, NRMSE, Pearson r), and for several
    setups cohort.html and cohort_metrics.csv (mean and sd per DOF in separate columns).
    SETUPS may also be results directories (with results.h5 and metrics.json). Calibration
    setups and calibration results directories among SETUPS count as --calibration (so a
    cohort's `results/*/` works): calibrations.csv, one row per calibration and DOF.
    """
    from nmsctl.cli.progress import Progress
    from nmsctl.errors import InputError, Issue
    from nmsctl.report import make_report
    from nmsctl.report.data import cycle_starts_from_setup
    from nmsctl.setup.run_xml import read_run_setup
    from nmsctl.setup.xml import parse_xml

    dirs, setup_events, calibrations, run_setups = [], [], list(calibration), []
    decompositions = []
    for s in setups:
        p = Path(s)
        if p.is_dir():
            if (p / "calibration.json").is_file() and not (p / "metrics.json").is_file():
                calibrations.append(p)  # a calibration's results among the runs' (a cohort's glob)
                continue
            if (p / "decomposition.h5").is_file() and not (p / "results.h5").is_file():
                decompositions.append(p)  # a decomposition's results among them (`results/*/`)
                continue
            dirs.append(p)
            setup_events.append(None)
            continue
        if parse_xml(p).getroot().tag == "nmsctlCalibration":
            from nmsctl.setup.calibrate_xml import read_calibration_setup

            calibrations.append(read_calibration_setup(p).results_dir / "calibration.json")
            continue
        run_setups.append(len(dirs))
        dirs.append(s)
        setup_events.append(None)  # its <cycleStarts>, once the run-setup reader has validated it
    if decompositions and (decomposition is not None or len(decompositions) > 1):
        raise InputError([Issue(d, None, "report", "holds a decomposition's results (decomposition.h5), and a report "
                                "shows one decomposition: name the one to show with --decomposition and leave the "
                                "other decomposition results out of SETUPS") for d in decompositions])
    if decompositions:
        decomposition = decompositions[0]  # shown on the first run's page, as --decomposition
    if not dirs:
        raise InputError([Issue(None, None, "report", "no run among SETUPS (only calibrations); name the run setups "
                                "or results directories to report, with the calibrations beside them")])
    if results_override is not None and (len(dirs) != 1 or not run_setups):
        raise InputError([Issue(None, None, "--results", f"names the results directory of a single run setup, but "
                                f"SETUPS hold {len(dirs)} runs ({len(run_setups)} of them setups); give the results "
                                "directories themselves as SETUPS instead")])
    setup_of = [None] * len(dirs)  # the setup each run is reported as: its results must be that setup's
    for k in run_setups:
        s = dirs[k]
        dirs[k] = read_run_setup(s, results_dir=results_override).results_dir
        setup_events[k] = cycle_starts_from_setup(s) or None
        setup_of[k] = Path(s)
    out = Path(output) if output else Path(dirs[0]) / "report"
    ev = _read_events(events) if events else None
    with Progress(ctx, total=None, desc="report", unit="part") as bar:
        written = make_report(dirs, out, calibration=calibrations, decomposition=decomposition, events=ev,
                              setup_events=setup_events, window_s=window_s, progress=lambda what: bar.advance(what),
                              warn=lambda w: info(ctx, f"warning: {w}"), setups=setup_of)
    for w in written:
        info(ctx, f"wrote {w}")
