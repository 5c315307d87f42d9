"""Run a calibration: load the trials once per step, search, apply, score before and after."""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from nmsctl import metrics
from nmsctl.calibration.objective import CalibrationProblem
from nmsctl.calibration.optimizers import least_squares_multistart, simulated_annealing
from nmsctl.calibration.parameters import ParameterSpace
from nmsctl.calibration.plausibility import plausibility
from nmsctl.calibration.plausibility import summary_lines as plausibility_lines
from nmsctl.errors import Issue, SetupError
from nmsctl.model import MTU_PARAMETERS, Model
from nmsctl.pipeline import curve_set, load_trial, load_trials, simulate
from nmsctl.setup.calibrate_xml import CalibrationSetup


@dataclass
class StepResult:
    """Outcome of one calibration step."""

    name: str
    dofs: list[str]
    objective_start: float
    objective: float
    n_evaluations: int
    seconds: float
    parameters: list[dict]
    history: list[dict]
    metrics_before: dict
    metrics_after: dict
    optimizer: str
    message: str = ""
    identifiability: dict = field(default_factory=dict)
    #: labels held at the model's values in the refit (``unidentifiable="hold"``), flagged by the
    #: first fit's identifiability report; empty otherwise
    held: list = field(default_factory=list)


@dataclass
class CalibrationResult:
    """The calibrated model and what each step and the validation found."""

    model: Model
    steps: list[StepResult] = field(default_factory=list)
    #: held-out scores (see :func:`validate`); empty without ``<validation>``
    validation: dict = field(default_factory=dict)
    #: the calibrated muscles' operating ranges, passive force and parameters at a bound on the
    #: calibration trials (:func:`nmsctl.calibration.plausibility.plausibility`); empty when not
    #: computed (folds, bootstrap replicates)
    plausibility: dict = field(default_factory=dict)

    @property
    def objective(self) -> float:
        """The last step's final objective (NaN without steps)."""
        return self.steps[-1].objective if self.steps else float("nan")


def _scores(problem: CalibrationProblem, z) -> dict:
    out = {}
    for trial, pred in zip(problem.trials, problem.moments(z)):
        cols = [trial.dof_names.index(d) for d in problem.dofs]
        out[trial.name] = metrics.moment_metrics(trial.time, pred, trial.recorded_moments[:, cols], problem.dofs)
    return out


def trial_inputs(setup: CalibrationSetup, trial, model: Model, dofs, cache: dict | None = None):
    """A trial's inputs on the MTUs spanning ``dofs`` of ``model``.

    Kinematics and excitations do not depend on the calibrated parameters, so with a ``cache``
    dict each trial is loaded once per DOF set and MTU set (cross-validation folds, bootstrap
    replicates and scoring share it).
    """
    sub = model.subset(dofs)
    key = (trial.name, tuple(dofs), tuple(sub.mtu_names))
    if cache is not None and key in cache:
        return cache[key]
    inputs = load_trial(setup.run_setup(), trial, sub)
    if cache is not None:
        cache[key] = inputs
    return inputs


def preload_trials(setup: CalibrationSetup, model: Model, cache: dict, *, require_moments: bool = True) -> None:
    """Read and check every trial of every step (and the validation trials) before any work.

    All problems of all trials are reported at once (:func:`nmsctl.pipeline.load_trials`), and the
    loaded inputs fill ``cache`` for :func:`trial_inputs`. With ``require_moments``, a step DOF
    that no calibration trial has recorded moments for is a problem too (:func:`missing_moments`);
    cross-validation folds and bootstrap replicates, subsets of checked trials, skip that check.
    """
    trials = list(setup.trials) + list(getattr(setup, "validation_trials", []) or [])
    for step in setup.steps:
        sub = model.subset(step.dofs)
        todo = [t for t in trials if (t.name, tuple(step.dofs), tuple(sub.mtu_names)) not in cache]
        for t, inputs in zip(todo, load_trials(setup.run_setup(), todo, sub)):
            cache[(t.name, tuple(step.dofs), tuple(sub.mtu_names))] = inputs
    issues = []
    for step in setup.steps if require_moments else []:
        sub = model.subset(step.dofs)
        loaded = [cache[(t.name, tuple(step.dofs), tuple(sub.mtu_names))] for t in setup.trials]
        found = missing_moments(setup, step, loaded)
        issues += found
        if not found and getattr(setup, "leave_one_trial_out", False):
            issues += _fold_missing_moments(setup, step, loaded)
    if issues:
        raise SetupError(issues)


