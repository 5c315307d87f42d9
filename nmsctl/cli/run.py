"""``nmsctl run``: the forward neuromechanical model for every trial of a setup."""
from __future__ import annotations

import time

import click

from nmsctl.cli.common import (
    announce_compilation,
    check_option,
    error_boundary,
    info,
    output_option,
    print_template,
    print_template_option,
)
from nmsctl.cli.progress import Progress


@click.command()
@click.argument("setup", type=click.Path(dir_okay=False), required=False)
@output_option
@print_template_option("run", "run-setup")
@click.option("--print-model-template", "template", flag_value="model",
              help="Print a commented model template and exit.")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Model file to use instead of the setup's <model> (e.g. a calibrated model).")
@check_option
@click.pass_context
@error_boundary
def run(ctx, setup, output, template, model_path, check):
    """Run the forward model of SETUP (an <nmsctlRun> XML file).

    Writes per-quantity .sto files, results.h5 and metrics.json into the results directory.
    """
    if template:  # absolute paths to the example data
        print_template("run_template.xml" if template == "run" else "model_template.xml")
        return
    if setup is None:
        raise click.UsageError("missing SETUP (or use --print-template)")
    from nmsctl.io.commit import prepare_results_dir, results_transaction
    from nmsctl.io.results import write_run_results
    from nmsctl.pipeline import load_setup, run_setup
    from nmsctl.provenance import provenance
    from nmsctl.setup.run_xml import read_run_setup, setup_results_identity

    t0 = time.perf_counter()
    s = read_run_setup(setup, results_dir=output, model_path=model_path)
    where = "-o" if output is not None else f"{setup}: <resultsDirectory>"
    inputs = [s.path, *s.input_files]
    if check:
        prepare_results_dir(s.results_dir, where=where)
        model = s.model.subset(s.dofs) if s.dofs else s.model
        _, loaded = load_setup(s)  # every check that run makes before computing, for all trials at once
        for inputs in loaded:  # and the input warnings that run prints (clipped samples, units...)
            for w in inputs.warnings:
                info(ctx, f"warning: {w}")
        info(ctx, f"{setup}: OK ({len(s.trials)} trials, {len(model.mtus)} MTUs, DOFs {', '.join(model.dof_names)})")
        return
    announce_compilation(ctx)
    with results_transaction(s.results_dir, command="run", inputs=inputs, where=where) as stage:
        with Progress(ctx, len(s.trials), "run", unit="trial", bar=None if len(s.trials) > 1 else False) as bar:
            # a bar on a terminal, "run [i/n] trial" lines in logs; one trial needs neither
            results = run_setup(s, progress=(lambda i, n, name: bar.advance(s.trials[i - 1].name) if i else None)
                                if len(s.trials) > 1 else None)
            if len(s.trials) > 1:
                bar.advance(s.trials[-1].name)
        from nmsctl.calibration.uncertainty import add_bands

        ensemble = add_bands(s, results)  # a calibrated model with bootstrap replicates beside it
        if ensemble is not None:
            info(ctx, f"bands: {100 * ensemble['level']:g} % over {len(ensemble['replicates'])} calibration "
                      f"replicates ({ensemble['method']}): <quantity>_lower/_upper in results.h5 and .sto")
            if ensemble.get("prediction"):
                info(ctx, "prediction band of the joint moments (+ pooled residuals: "
                          f"{ensemble['prediction']['source']}): joint_moments_prediction_lower/_upper")
        # setup_results_sha256: what of the setup the results depend on (report: a setup given
        # <cycleStarts> after the run is still the one that made them)
        prov = provenance(s.path, s.input_files, {"tendon": s.tendon, "activation": s.activation,
                                                  "compatibility": s.compatibility or "none",
                                                  "mode": s.mode.kind if s.mode is not None else "openLoop",
                                                  "setup_results_sha256": setup_results_identity(s.path)})
        write_run_results(results, stage, prov, tendon=s.tendon, activation=s.activation,
                          write_sto_files=s.write_sto)
    for res in results:
        for w in res.warnings:
            info(ctx, f"warning: {w}")
        for dof, m in res.metrics.items():
            info(ctx, f"{res.name}  {dof:<16s} R2 {m['r2']:7.3f}  RMSE {m['rmse']:8.3f} N*m  NRMSE {m['nrmse']:6.3f}"
                 + (f"  in band {100 * m['band_coverage']:.0f} %" if "band_coverage" in m else "")
                 + (f", prediction band {100 * m['prediction_band_coverage']:.0f} %"
                    if "prediction_band_coverage" in m else ""))
    info(ctx, f"wrote {s.results_dir} ({len(results)} trials) in {time.perf_counter() - t0:.2f} s")
