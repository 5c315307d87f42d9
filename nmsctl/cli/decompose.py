"""``nmsctl decompose``: HD-EMG -> motor-unit discharges for every grid of a setup."""
from __future__ import annotations

import time
from pathlib import Path

import click

from nmsctl.cli.common import FiniteFloat, error_boundary, info, output_option


def _quick_setup(emg, fs, fmt, muscle, select, layout_code, bad, time_range, params, output):
    """A one-grid setup from the command-line options (same defaults as a setup file)."""
    from nmsctl.errors import SetupError
    from nmsctl.setup.decompose_xml import (
        DecomposeSetup,
        GridSpec,
        parameters_from_options,
        parse_channel_list,
    )

    path = Path(emg)
    if not path.is_file():
        raise SetupError.at(path, None, None, "EMG file not found; check the path")
    tr = None
    if time_range:
        try:
            a, b = (float(v) for v in time_range.replace(",", ":").split(":"))
        except ValueError:
            raise SetupError.at(None, None, "--time-range", f"'{time_range}' is not START:END in seconds (e.g. 2:30)") from None
        if not (0 <= a < b):
            raise SetupError.at(None, None, "--time-range", f"{a:g}:{b:g}: need 0 <= start < end")
        tr = (a, b)
    from nmsctl.check import check_name, safe_name

    if muscle is not None:
        check_name(muscle, "muscle name", element="--muscle")
    name = muscle or safe_name(path.stem)
    spec = GridSpec(name=name, muscle=muscle or name, file=path, fmt=fmt, fs=fs, select=select,
                    layout={"code": layout_code} if layout_code else {},
                    bad_channels=parse_channel_list(bad, element="--bad-channels") if bad else [],
                    time_range=tr, parameters=parameters_from_options(params))
    results = Path(output) if output else Path.cwd() / f"{path.stem}_decomposition"
    return DecomposeSetup(path=None, grids=[spec], results_dir=results, input_files=[path],
                          parameters=spec.parameters)


def _parse_params(values):
    from nmsctl.errors import SetupError

    out = {}
    for v in values:
        if "=" not in v:
            raise SetupError.at(None, None, "--param", f"'{v}' is not NAME=VALUE (e.g. --param silThreshold=0.88)")
        k, _, val = v.partition("=")
        out[k.strip()] = val.strip()
    return out


@click.command()
@click.argument("setup", type=click.Path(dir_okay=False), required=False)
@output_option
@click.option("--emg", "emg", type=click.Path(dir_okay=False), default=None,
              help="Quick look: decompose this EMG file (.mat, .h5, .csv) with the default parameters.")
@click.option("--fs", type=FiniteFloat(), default=None, help="Sampling rate in Hz (CSV without a time column; must match the file otherwise).")
@click.option("--format", "fmt", type=click.Choice(["otb-mat", "hdf5", "csv", "otb+"]), default=None,
              help="EMG file format (default: from the extension).")
@click.option("--muscle", default=None, help="Muscle name for the outputs (default: the file name).")
@click.option("--grid", "select", default=None, help="Grid of a multi-grid OTBiolab+ file (number, muscle or code).")
@click.option("--layout", "layout_code", default=None, help="Grid code when the file has no layout (e.g. GR08MM1305).")
@click.option("--bad-channels", "bad", default=None, help="Channels to leave out, counted from 1 (e.g. '12,40' or '1-4').")
@click.option("--time-range", "time_range", default=None, help="START:END in seconds.")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE",
              help="A setup parameter for --emg (e.g. silThreshold=0.88); repeatable.")