def _has_moments(inputs, dof) -> bool:
    return (dof in inputs.dof_names and inputs.recorded_moments is not None
            and not np.all(np.isnan(inputs.recorded_moments[:, inputs.dof_names.index(dof)])))


def _fold_missing_moments(setup: CalibrationSetup, step, loaded) -> list[Issue]:
    """Problems: step DOFs whose moments only one calibration trial has, so that the
    leave-one-trial-out fold without it would fit nothing there (and report its parameters at the
    start values as if calibrated).
    """
    issues = []
    for d in step.dofs:
        having = [t.name for t, inputs in zip(setup.trials, loaded) if _has_moments(inputs, d)]
        if len(having) == 1:
            issues.append(Issue(setup.path, step.line, f"step name='{step.name}'",
                                f"DOF '{d}' has recorded moments only in trial '{having[0]}', so the "
                                f"leave-one-trial-out fold without '{having[0]}' cannot fit it; give another "
                                f"calibration trial '{d}' moments, remove '{d}' from this step's <dofs>, or "
                                "set leaveOneTrialOut=\"false\""))
    return issues


def missing_moments(setup: CalibrationSetup, step, loaded) -> list[Issue]:
    """Problems: DOFs of ``step`` that no calibration trial (``loaded``, their inputs) has moments for.

    Such a DOF adds nothing to the objective (its scale is 0), so the parameters that only it
    determines would silently keep their start values; a misnamed column is the usual cause.
    """
    issues = []
    for d in step.dofs:
        if any(_has_moments(t, d) for t in loaded):
            continue
        files = sorted({m.file.name for t in setup.trials for m in t.moments})
        issues.append(Issue(setup.path, step.line, f"step name='{step.name}'",
                            f"DOF '{d}' has no recorded moment in any calibration trial (looked for '{d}', "
                            f"'{d}_moment', '{d}_force' in {', '.join(files)}); add the column, map it with "
                            f"<dof name=... column=.../> inside <jointMoments>, or remove '{d}' from this step's <dofs>"))
    return issues


def build_problem(setup: CalibrationSetup, step, model: Model, trials=None, cache=None,
                  frame_weights=None, held=()) -> CalibrationProblem:
    """The step's problem on ``model`` (its trials loaded on the step's MTUs and DOFs).

    ``trials`` defaults to the setup's calibration trials; ``cache`` (a dict) keeps loaded
    trial inputs between calls; ``frame_weights`` (one array or None per trial) weight the
    frames in the objective (:class:`CalibrationProblem`); ``held``: parameter labels kept at
    the model's values.
    """
    step_model = model.subset(step.dofs)
    loaded = [trial_inputs(setup, t, model, step.dofs, cache) for t in (setup.trials if trials is None else trials)]
    space = ParameterSpace(step_model, step.parameters, held=held)
    return CalibrationProblem(space, loaded, step.dofs, curve_set(model), tendon=setup.tendon,
                              activation_model=setup.activation, dof_weights=step.dof_weights,
                              fibre_band=step.fibre_band, fibre_weight=step.fibre_weight,
                              failure_weight=step.failure_weight, tolerance=setup.tolerance,
                              prior_weight=step.prior_weight, frame_weights=frame_weights)


def calibrated_dofs(setup: CalibrationSetup) -> list[str]:
    """Every DOF fitted by some step, in model order."""
    fitted = {d for st in setup.steps for d in st.dofs}
    return [d for d in setup.model.dof_names if d in fitted]


