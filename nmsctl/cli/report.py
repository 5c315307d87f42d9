"""``nmsctl report``: figures and metrics from run results, for one setup or a cohort."""
from __future__ import annotations

from pathlib import Path

import click

from nmsctl.cli.common import error_boundary, info, output_option


@click.command()
@click.argument("setups", nargs=-1, required=True, type=click.Path(dir_okay=False))
@output_option
@click.option("--results", "results_override", type=click.Path(file_okay=False), default=None,
              help="Results directory of a single setup (when it was run with -o).")
@click.pass_context
@error_boundary
def report(ctx, setups, output, results_override):
    """Plot and score the results of one or more run SETUPS (a cohort when several).

    Writes one PNG per trial (moments vs inverse dynamics, activations, joint stiffness) and
    metrics.csv into -o DIR (default: <results>/report).
    """
    from nmsctl.report import make_report
    from nmsctl.setup.run_xml import read_run_setup

    dirs = []
    for s in setups:
        setup = read_run_setup(s, results_dir=results_override if len(setups) == 1 else None)
        dirs.append(setup.results_dir)
    out = Path(output) if output else dirs[0] / "report"
    written = make_report(dirs, out)
    info(ctx, f"wrote {len(written)} files to {out}")
