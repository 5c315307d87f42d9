"""``nmsctl calibrate``: fit subject parameters to inverse-dynamics moments."""
from __future__ import annotations

import json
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


@click.command()
@click.argument("setup", type=click.Path(dir_okay=False), required=False)
@output_option
@print_template_option("calibrate", "calibration-setup")
@check_option
@click.pass_context
@error_boundary
def calibrate(ctx, setup, output, template, check):
    """Calibrate the model of SETUP (an <nmsctlCalibration> XML file).

    Writes the calibrated model (same format as the input model, with a provenance block) and
    calibration.json (objective history, final parameters with bounds, R2/RMSE before and after,
    the identifiability report, and held-out R2/RMSE when the setup has <validation>).
    """
    if template:
        print_template("calibrate_template.xml")
        return
    if setup is None:
        raise click.UsageError("missing SETUP (or use --print-template)")
    from nmsctl.calibration.calibrate import calibrate as run_calibration
    from nmsctl.calibration.calibrate import summary_lines, validate
    from nmsctl.io.commit import results_transaction
    from nmsctl.provenance import provenance
    from nmsctl.setup.calibrate_xml import read_calibration_setup
    from nmsctl.setup.model_xml import write_model_like_source

    t0 = time.perf_counter()
    s = read_calibration_setup(setup, results_dir=output)
    where = "-o" if output is not None else f"{setup}: <resultsDirectory>"
    if check:
        _check(ctx, s, setup, where)
        return
    announce_compilation(ctx)
    with results_transaction(s.results_dir, command="calibrate", inputs=[s.path, *s.input_files],
                             where=where) as stage:
        _calibrate(ctx, s, stage, t0, run_calibration, summary_lines, validate, provenance,
                   write_model_like_source)


def _check(ctx, s, setup, where) -> None:
    """``calibrate --check``: every check calibrate makes before its work, then one OK line.

    The results directory, every trial's files and values (all problems at once), recorded
    moments for every step's DOFs, and a bootstrap the trials can support; the setup's and the
    trials' input warnings are printed as calibrate prints them.
    """
    from nmsctl.calibration.calibrate import preload_trials
    from nmsctl.io.commit import prepare_results_dir

    rd = prepare_results_dir(s.results_dir, where=where)
    inside = [p for p in [s.path, *s.input_files] if rd == p.resolve() or rd in p.resolve().parents]
    if inside:
        from nmsctl.errors import InputError, Issue

        raise InputError([Issue(None, None, None, f"input {p.resolve()} lies inside the results directory {rd}, "
                                "which this command replaces; move it or choose another results directory (-o)")
                          for p in inside])
    cache = {}
    preload_trials(s, s.model, cache)
    if s.uncertainty:
        from nmsctl.calibration.uncertainty import check_resamples, resampling

        resampling(s, cache)
        check_resamples(s, cache)
    warnings = list(dict.fromkeys(list(s.warnings) + [w for inputs in cache.values()
                                                      for w in getattr(inputs, "warnings", [])]))
    for w in warnings:
        info(ctx, f"warning: {w}")
    n_par = sum(len(st.parameters) for st in s.steps)
    dofs = list(dict.fromkeys(d for st in s.steps for d in st.dofs))
    info(ctx, f"{setup}: OK ({len(s.trials)} calibration trials, {len(s.validation_trials)} validation trials, "
              f"{len(s.steps)} steps, {n_par} parameters, DOFs {', '.join(dofs)})")