def score(setup: CalibrationSetup, model: Model, trials, dofs=None, cache=None) -> dict:
    """Per-trial, per-DOF R², RMSE … of ``model``'s predicted moments (``{trial: {dof: metrics}}``).

    Only DOFs with recorded moments in a trial are scored there.
    """
    dofs = calibrated_dofs(setup) if dofs is None else list(dofs)
    out = {}
    for trial in trials:
        inputs = trial_inputs(setup, trial, model, dofs, cache)
        pred = simulate(inputs, model.subset(dofs), tendon=setup.tendon, activation_model=setup.activation,
                        tolerance=setup.tolerance)["joint_moments"]
        cols = [inputs.dof_names.index(d) for d in dofs]
        rec = inputs.recorded_moments[:, cols]
        keep = [i for i in range(len(cols)) if not np.all(np.isnan(rec[:, i]))]
        out[trial.name] = metrics.moment_metrics(inputs.time, pred[:, cols][:, keep], rec[:, keep],
                                                 [dofs[i] for i in keep])
    return out


def mean_scores(per_trial: dict) -> dict:
    """Mean R² and RMSE per DOF over trials (``{dof: {"r2", "rmse", "n_trials"}}``)."""
    by_dof: dict[str, list] = {}
    for dofs in per_trial.values():
        for d, m in dofs.items():
            by_dof.setdefault(d, []).append(m)
    return {d: {"r2": float(np.mean([m["r2"] for m in ms])), "rmse": float(np.mean([m["rmse"] for m in ms])),
                "n_trials": len(ms)} for d, ms in by_dof.items()}


def validate(setup: CalibrationSetup, result: CalibrationResult, progress=None, cache=None) -> dict:
    """Held-out prediction: the calibrated model on the validation trials, and/or
    leave-one-trial-out (each calibration trial predicted by a calibration on the others).

    Returns
    -------
    dict
        ``validation_trials``: ``{trial: {dof: metrics}}`` of ``result.model``;
        ``leave_one_trial_out``: ``{trial: {dof: metrics}}`` with each trial scored by the model
        calibrated without it, plus ``folds`` (trials, evaluations, seconds, objective and
        calibrated values per fold, in the full calibration's units: :func:`fold_values`) and
        ``parameter_stability`` (:func:`fold_stability`);
        ``validation_trials_mean`` / ``leave_one_trial_out_mean``: per DOF mean R², RMSE.
    """
    cache = {} if cache is None else cache
    out = {}
    if setup.validation_trials:
        per = score(setup, result.model, setup.validation_trials, cache=cache)
        out["validation_trials"] = per
        out["validation_trials_mean"] = mean_scores(per)
    if setup.leave_one_trial_out:
        per, folds = {}, []
        for held in setup.trials:
            rest = [t for t in setup.trials if t.name != held.name]
            fold = calibrate(replace(setup, trials=rest, validation_trials=[], leave_one_trial_out=False),
                             progress=(lambda s, n, b, h=held.name: progress(f"without {h}: {s}", n, b))
                             if progress else None, cache=cache, identify=False, require_moments=False)
            per[held.name] = score(setup, fold.model, [held], cache=cache)[held.name]
            folds.append({"held_out": held.name, "trials": [t.name for t in rest],
                          "objective": fold.objective, "evaluations": sum(st.n_evaluations for st in fold.steps),
                          "seconds": sum(st.seconds for st in fold.steps), "parameters": fold_values(result, fold)})
        out["leave_one_trial_out"] = per
        out["leave_one_trial_out_mean"] = mean_scores(per)
        out["folds"] = folds
        if len(folds) >= 2:
            out["parameter_stability"] = fold_stability(result, [f["parameters"] for f in folds])
    return out