@click.option("--no-openhdemg", is_flag=True, help="Do not write the openhdemg JSON files.")
@click.option("--check", is_flag=True, help="Validate the setup, read its EMG files and make the checks the run makes first (rate, length, channels); decompose nothing.")
@click.option("--print-template", "template", is_flag=True, help="Print a commented decomposition-setup template and exit.")
@click.pass_context
@error_boundary
def decompose(ctx, setup, output, emg, fs, fmt, muscle, select, layout_code, bad, time_range, params,
              no_openhdemg, check, template):
    """Decompose HD-EMG into motor-unit discharges.

    SETUP is an <nmsctlDecompose> XML file (one or more grids); or use --emg FILE for a quick
    look at one file with the default parameters. Writes discharges.csv, units.csv, cst.sto,
    decomposition.h5 and <grid>_openhdemg.json into the results directory.
    """
    if template:
        from nmsctl.setup.decompose_xml import TEMPLATE

        click.echo(TEMPLATE, nl=False)
        return
    if setup is not None and emg is not None:
        raise click.UsageError("give either SETUP or --emg, not both")
    if setup is None and emg is None:
        raise click.UsageError("missing SETUP (or use --emg FILE, or --print-template)")
    from nmsctl.decomposition.cst import muscle_csts
    from nmsctl.decomposition.pipeline import decompose_setup
    from nmsctl.io.decomposition_out import write_decomposition_results
    from nmsctl.provenance import provenance

    t0 = time.perf_counter()
    if setup is not None:
        if params or fs or fmt or muscle or select or layout_code or bad or time_range:
            raise click.UsageError("--fs/--format/--muscle/--grid/--layout/--bad-channels/--time-range/--param go with --emg; "
                                   "put them in the setup file instead")
        from nmsctl.setup.decompose_xml import read_decompose_setup

        s = read_decompose_setup(setup, results_dir=output)
    else:
        s = _quick_setup(emg, fs, fmt, muscle, select, layout_code, bad, time_range, _parse_params(params), output)
    if check:
        recs = decompose_setup(s, load_only=True)
        for spec, rec in zip(s.grids, recs):
            info(ctx, f"{spec.name}: {rec.path.name}: {rec.n_channels} channels, {rec.fs:g} Hz, "
                      f"{rec.duration_s:.2f} s" + (f", grid {rec.grid.code or f'{rec.grid.rows}x{rec.grid.columns}'}" if rec.grid else ""))
        info(ctx, f"{setup or emg}: OK ({len(recs)} grid{'s' if len(recs) != 1 else ''})")
        return
    from nmsctl.io.commit import results_transaction

    where = "-o" if output is not None else (f"{setup}: <resultsDirectory>" if setup else "default results directory")
    inputs = [p for p in [s.path, *s.input_files] if p is not None]
    with results_transaction(s.results_dir, command="decompose", inputs=inputs, where=where) as stage:
        from nmsctl.cli.progress import Progress

        with Progress(ctx, len(s.grids), "decompose", unit="grid") as bar:
            # a grid done advances the bar (a line in logs); candidate counts with -v
            results = decompose_setup(s, progress=lambda name, msg: bar.advance(f"{name}: {msg}") if "units in" in msg
                                      else bar.detail(f"{name}: {msg}"))
        prov = provenance(s.path, s.input_files, {"command_kind": "decompose"})
        write_decomposition_results(results, stage, prov, csts=muscle_csts(results),
                                    openhdemg=s.write_openhdemg and not no_openhdemg,
                                    store_sources=s.write_sources)
    for res in results:
        d = res.decomposer  # excluded channels were already logged (as warnings) by the estimator
        sils = [u.sil for u in res.units]
        info(ctx, f"{res.name} ({res.muscle}): {len(res.units)} units"
                  + (f", SIL {min(sils):.2f}-{max(sils):.2f}" if sils else "")
                  + f", {d.n_candidates_} candidates, R={d.extension_factor_}, {d.n_components_} components"
                  + (f", {len(d.excluded_channels_)} channel(s) left out" if d.excluded_channels_ else "")
                  + (f", {d.powerline_:g} Hz power-line notch" if d.powerline_ else ""))
    info(ctx, f"wrote {s.results_dir} in {time.perf_counter() - t0:.1f} s")
