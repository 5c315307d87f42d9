"""``nmsctl calibrate``: fit subject parameters to inverse-dynamics moments."""
from __future__ import annotations

import json
import time

import click

from nmsctl.cli.common import error_boundary, info, output_option


@click.command()
@click.argument("setup", type=click.Path(dir_okay=False))
@output_option
@click.pass_context
@error_boundary
def calibrate(ctx, setup, output):
    """Calibrate the model of SETUP (an <nmsctlCalibration> XML file).

    Writes the calibrated model (same format as the input model, with a provenance block) and
    calibration.json (objective history, final parameters with bounds, R2/RMSE before and after,
    the identifiability report, and held-out R2/RMSE when the setup has <validation>).
    """
    from nmsctl.calibration.calibrate import calibrate as run_calibration
    from nmsctl.calibration.calibrate import summary_lines, validate
    from nmsctl.io.atomic import atomic_write
    from nmsctl.provenance import provenance
    from nmsctl.setup.calibrate_xml import read_calibration_setup
    from nmsctl.setup.model_xml import write_model_like_source

    t0 = time.perf_counter()
    s = read_calibration_setup(setup, results_dir=output)
    last = {"t": 0.0}

    def progress(step, n, best):
        now = time.perf_counter()
        if now - last["t"] > 2.0:
            last["t"] = now
            info(ctx, f"  [{step}] {n} evaluations, best objective {best:.5g}")

    cache = {}
    result = run_calibration(s, progress=progress, cache=cache)
    if s.validation_trials or s.leave_one_trial_out:
        result.validation = validate(s, result, progress=progress, cache=cache)
    prov = provenance(s.path, s.input_files, {"optimizer": s.optimizer, "tendon": s.tendon, "activation": s.activation})
    elapsed = time.perf_counter() - t0
    model_prov = {"calibration_setup": str(s.path.resolve()), "calibration_setup_sha256": prov["setup_sha256"],
                  "calibration_trials": " ".join(t.name for t in s.trials), "calibration_objective": f"{result.objective:.6g}",
                  "calibration_seconds": f"{elapsed:.1f}", "calibrated_by": f"nmsctl {prov['nmsctl_version']}",
                  "calibrated_utc": prov["created_utc"]}
    s.results_dir.mkdir(parents=True, exist_ok=True)
    s.calibrated_model.parent.mkdir(parents=True, exist_ok=True)
    report = {"provenance": prov, "optimizer": s.optimizer, "options": s.optimizer_options,
              "calibrated_model": str(s.calibrated_model), "seconds": elapsed,
              "steps": [vars(st) for st in result.steps], "validation": result.validation}
    with atomic_write(s.results_dir / "calibration.json") as fh:
        json.dump(report, fh, indent=2, default=float)
        fh.write("\n")
    write_model_like_source(result.model, s.calibrated_model, model_prov)
    for line in summary_lines(result):
        info(ctx, line)
    info(ctx, f"wrote {s.calibrated_model} and {s.results_dir / 'calibration.json'} in {elapsed:.1f} s")