#: share of its bounds that a parameter's 95 % jackknife interval (± 1.96 standard errors over the
#: leave-one-trial-out folds) may span before it is reported as not determined across trials
JACKKNIFE_INTERVAL_LIMIT = 0.5


def _parameter_rows(result: CalibrationResult) -> dict[str, tuple[int, dict]]:
    """``{name: (step index, row)}`` of every calibrated parameter, the last step's row of each.

    A label names one parameter when every step that has it calibrates the same MTUs; a global or
    grouped parameter has the same label in steps over different DOFs (so different MTUs), and
    each of those is its own parameter, named ``"<label> (step <step name>)"``.
    """
    sets = {}
    for st in result.steps:
        for row in st.parameters:
            sets.setdefault(row["parameter"], set()).add(frozenset(row.get("mtus", [])))
    out = {}
    for i, st in enumerate(result.steps):
        for row in st.parameters:
            label = row["parameter"]
            out[label if len(sets[label]) == 1 else f"{label} (step {st.name})"] = (i, row)
    return out


def _final_values(result: CalibrationResult) -> dict[str, float]:
    """Each calibrated parameter's final value (a later step's value of the same parameter wins)."""
    return {key: float(row["value"]) for key, (_, row) in _parameter_rows(result).items()}


def fold_values(result: CalibrationResult, fold: CalibrationResult) -> dict[str, float]:
    """A leave-one-trial-out fold's calibrated values in the full calibration's units.

    An absolute parameter's value is the fold's. A relative one is a factor of the model its step
    started from; when an earlier step calibrated the same attribute of its MTUs, that start
    differs between the fold and the full calibration (and between folds), so the fold's own
    factor is not comparable: its value is then the full calibration's factor times the mean
    ratio fold / full of the MTUs' final values (the factor that takes the full calibration's
    start of that step to the fold's values). A shift in optimal fibre lengths (``fibre_lengths``)
    is likewise the full calibration's shift plus the MTUs' mean (fold − full) / l0. A relative
    parameter whose attribute a later step recalibrates as well cannot be recovered from the final
    models and is left out.

    Parameters
    ----------
    result, fold : CalibrationResult
        The calibration on every trial and one fold's (same setup, so the same parameters).

    Returns
    -------
    dict
        ``{name: value}`` for the last step that calibrates each parameter (names as in
        :func:`_parameter_rows`).
    """
    last = _parameter_rows(result)
    raw = _final_values(fold)
    full_mtus = {m.name: m for m in result.model.mtus}
    fold_mtus = {m.name: m for m in fold.model.mtus}

    def touches(steps, attr, mtus):
        return any(MTU_PARAMETERS.get(r.get("name")) == attr and mtus & set(r.get("mtus", []))
                   for st in steps for r in st.parameters)

    out = {}
    for label, (i, row) in last.items():
        if label not in raw:
            continue
        attr = MTU_PARAMETERS.get(row.get("name"))
        mtus = set(row.get("mtus", []))
        if row.get("mode") not in ("relative", "fibre_lengths") or attr is None \
                or not touches(result.steps[:i], attr, mtus):
            out[label] = raw[label]  # the same start in every fold
            continue
        if touches(result.steps[i + 1:], attr, mtus):
            continue
        if row.get("mode") == "fibre_lengths":  # a shift in l0: the mean shift fold - full, in l0
            shifts = [(getattr(fold_mtus[m], attr) - getattr(full_mtus[m], attr)) / full_mtus[m].optimal_fibre_length
                      for m in row["mtus"] if m in fold_mtus and m in full_mtus]
            out[label] = float(row["value"]) + float(np.mean(shifts)) if shifts else raw[label]
            continue
        ratios = [getattr(fold_mtus[m], attr) / getattr(full_mtus[m], attr) for m in row["mtus"]
                  if m in fold_mtus and m in full_mtus and getattr(full_mtus[m], attr) != 0]
        out[label] = float(row["value"]) * float(np.mean(ratios)) if ratios else raw[label]
    return out