def _calibrate(ctx, s, stage, t0, run_calibration, summary_lines, validate, provenance, write_model_like_source):
    """Calibrate, validate, bootstrap; write everything below ``stage`` (the results directory to be)."""
    from nmsctl.cli.progress import Progress

    last = {"t": 0.0, "n": {}}
    bar = Progress(ctx, None, "calibrate", unit="eval")

    def progress(step, n, best):
        # evaluations counted per step label (each fold and replicate restarts its count)
        bar.advance(None, max(0, n - last["n"].get(step, 0)))
        last["n"][step] = n
        now = time.perf_counter()
        if bar._bar is None and now - last["t"] > 2.0:  # plain, timestamp-free lines in logs
            last["t"] = now
            info(ctx, f"  [{step}] {n} evaluations, best objective {best:.5g}")
        else:
            bar.detail(f"  [{step}] {n} evaluations, best objective {best:.5g}", level=2)

    for w in s.warnings:  # setup warnings before the work (they are kept in calibration.json too)
        info(ctx, f"warning: {w}")
    cache = {}
    if s.uncertainty:
        from nmsctl.calibration.calibrate import preload_trials
        from nmsctl.calibration.uncertainty import check_resamples, resampling

        preload_trials(s, s.model, cache)  # every trial's problems at once, before the cycle check
        resampling(s, cache)  # a cycle bootstrap the trials cannot support is refused before any work
        check_resamples(s, cache)  # and a trial bootstrap whose draws miss a DOF's moments
    with bar:
        result = run_calibration(s, progress=progress, cache=cache)
        if s.validation_trials or s.leave_one_trial_out:
            result.validation = validate(s, result, progress=progress, cache=cache)
    prov = provenance(s.path, s.input_files, {"optimizer": s.optimizer, "tendon": s.tendon, "activation": s.activation})
    elapsed = time.perf_counter() - t0
    model_prov = {"calibration_setup": str(s.path.resolve()), "calibration_setup_sha256": prov["setup_sha256"],
                  "calibration_trials": " ".join(t.name for t in s.trials), "calibration_objective": f"{result.objective:.6g}",
                  "calibration_seconds": f"{elapsed:.1f}", "calibrated_by": f"nmsctl {prov['nmsctl_version']}",
                  "calibrated_utc": prov["created_utc"]}
    model_file = stage / s.calibrated_model.relative_to(s.results_dir)  # moves to s.calibrated_model
    report = {"provenance": prov, "optimizer": s.optimizer, "options": s.optimizer_options,
              "force_velocity_scale": s.force_velocity_scale,
              # the scale the calibrated model's curve carries: the setup's times an earlier one
              "model_force_velocity_scale": _model_fv_scale(s.model, s.force_velocity_scale),
              "calibrated_model": str(s.calibrated_model), "seconds": elapsed,
              "steps": [vars(st) for st in result.steps], "validation": result.validation,
              "plausibility": result.plausibility}
    write_model_like_source(result.model, model_file, model_prov)
    if s.uncertainty:
        from nmsctl.calibration.uncertainty import bootstrap, write_sidecar

        ensemble = bootstrap(s, s.uncertainty["bootstrap"], seed=s.uncertainty["seed"],
                             level=s.uncertainty["level"], progress=progress, cache=cache)
        info(ctx, f"bootstrap: {len(ensemble['replicates'])} replicate calibrations ({ensemble['method']}: "
                  f"{ensemble['over_reason']}); bands in nmsctl run --model {s.calibrated_model}")
        for trial, c in ensemble.get("cycles", {}).items():
            info(ctx, f"  {trial}: {len(c['boundaries_s'])} cycles resampled, {c['frames_outside_cycles_weight_1']} "
                      "frames outside complete cycles kept with weight 1")
        if s.validation_trials:
            cov, pred_cov = _coverage(s, result.model, ensemble, cache)
            report["validation"]["band_coverage"] = cov
            report["validation"]["prediction_band_coverage"] = pred_cov
            for trial, dofs in cov.items():
                info(ctx, "  band coverage on " + trial + ": " +
                     ", ".join(f"{d} {100 * c:.0f} %" for d, c in dofs.items()) + "; prediction band: " +
                     (", ".join(f"{d} {100 * c:.0f} %" for d, c in pred_cov[trial].items()) or "none (no residuals)"))
        write_sidecar(ensemble, model_file)
        report["bootstrap"] = ensemble
    # the trials' input warnings (clipped excitation samples, angles outside the splines, frames the
    # excitations do not cover...), once each: the calibration fits on those inputs as a run would
    warnings = list(dict.fromkeys(list(s.warnings) + [w for inputs in cache.values()
                                                      for w in getattr(inputs, "warnings", [])]))
    # input and setup warnings; the muscles' plausibility warnings are in report["plausibility"]
    # and printed with the summary below
    report["warnings"] = warnings
    with open(stage / "calibration.json", "w") as fh:
        json.dump(report, fh, indent=2, default=float)
        fh.write("\n")
    for w in warnings[len(dict.fromkeys(s.warnings)):]:  # the trials' (the setup's came first)
        info(ctx, f"warning: {w}")
    for line in summary_lines(result):
        info(ctx, line)
    info(ctx, f"wrote {s.calibrated_model} and {s.results_dir / 'calibration.json'} in {elapsed:.1f} s")


def _coverage(s, model, ensemble, cache) -> tuple[dict, dict]:
    """Fraction of held-out frames whose recorded moment lies in the bootstrap band, per DOF, and
    in the prediction band (DOFs without pooled residuals, or without a recorded moment in the
    trial, left out).
    """
    import numpy as np  # here, not at the top: `nmsctl --help` and `--check` need no numpy from this module

    from nmsctl.calibration.calibrate import calibrated_dofs, trial_inputs
    from nmsctl.calibration.uncertainty import bands, coverage

    dofs = calibrated_dofs(s)
    out, pred = {}, {}
    for trial in s.validation_trials:
        inputs = trial_inputs(s, trial, model, dofs, cache)
        b = bands(inputs, model.subset(dofs), ensemble, tendon=s.tendon, activation_model=s.activation,
                  tolerance=s.tolerance)
        cols = [inputs.dof_names.index(d) for d in dofs]
        cov = coverage(b["joint_moments_lower"][:, cols], b["joint_moments_upper"][:, cols],
                       inputs.recorded_moments[:, cols])
        # DOFs without a recorded moment in the trial are left out (NaN coverage), as in score()
        out[trial.name] = {d: c for d, c in zip(dofs, cov) if np.isfinite(c)}
        if "joint_moments_prediction_lower" not in b:  # no DOF with pooled residuals
            pred[trial.name] = {}
            continue
        lo, hi = b["joint_moments_prediction_lower"][:, cols], b["joint_moments_prediction_upper"][:, cols]
        cov = coverage(lo, hi, inputs.recorded_moments[:, cols])
        pred[trial.name] = {d: c for k, (d, c) in enumerate(zip(dofs, cov))
                            if np.isfinite(c) and np.isfinite(lo[:, k]).any()}
    return out, pred


def _model_fv_scale(model, default: float) -> float:
    """The force-velocity scale ``model``'s curve carries (its ``forceVelocityScale`` provenance
    item, which :meth:`~nmsctl.model.Model.with_force_velocity_scale` sets to the product of the
    scales; ``default`` without one).
    """
    try:
        return float(model.provenance.get("forceVelocityScale", default))
    except (TypeError, ValueError):
        return float(default)
