"""``nmsctl`` command-line entry point (a thin click layer over the library)."""
from __future__ import annotations

import click

import nmsctl
from nmsctl._version import __version__
from nmsctl.cli.common import configure_logging, info, install_signal_handlers


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "-V", "--version", prog_name="nmsctl")
@click.option("-v", "--verbose", count=True, help="More output (repeat for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors.")
@click.pass_context
def cli(ctx, verbose, quiet):
    """Neural-data-driven neuromusculoskeletal modelling.

    \b
    nmsctl run SETUP.xml         forward model: activations, MTU states, moments, stiffness
    nmsctl decompose SETUP.xml   HD-EMG -> motor-unit discharges and cumulative spike trains
    nmsctl simulate hdemg ...    synthetic HD-EMG with ground truth
    nmsctl calibrate SETUP.xml   subject-specific calibration against inverse dynamics
    nmsctl report SETUP.xml ...  HTML report and metrics of run results (several setups: a cohort)
    nmsctl batch SETUP.xml ... -j N        many setups on this machine, past failures
    nmsctl slurm SETUP.xml ... -o jobs/    a SLURM job array, one task per setup
    nmsctl import-osim MODEL.osim --dofs ... -o model.xml   OpenSim model -> nmsctl model
    nmsctl import-ceinms-rt SUBJECT.xml --splines DIR -o model.xml
    nmsctl analyze units|coherence|synergies|twitch ...   motor-unit analyses
    nmsctl warmup                compile and cache the numerical kernels (once per machine)
    """
    verbosity = -1 if quiet else verbose
    ctx.obj = {"verbosity": verbosity}
    configure_logging(verbosity)
    install_signal_handlers()
    if nmsctl.NUMBA_CACHE_REDIRECT is not None and ctx.invoked_subcommand != "warmup":  # warmup refuses it
        wanted, reason, used = nmsctl.NUMBA_CACHE_REDIRECT
        info(ctx, f"warning: the kernel cache folder {wanted} cannot be written ({reason}); compiled kernels are "
                  f"cached in {used} instead, kept only as long as that folder (set NUMBA_CACHE_DIR to a "
                  "writable folder)")


from nmsctl.cli.batch import batch  # noqa: E402
from nmsctl.cli.calibrate import calibrate  # noqa: E402
from nmsctl.cli.decompose import decompose  # noqa: E402
from nmsctl.cli.importing import import_ceinms_rt, import_osim  # noqa: E402
from nmsctl.cli.report import report  # noqa: E402
from nmsctl.cli.run import run  # noqa: E402
from nmsctl.cli.simulate import simulate  # noqa: E402
from nmsctl.cli.slurm import slurm  # noqa: E402

cli.add_command(run)
cli.add_command(calibrate)
cli.add_command(decompose)
cli.add_command(simulate)
cli.add_command(report)
cli.add_command(batch)
cli.add_command(slurm)
cli.add_command(import_osim)
cli.add_command(import_ceinms_rt)
from nmsctl.cli.analyze import analyze  # noqa: E402

cli.add_command(analyze)
from nmsctl.cli.warmup import warmup  # noqa: E402

cli.add_command(warmup)