def fold_stability(result: CalibrationResult, per_fold: list[dict]) -> dict:
    """How much each calibrated parameter moves when one calibration trial is left out.

    The leave-one-trial-out folds are a jackknife over trials: the local (Jacobian) report of
    :func:`identifiability` says what one fit's data determine, this says whether another subset
    of the trials gives the same value (a per-MTU tendon slack length fitted on one task can be
    well determined locally and still not transfer). Per parameter: the full calibration's value
    and bounds (of the last step that calibrates it), the folds' minimum and maximum, their range
    as a share of the bounds, the jackknife standard error sqrt((n-1)/n · Σ(θ_i − θ̄)²) in the
    parameter's units, and ``stable``: the ± 1.96 standard-error interval spans at most
    :data:`JACKKNIFE_INTERVAL_LIMIT` of the bounds. (Folds share all but one trial, so their
    range understates how much one trial's value varies; the jackknife scales it back.)

    Parameters
    ----------
    result : CalibrationResult
        The calibration on every trial.
    per_fold : list of dict
        Each fold's values in the full calibration's units (:func:`fold_values`).

    Returns
    -------
    dict
        ``parameters`` (list, in the full calibration's order), ``unstable`` (labels),
        ``left_out`` (labels with fewer than two comparable fold values, see
        :func:`fold_values`), ``n_folds``, ``interval_limit``.
    """
    rows = {key: row for key, (_, row) in _parameter_rows(result).items()}  # the last step's bounds
    n = len(per_fold)
    params, unstable, left_out = [], [], []
    for label, row in rows.items():
        v = np.array([f[label] for f in per_fold if label in f], dtype=float)
        if v.size < 2:
            left_out.append(label)
            continue
        span = float(row["upper"]) - float(row["lower"])
        share = float((v.max() - v.min()) / span) if span > 0 else 0.0
        se = float(np.sqrt((v.size - 1) / v.size * np.sum((v - v.mean()) ** 2)))
        ok = bool(2 * 1.96 * se <= JACKKNIFE_INTERVAL_LIMIT * span)
        if not ok:
            unstable.append(label)
        params.append({"parameter": label, "value": float(row["value"]), "lower": float(row["lower"]),
                       "upper": float(row["upper"]), "fold_min": float(v.min()), "fold_max": float(v.max()),
                       "fold_range_share": share,
                       "jackknife_std_error": se, "stable": ok})
    return {"parameters": params, "unstable": unstable, "left_out": left_out, "n_folds": n,
            "interval_limit": JACKKNIFE_INTERVAL_LIMIT}


