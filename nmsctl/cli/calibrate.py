"""``nmsctl calibrate``: fit subject parameters to inverse-dynamics moments."""
from __future__ import annotations

import json
import time

import click

from nmsctl.cli.common import announce_compilation, error_boundary, info, output_option


@click.command()
@click.argument("setup", type=click.Path(dir_okay=False))
@output_option
@click.pass_context
@error_boundary
def calibrate(ctx, setup, output):
    """Calibrate the model of SETUP (an <nmsctlCalibration> XML file).

    Writes the calibrated model (same format as the input model, with a provenance block) and
    calibration.json (objective history, final parameters with bounds, R2/RMSE before and after).
    """
    from nmsctl.calibration.calibrate import calibrate as run_calibration
    from nmsctl.calibration.calibrate import summary_lines
    from nmsctl.io.commit import results_transaction
    from nmsctl.provenance import provenance
    from nmsctl.setup.calibrate_xml import read_calibration_setup
    from nmsctl.setup.model_xml import write_model_like_source

    t0 = time.perf_counter()
    s = read_calibration_setup(setup, results_dir=output)
    where = "-o" if output is not None else f"{setup}: <resultsDirectory>"
    announce_compilation(ctx)
    with results_transaction(s.results_dir, command="calibrate", inputs=[s.path, *s.input_files],
                             where=where) as stage:
        _calibrate(ctx, s, stage, t0, run_calibration, summary_lines, provenance, write_model_like_source)


def _calibrate(ctx, s, stage, t0, run_calibration, summary_lines, provenance, write_model_like_source):
    last = {"t": 0.0}

    def progress(step, n, best):
        now = time.perf_counter()
        if now - last["t"] > 2.0:
            last["t"] = now
            info(ctx, f"  [{step}] {n} evaluations, best objective {best:.5g}")

    result = run_calibration(s, progress=progress)
    prov = provenance(s.path, s.input_files, {"optimizer": s.optimizer, "tendon": s.tendon, "activation": s.activation})
    elapsed = time.perf_counter() - t0
    model_prov = {"calibration_setup": str(s.path.resolve()), "calibration_setup_sha256": prov["setup_sha256"],
                  "calibration_trials": " ".join(t.name for t in s.trials), "calibration_objective": f"{result.objective:.6g}",
                  "calibration_seconds": f"{elapsed:.1f}", "calibrated_by": f"nmsctl {prov['nmsctl_version']}",
                  "calibrated_utc": prov["created_utc"]}
    model_rel = s.calibrated_model.relative_to(s.results_dir)
    report = {"provenance": prov, "optimizer": s.optimizer, "options": s.optimizer_options,
              "calibrated_model": str(s.calibrated_model), "seconds": elapsed,
              "steps": [vars(st) for st in result.steps]}
    with open(stage / "calibration.json", "w") as fh:
        json.dump(report, fh, indent=2, default=float)
        fh.write("\n")
    write_model_like_source(result.model, stage / model_rel, model_prov)
    for line in summary_lines(result):
        info(ctx, line)
    info(ctx, f"wrote {s.calibrated_model} and {s.results_dir / 'calibration.json'} in {elapsed:.1f} s")