def calibrate(setup: CalibrationSetup, progress=None, *, cache=None, identify=True,
              frame_weights=None, require_moments=True) -> CalibrationResult:
    """Calibrate every step in order; each step starts from the previous step's model.

    Parameters
    ----------
    setup : CalibrationSetup
    progress : callable, optional
        ``progress(step_name, n_evaluations, best_objective)`` for long runs.
    cache : dict, optional
        Loaded trial inputs shared between calls (cross-validation folds).
    identify : bool
        Compute the identifiability report of every step from its final Jacobian, and the
        plausibility report of the calibrated model (:attr:`CalibrationResult.plausibility`).
    frame_weights : list of (ndarray or None), optional
        Per calibration trial (in ``setup.trials`` order), a weight per frame in every step's
        objective (the cycle bootstrap's multiplicities); None: every frame counts once.
    require_moments : bool
        Refuse a step DOF without recorded moments in every calibration trial
        (:func:`preload_trials`); False for folds and replicates of a checked setup.
    """
    model = setup.model
    cache = {} if cache is None else cache
    preload_trials(setup, model, cache, require_moments=require_moments)
    result = CalibrationResult(model=model)
    for step in setup.steps:
        t0 = time.perf_counter()
        problem = build_problem(setup, step, model, cache=cache, frame_weights=frame_weights)
        z0 = problem.space.start()
        j0 = float(problem.objective(z0[None])[0])
        before = _scores(problem, z0)
        report = (lambda n, best, s=step.name: progress(s, n, best)) if progress else None
        found = _search(setup, problem, z0, report)
        z = found.z if found.objective <= j0 else z0  # never return something worse than the start
        n_evaluations, held = problem.n_evaluations, []
        if getattr(step, "unidentifiable", "free") == "hold":
            held = identifiability(problem, z)["not_identifiable"]
        if held:
            # The data cannot determine these (zero sensitivity, or a partner they trade off
            # against): hold them at the model's values and refit the others from the first fit.
            first = dict(zip(problem.space.labels, z))
            problem = build_problem(setup, step, model, cache=cache, frame_weights=frame_weights, held=held)
            z_start = np.array([first[label] for label in problem.space.labels])
            label = f"{step.name} (held {len(held)})"
            refit_report = (lambda n, best, s=label: progress(s, n, best)) if progress else None
            refit = _search(setup, problem, z_start, refit_report, starts=1)
            z_held0 = problem.space.start()
            j_held0 = float(problem.objective(z_held0[None])[0])  # the model itself (= j0)
            z, found = (refit.z if refit.objective <= j_held0 else z_held0), refit
            found.history = [dict(h, stage="refit, unidentifiable held") for h in found.history]
            n_evaluations += problem.n_evaluations
        model = problem.space.apply(z, model)
        seconds = time.perf_counter() - t0
        ident = identifiability(problem, z) if identify else {}
        result.steps.append(StepResult(
            name=step.name, dofs=step.dofs, objective_start=j0, objective=min(found.objective, j0),
            n_evaluations=n_evaluations, seconds=seconds,
            parameters=problem.space.table(z), history=found.history, metrics_before=before,
            metrics_after=_scores(problem, z), optimizer=setup.optimizer, message=str(found.message),
            identifiability=ident, held=list(held)))
    result.model = model
    if identify and result.steps:
        dofs = calibrated_dofs(setup)
        inputs = [trial_inputs(setup, t, model, dofs, cache) for t in setup.trials]
        result.plausibility = plausibility(inputs, model, dofs, [st.parameters for st in result.steps],
                                           tendon=setup.tendon, activation_model=setup.activation,
                                           tolerance=setup.tolerance)
    return result


def _search(setup: CalibrationSetup, problem: CalibrationProblem, z0, report, starts=None):
    """The setup's optimiser on ``problem`` from ``z0`` (``starts`` overrides the multi-start count)."""
    opts = setup.optimizer_options
    if setup.optimizer == "simulatedAnnealing":
        return simulated_annealing(problem, z0, T=opts["T"], rt=opts["rt"], NS=opts["NS"], NT=opts["NT"],
                                   epsilon=opts["epsilon"], no_epsilon=opts["noEpsilon"],
                                   max_evaluations=opts["maxNoEval"], seed=opts["seed"], progress=report)
    found = least_squares_multistart(problem, z0, starts=opts["starts"] if starts is None else starts,
                                     seed=opts["seed"],
                                     # the start's evaluation (j0) counts against the budget
                                     max_evaluations=opts["maxEvaluations"] - problem.n_evaluations,
                                     progress=report)
    if opts.get("polishEvaluations", 0) > 0:
        # The least-squares basins are narrow and many; a short, cold annealing run from
        # the best one finds lower ones nearby (measured on the walk36 set-up: objective
        # 0.253 -> 0.235, against 0.234 for 91,500 evaluations of annealing from the start).
        polished = simulated_annealing(problem, found.z, T=0.01 * found.objective, rt=0.5, NS=5, NT=3,
                                       epsilon=1e-6 * found.objective, no_epsilon=4,
                                       max_evaluations=opts["polishEvaluations"], seed=opts["seed"],
                                       progress=report)
        if polished.objective < found.objective:
            polished.history = found.history + [dict(h, stage="polish") for h in polished.history]
            polished.n_evaluations += found.n_evaluations
            found = polished
    return found


#: |correlation| above which two parameters are reported as not separable by the data
CORRELATION_LIMIT = 0.95
#: relative sensitivity (column norm / largest column norm) below which a parameter is reported
#: as not determined by the data
SENSITIVITY_LIMIT = 1e-3


def identifiability(problem: CalibrationProblem, z) -> dict:
    """Local identifiability of the calibrated parameters at ``z`` from the final Jacobian.

    Uses the Jacobian ``J`` of the data residuals (moments and penalties, not the prior: the
    question is what the data determine) with respect to the unit coordinates. Per parameter:
    value, bounds, at-bound flag; ``sensitivity`` = ‖J_k‖ / max_j ‖J_j‖; ``std_error`` from the
    Gauss–Newton covariance σ² (JᵀJ)⁺ with σ² = ‖r‖² / (n − k), in the parameter's units; the
    most correlated other parameter and that correlation; ``identifiable`` is False when the
    sensitivity is below :data:`SENSITIVITY_LIMIT` or |correlation| above :data:`CORRELATION_LIMIT`.
    The Jacobian evaluations are not counted in the step's evaluations.

    Returns
    -------
    dict
        ``parameters`` (list of dicts, in parameter order), ``condition_number`` of JᵀJ,
        ``rank`` (numerical) and ``n_parameters``, ``not_identifiable`` (labels).
    """
    saved = problem.n_evaluations, problem.seconds, problem.max_evaluations
    problem.max_evaluations = None
    prior = problem.prior_weight
    problem.prior_weight = 0.0
    try:
        r, J = problem.jacobian(np.asarray(z, float))
    finally:
        problem.prior_weight = prior
        problem.n_evaluations, problem.seconds, problem.max_evaluations = saved
    k = J.shape[1]
    norms = np.linalg.norm(J, axis=0)
    rel = norms / norms.max() if norms.max() > 0 else np.zeros(k)
    JtJ = J.T @ J
    w, V = np.linalg.eigh(JtJ)
    tol = max(w.max(), 0.0) * k * np.finfo(float).eps * 1e3
    keep = w > tol
    cov_unit = (V[:, keep] / w[keep]) @ V[:, keep].T
    dof = max(r.size - k, 1)
    sigma2 = float(r @ r) / dof
    d = np.sqrt(np.clip(np.diag(cov_unit), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_unit / np.outer(d, d)
    corr[~np.isfinite(corr)] = 0.0
    np.fill_diagonal(corr, 0.0)
    span = problem.space.upper - problem.space.lower
    table = problem.space.table(z)
    params, flagged = [], []
    for i, row in enumerate(table):
        j = int(np.argmax(np.abs(corr[i]))) if k > 1 else i
        c = float(corr[i, j]) if k > 1 else 0.0
        ok = bool(rel[i] >= SENSITIVITY_LIMIT and abs(c) <= CORRELATION_LIMIT)
        if not ok:
            flagged.append(row["parameter"])
        params.append({"parameter": row["parameter"], "value": row["value"], "lower": row["lower"],
                       "upper": row["upper"], "at_bound": row["at_bound"], "sensitivity": float(rel[i]),
                       "std_error": float(np.sqrt(sigma2) * d[i] * span[i]),
                       "most_correlated_with": table[j]["parameter"] if k > 1 else None,
                       "correlation": c, "identifiable": ok})
    return {"parameters": params, "condition_number": float(w.max() / w[keep].min()) if keep.any() else float("inf"),
            "rank": int(keep.sum()), "n_parameters": k, "not_identifiable": flagged,
            "correlation_limit": CORRELATION_LIMIT, "sensitivity_limit": SENSITIVITY_LIMIT}


def summary_lines(result: CalibrationResult) -> list[str]:
    """Human-readable summary (stderr)."""
    lines = []
    for s in result.steps:
        lines.append(f"step {s.name} ({', '.join(s.dofs)}): objective {s.objective_start:.4g} -> {s.objective:.4g} "
                     f"in {s.n_evaluations} evaluations, {s.seconds:.1f} s ({s.optimizer})")
        for trial, dofs in s.metrics_after.items():
            for dof, m in dofs.items():
                b = s.metrics_before[trial][dof]
                lines.append(f"  {trial:<14s} {dof:<16s} R2 {b['r2']:6.3f} -> {m['r2']:6.3f}   "
                             f"RMSE {b['rmse']:7.2f} -> {m['rmse']:7.2f} N*m")
        at_bound = [p["parameter"] for p in s.parameters if p["at_bound"]]
        if at_bound:
            lines.append(f"  at a bound ({len(at_bound)} of {len(s.parameters)}): {_some(at_bound)}")
        ident = s.identifiability
        if ident:
            lines.append(f"  identifiability: rank {ident['rank']} of {ident['n_parameters']}, condition number "
                         f"{ident['condition_number']:.3g}; {len(ident['not_identifiable'])} parameters not "
                         f"separable by the data (|corr| > {ident['correlation_limit']:g} or sensitivity < "
                         f"{ident['sensitivity_limit']:g})")
            worst = sorted((p for p in ident["parameters"] if not p["identifiable"]),
                           key=lambda p: (p["sensitivity"], -abs(p["correlation"])))
            for p in worst[:8]:
                lines.append(f"    {p['parameter']:<28s} {p['value']:9.4g} in [{p['lower']:g}, {p['upper']:g}]"
                             f"{' (at bound)' if p['at_bound'] else ''}  sensitivity {p['sensitivity']:.2g}  "
                             f"corr {p['correlation']:+.2f} with {p['most_correlated_with']}")
            if len(worst) > 8:
                lines.append(f"    ... {len(worst) - 8} more in calibration.json")
    if result.plausibility:
        lines += plausibility_lines(result.plausibility)
    v = result.validation
    for key, title in (("validation_trials", "held-out validation trials"),
                       ("leave_one_trial_out", "leave-one-trial-out (each trial predicted without it)")):
        if key in v:
            lines.append(f"{title}:")
            for trial, dofs in v[key].items():
                for dof, m in dofs.items():
                    lines.append(f"  {trial:<14s} {dof:<16s} R2 {m['r2']:6.3f}   RMSE {m['rmse']:7.2f} N*m")
            for dof, m in v[key + "_mean"].items():
                lines.append(f"  {'mean':<14s} {dof:<16s} R2 {m['r2']:6.3f}   RMSE {m['rmse']:7.2f} N*m "
                             f"({m['n_trials']} trials)")
    stab = v.get("parameter_stability")
    if stab:
        lines.append(f"parameter stability over the {stab['n_folds']} leave-one-trial-out folds: "
                     f"{len(stab['unstable'])} of {len(stab['parameters'])} parameters not determined across "
                     f"trials (their 95 % jackknife interval spans more than {stab['interval_limit']:g} of the bounds)"
                     + (f"; {len(stab['left_out'])} left out, with fewer than two comparable fold values (e.g. "
                        f"relative in a step whose attribute other steps calibrate too): {_some(stab['left_out'], 4)}"
                        if stab.get("left_out") else ""))
        worst = sorted((p for p in stab["parameters"] if not p["stable"]),
                       key=lambda p: -p["jackknife_std_error"] / (p["upper"] - p["lower"]))
        for p in worst[:8]:
            lines.append(f"    {p['parameter']:<28s} {p['value']:9.4g} +- {1.96 * p['jackknife_std_error']:.3g} "
                         f"in [{p['lower']:g}, {p['upper']:g}]; folds {p['fold_min']:.4g} .. {p['fold_max']:.4g}")
        if len(worst) > 8:
            lines.append(f"    ... {len(worst) - 8} more in calibration.json")
    return lines


def _some(names, n=12):
    return ", ".join(names[:n]) + (" ..." if len(names) > n else "")
