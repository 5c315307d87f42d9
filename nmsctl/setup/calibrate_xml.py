"""Read ``nmsctl calibrate`` setups (``<nmsctlCalibration>``).

A calibration setup names a model, its calibration trials (the same ``<trial>`` elements as a
run setup, with ``<jointMoments>``), the optimiser, and one or more ``<step>``s; each step names
its DOFs, its objective options and its parameters (name, sharing, absolute or relative range).
Every problem is reported at once, with file:line, before any work starts.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nmsctl.check import (
    check_calibration_range,
    check_compounded_range,
    check_name,
    check_range,
    parse_number,
    unique_names,
)
from nmsctl.errors import Issue, SetupError
from nmsctl.model import Model, RunSetup, Trial
from nmsctl.setup.cycles_xml import cycle_starts_from_setup
from nmsctl.setup.run_xml import (
    SHAPE_FACTOR_RANGES,
    load_model_element,
    normalisation_files,
    read_emg_normalisation,
    read_trials,
    read_unmapped_policy,
)
from nmsctl.setup.xml import (
    children,
    missing_files,
    once,
    parse_xml,
    resolve,
    suggestion,
    text,
    validate,
)
from nmsctl.specs import (
    ADMISSIBLE,
    CALIBRATABLE,
    ParameterSpec,
    fibre_length_shift_range,
)

OPTIMIZER_DEFAULTS = {
    "leastSquares": {"starts": 3, "seed": 0, "maxEvaluations": 20000, "polishEvaluations": 8000},
    # CEINMS' documented defaults
    "simulatedAnnealing": {"T": 20.0, "rt": 0.3, "NS": 15, "NT": 5, "epsilon": 1e-5, "noEpsilon": 4,
                           "maxNoEval": 200000, "seed": 0},
}


#: Most bootstrap replicates a setup may ask for: each is a whole calibration, so more is a typo
#: (bootstrap="1000000000" would run for ever).
MAX_BOOTSTRAP = 10000


@dataclass
class Step:
    """One calibration step."""

    name: str
    dofs: list[str]
    parameters: list[ParameterSpec]
    fibre_band: tuple[float, float] = (0.5, 1.5)
    fibre_weight: float = 100.0
    failure_weight: float = 100.0
    dof_weights: dict[str, float] = field(default_factory=dict)
    prior_weight: float = 0.0
    line: int | None = None
    #: ``"hold"``: after the fit, the parameters its identifiability report flags are held at the
    #: model's values and the rest refitted (``<step unidentifiable="hold">``); ``"free"``: not
    unidentifiable: str = "free"


@dataclass
class CalibrationSetup:
    """A validated calibration setup."""

    path: Path
    model: Model
    trials: list[Trial]
    steps: list[Step]
    optimizer: str
    optimizer_options: dict
    tendon: str
    activation: str
    tolerance: float
    results_dir: Path
    calibrated_model: Path
    input_files: list[Path]
    validation_trials: list[Trial] = field(default_factory=list)
    leave_one_trial_out: bool = False
    #: ``{"bootstrap": n, "seed": s, "level": l, "over": "trials" | "cycles" | None (default),
    #: "line": line of <uncertainty>, "cycle_starts": {trial: [s, ...]} (from <cycleStarts>)}``
    #: or empty (no prediction bands)
    uncertainty: dict = field(default_factory=dict)
    #: ``<forceVelocityScale>``: the model's force-velocity curve was replaced by
    #: ``1 + kappa (fv - 1)`` on reading (:meth:`nmsctl.model.Model.with_force_velocity_scale`)
    force_velocity_scale: float = 1.0
    #: setup warnings (e.g. model values outside an absolute range), printed and kept by calibrate
    warnings: list[str] = field(default_factory=list)
    #: ``<emgNormalisation>`` (None: each raw trial to its own maxima), shared with every fold and replicate
    normalisation: object = None
    #: ``<unmappedMTUs policy>``: "error" or "zero" (a calibration runs open loop); and its line
    unmapped_policy: str = "error"
    unmapped_line: int | None = None

    def run_setup(self) -> RunSetup:
        """The equivalent run setup (for loading trials with the pipeline)."""
        return RunSetup(path=self.path, model=self.model, trials=self.trials, tendon=self.tendon,
                        activation=self.activation, results_dir=self.results_dir, tolerance=self.tolerance,
                        normalisation=self.normalisation, unmapped_policy=self.unmapped_policy,
                        unmapped_line=self.unmapped_line)


def _num(raw, what, path, el, issues, fallback):
    """A finite number (NaN and inf are problems, recorded with the element's line; ``fallback``
    returned then, so that parsing can go on and report everything at once).
    """
    v = parse_number(raw, what, path=path, line=el.sourceline, element=el.tag, issues=issues)
    return fallback if v is None else v


def read_calibration_setup(path, *, results_dir=None) -> CalibrationSetup:
    """Read and validate a calibration setup; raise :class:`SetupError` listing every problem."""
    path = Path(path)
    tree = parse_xml(path)
    root = tree.getroot()
    if root.tag != "nmsctlCalibration":
        raise SetupError.at(path, root.sourceline, root.tag,
                            "not a calibration setup: the root element must be <nmsctlCalibration>"
                            f"{suggestion(root.tag, ['nmsctlCalibration'])}")
    issues = validate(tree, "nmsctl_calibrate.xsd", path)
    if issues:
        raise SetupError(issues + missing_files(root, path))
    model, model_file = load_model_element(root, path, issues)
    inputs = [model_file] if model is not None else []

    def value(tag, default):
        el = once(root, tag, path, issues)
        return default if el is None else text(el)

    fv_scale, warnings = 1.0, []
    fv_el = once(root, "forceVelocityScale", path, issues)
    if fv_el is not None:
        fv_scale = parse_number(text(fv_el), "forceVelocityScale", path=path, line=fv_el.sourceline,
                                element="forceVelocityScale", issues=issues)
        if fv_scale is not None:
            fv_scale = check_range(fv_scale, "forceVelocityScale", 0.0, 1.0, path=path, line=fv_el.sourceline,
                                   element="forceVelocityScale", issues=issues)
        earlier = model.provenance.get("forceVelocityScale") if model is not None else None
        where = "provenance"
        if (model is not None and "forceVelocity" not in model.curves and model.curve_set != "ceinms"
                and float(model.curve_parameters.get("forceVelocityScale", 1.0)) != 1.0):
            # an analytic set's scale is its curve parameter (the provenance item may be absent)
            earlier, where = f"{float(model.curve_parameters['forceVelocityScale']):g}", "<curveParameters>"
        if fv_scale is not None and fv_scale != 1.0 and earlier not in (None, "1"):
            warnings.append(f"{path.name}:{fv_el.sourceline}: forceVelocityScale: the model's curve is scaled "
                            f"already (forceVelocityScale {earlier} in {model.path.name if model.path else 'the model'}"
                            f"'s {where}); {fv_scale:g} scales it again, to the product of the two; use the "
                            "uncalibrated model or remove <forceVelocityScale> if that is not meant")
        if fv_scale is not None and model is not None:
            try:
                model = model.with_force_velocity_scale(fv_scale)
            except ValueError as exc:
                points = "forceVelocity" in model.curves or model.curve_set == "ceinms"
                issues.append(Issue(path, fv_el.sourceline, "forceVelocityScale", f"{exc}" if points else
                                    f"{exc}; remove <forceVelocityScale> or use a model with point curves"))
        fv_scale = 1.0 if fv_scale is None else fv_scale
    tendon = value("tendon", "stiff")
    activation = value("activation", model.activation if model else "exponential")
    tolerance = float(value("tolerance", "1e-6"))
    setup_results = resolve(path, value("resultsDirectory", "results"))
    results = Path(results_dir) if results_dir is not None else setup_results
    cal_el = once(root, "calibratedModel", path, issues)
    calibrated = results / _calibrated_model_name(cal_el, path, setup_results, issues)

    optimizer, options = "leastSquares", dict(OPTIMIZER_DEFAULTS["leastSquares"])
    opt_el = once(root, "optimizer", path, issues)
    if opt_el is not None:
        method = next(c for c in opt_el if isinstance(c.tag, str))
        optimizer = method.tag
        options = dict(OPTIMIZER_DEFAULTS[optimizer])
        for k, v in method.attrib.items():
            if isinstance(options[k], (int, float)):
                options[k] = type(options[k])(_num(v, k, path, method, issues, options[k]))
            else:
                options[k] = v
        for c in method:
            if isinstance(c.tag, str):
                options[c.tag] = type(options[c.tag])(_num(text(c), c.tag, path, c, issues, options[c.tag]))
        if optimizer == "leastSquares" and options["starts"] > options["maxEvaluations"]:
            issues.append(Issue(path, method.sourceline, "leastSquares", f"starts={options['starts']} exceeds "
                                f"maxEvaluations={options['maxEvaluations']}: every start needs evaluations of its "
                                "own; give fewer starts (3-10 is usual) or a larger budget"))
        if optimizer == "simulatedAnnealing" and not 0 < options["rt"] < 1:
            issues.append(Issue(path, method.sourceline, "rt", f"rt = {options['rt']:g} must be in (0, 1)"))
        if optimizer == "simulatedAnnealing" and not options["T"] > 0:
            issues.append(Issue(path, method.sourceline, "T", f"T = {options['T']:g} must be > 0 (the starting "
                                "temperature; CEINMS uses 20)"))
        if optimizer == "simulatedAnnealing" and options["epsilon"] < 0:
            issues.append(Issue(path, method.sourceline, "epsilon", f"epsilon = {options['epsilon']:g} must be >= 0 "
                                "(the convergence tolerance on the objective; CEINMS uses 1e-5)"))

    tol_el = once(root, "tolerance", path, [])
    if tol_el is not None:  # the schema lets NaN and INF through as numbers
        tolerance = _num(text(tol_el), "tolerance", path, tol_el, issues, 1e-6)
        if not 0 < tolerance < 1e-2:  # as in a run setup: the equilibrium solver needs 0 < tol
            issues.append(Issue(path, tol_el.sourceline, "tolerance", f"{tolerance:g} must be in (0, 0.01)"))

    steps = []
    for el in children(root, "step"):
        step = _read_step(el, path, issues, model, activation, warnings)
        if step is not None:
            steps.append(step)
    if not children(root, "step"):
        issues.append(Issue(path, root.sourceline, "nmsctlCalibration", "no <step> given; add at least one"))
    _check_compounding(steps, model, activation, path, issues, warnings)
    all_dofs = sorted({d for s in steps for d in s.dofs}) or None
    trials, files = read_trials(root, path, issues, model, all_dofs)
    inputs += files
    validation, loto = [], False
    val_el = once(root, "validation", path, issues)
    if val_el is not None:
        loto = val_el.get("leaveOneTrialOut", "false") in ("true", "1")
        if children(val_el, "trial"):
            validation, files = read_trials(val_el, path, issues, model, all_dofs)
            inputs += files
            names = {t.name for t in trials}
            for t in validation:
                if t.name in names:
                    issues.append(Issue(path, t.line, f"trial name='{t.name}'", "a validation trial has the name of "
                                        "a calibration trial; a held-out trial must not be fitted (rename or remove it)"))
        elif not loto:
            issues.append(Issue(path, val_el.sourceline, "validation", "<validation> names no held-out trial: add "
                                "<trial> children and/or leaveOneTrialOut=\"true\""))
        if loto and len(trials) < 2:
            issues.append(Issue(path, val_el.sourceline, "validation", "leaveOneTrialOut needs at least two "
                                "calibration trials (each is held out in turn)"))
    uncertainty = {}
    unc_el = once(root, "uncertainty", path, issues)
    if unc_el is not None:
        uncertainty = {"bootstrap": int(unc_el.get("bootstrap")), "seed": int(unc_el.get("seed", "0")),
                       "level": float(unc_el.get("level", "0.95")), "over": unc_el.get("over"),
                       "line": unc_el.sourceline, "cycle_starts": {}}
        try:  # cycle start times of the calibration trials, for the cycle bootstrap
            uncertainty["cycle_starts"] = cycle_starts_from_setup(path)
        except SetupError as e:
            issues.extend(e.issues)
        if uncertainty["bootstrap"] > MAX_BOOTSTRAP:
            issues.append(Issue(path, unc_el.sourceline, "uncertainty", f"bootstrap=\"{uncertainty['bootstrap']}\": at "
                                f"most {MAX_BOOTSTRAP} replicates (each is a whole calibration; 10-50 is usual)"))
        if uncertainty["bootstrap"] < 2:
            issues.append(Issue(path, unc_el.sourceline, "uncertainty", f"bootstrap=\"{uncertainty['bootstrap']}\": "
                                "a band needs at least 2 replicates (10-50 is usual)"))
        if not 0 < uncertainty["level"] < 1:
            issues.append(Issue(path, unc_el.sourceline, "uncertainty", f"level={uncertainty['level']:g} must be in "
                                "(0, 1), e.g. 0.95 for a 2.5-97.5 % band"))
    policy, policy_line = read_unmapped_policy(root, path, issues, calibration=True)
    normalisation = read_emg_normalisation(root, path, issues, trials, validation)
    if normalisation is not None:
        inputs += normalisation_files(normalisation, trials + validation)
    for trial in trials + validation:
        if not trial.moments:
            issues.append(Issue(path, trial.line, f"trial name='{trial.name}'", "a calibration or validation trial "
                                "needs <jointMoments file=.../> (the inverse-dynamics moments to fit or predict)"))
    if issues:
        raise SetupError(issues)
    return CalibrationSetup(path=path, model=model, trials=trials, steps=steps, optimizer=optimizer,
                            optimizer_options=options, tendon=tendon, activation=activation, tolerance=tolerance,
                            results_dir=results, calibrated_model=calibrated, input_files=inputs,
                            validation_trials=validation, leave_one_trial_out=loto, uncertainty=uncertainty,
                            force_velocity_scale=fv_scale, warnings=warnings, normalisation=normalisation,
                            unmapped_policy=policy, unmapped_line=policy_line)


def _calibrated_model_name(el, path, setup_results: Path, issues) -> str:
    """The calibrated model's file name inside the results directory.

    ``<calibratedModel>`` is a file name (``subject_calibrated.xml``); a path that resolves inside the
    setup's ``<resultsDirectory>`` is accepted as the name it has there (older setups). The model is
    always written inside the results directory, so ``-o`` moves it too and it can never replace an
    input file.
    """
    default = "calibrated_model.xml"
    if el is None:
        return default
    raw = text(el)
    p = Path(raw)
    if len(p.parts) == 1 and not p.is_absolute():
        name = raw
    else:
        full = resolve(path, raw)
        try:
            rel = full.resolve().relative_to(setup_results.resolve())
        except ValueError:
            issues.append(Issue(path, el.sourceline, "calibratedModel",
                                f"'{raw}' is outside the results directory {setup_results}; the calibrated model "
                                "is written inside the results directory: give a file name such as "
                                "'subject_calibrated.xml' (and -o or <resultsDirectory> to choose the folder)"))
            return default
        if len(rel.parts) != 1:
            issues.append(Issue(path, el.sourceline, "calibratedModel",
                                f"'{raw}' names a sub-folder of the results directory; give a plain file name"))
            return default
        name = rel.parts[0]
    if check_name(name, "calibrated model file name", path=path, line=el.sourceline, element="calibratedModel",
                  issues=issues) is None:
        return default
    if not name.lower().endswith(".xml"):
        issues.append(Issue(path, el.sourceline, "calibratedModel", f"'{name}' must end with .xml (it is a model file)"))
        return default
    return name


def _check_compounding(steps, model, activation, path, issues, warnings) -> None:
    """A parameter calibrated in several steps: each step starts from the previous one's result,
    so a relative range multiplies the earlier ranges. Every value the steps can reach together
    must be admissible (else exit 2 at the later step's parameter); when ranges compound and stay
    admissible, a warning says how far they reach.
    """
    if model is None:
        return
    reach: dict = {}  # (attribute, mtu) -> (lowest, highest, steps that set it)
    for st in steps:
        known = [d for d in st.dofs if d in model.dof_names]
        step_mtus = model.subset(known).mtu_names if known else []
        for spec in st.parameters:
            attr = spec.attribute
            mtus = step_mtus if spec.sharing != "groups" else [m for g in spec.groups for m in g if m in step_mtus]
            compounded, earlier = {}, []
            for m in mtus:
                v = float(model.parameter_array(attr, [m])[0])
                lo0, hi0, via = reach.get((attr, m), (v, v, []))
                if spec.mode == "absolute":
                    new = (spec.lo, spec.hi)
                elif spec.mode == "fibre_lengths":
                    l0 = float(model.parameter_array("optimal_fibre_length", [m])[0])
                    new = (lo0 + spec.lo * l0, hi0 + spec.hi * l0)
                    if via:
                        compounded[m] = new
                        earlier = list(dict.fromkeys(earlier + via))
                else:
                    ends = (lo0 * spec.lo, lo0 * spec.hi, hi0 * spec.lo, hi0 * spec.hi)
                    new = (min(ends), max(ends))
                    if via:
                        compounded[m] = new
                        earlier = list(dict.fromkeys(earlier + via))
                # an absolute range sets the values afresh: later factors apply to this step's only
                reach[(attr, m)] = (*new, via + [st.name] if spec.mode != "absolute" else [st.name])
            if not compounded:
                continue
            admissible = ADMISSIBLE[attr]
            if attr == "shape_factor":
                admissible = (*SHAPE_FACTOR_RANGES[activation], True, False)
            if check_compounded_range(spec.name, compounded, admissible, earlier, path=path, line=spec.line,
                                      issues=issues) and warnings is not None:
                m0 = next(iter(compounded))
                base = float(model.parameter_array(attr, [m0])[0])
                a, b = compounded[m0]
                f_lo, f_hi = sorted((a / base, b / base)) if base else (a, b)  # base < 0 (c1, c2, A) swaps
                span = f"{f_lo:.4g}-{f_hi:.4g} of the model's value" if base else \
                    f"[{a:.4g}, {b:.4g}]"
                warnings.append(f"{path.name}:{spec.line}: parameter {spec.name}: step '{st.name}''s relative range "
                                f"applies to the values calibrated in step {', '.join(repr(x) for x in earlier)}, so "
                                f"the ranges multiply ({m0}: {span}); give an <absolute> range if that is not meant")


def _starts_outside(spec: ParameterSpec, model: Model, step_mtus, path: Path) -> str | None:
    """A warning when the model's values (for shared parameters: each group's mean, the step's mean)
    lie outside an absolute range: the calibration starts from them clipped into it.
    """
    if spec.mode != "absolute" or model is None or not step_mtus:
        return None
    attr = CALIBRATABLE[spec.name]
    if spec.sharing == "single":
        units = [(m, model.parameter_array(attr, [m])[0]) for m in step_mtus]
    elif spec.sharing == "groups":
        units = [(" ".join(g), float(np.mean(model.parameter_array(attr, [m for m in g if m in step_mtus]))))
                 for g in spec.groups if any(m in step_mtus for m in g)]
    else:
        units = [("all MTUs", float(np.mean(model.parameter_array(attr, step_mtus))))]
    slack = 1e-12 * max(1.0, abs(spec.lo), abs(spec.hi))  # a group's mean of equal values may round past
    out = [(u, v) for u, v in units if not spec.lo - slack <= v <= spec.hi + slack]
    if not out:
        return None
    shown = ", ".join(f"{u} {v:g}" for u, v in out[:4]) + (f", ... ({len(out) - 4} more)" if len(out) > 4 else "")
    return (f"{path.name}:{spec.line}: parameter {spec.name}: {len(out)} of {len(units)} start values of the model lie "
            f"outside [{spec.lo:g}, {spec.hi:g}] ({shown}); the calibration starts from them clipped into the "
            "range, and the 'before' figures are of the model itself; widen the range if that is not meant")


def _read_step(el, path, issues, model, activation, warnings=None) -> Step | None:
    name = el.get("name", f"step{el.sourceline}")
    dofs_el = once(el, "dofs", path, issues, required=True)
    dofs = unique_names(text(dofs_el), "DOF", context=" in this step (its moments would count twice)", path=path,
                        line=dofs_el.sourceline, element="dofs", issues=issues) if dofs_el is not None else []
    if model is not None:
        for d in dofs:
            if d not in model.dof_names:
                issues.append(Issue(path, dofs_el.sourceline, "dofs", f"DOF '{d}' is not in the model{suggestion(d, model.dof_names)} (model DOFs: {', '.join(model.dof_names)})"))
    step_mtus = []
    if model is not None:
        known = [d for d in dofs if d in model.dof_names]
        step_mtus = model.subset(known).mtu_names if known else []
    params, seen = [], {}
    for p in children(el, "parameter"):
        spec = _read_parameter(p, path, issues, model, step_mtus, activation)
        if spec is None:
            continue
        if spec.name in seen:
            issues.append(Issue(path, p.sourceline, "parameter", f"'{spec.name}' is calibrated twice in this step (also line {seen[spec.name]})"))
        seen[spec.name] = p.sourceline
        params.append(spec)
        w = _starts_outside(spec, model, step_mtus, path)
        if w is not None and warnings is not None:
            warnings.append(w)
    if not children(el, "parameter"):
        issues.append(Issue(path, el.sourceline, "step", "no <parameter> to calibrate in this step"))
    band, fw, ffail, weights, prior = (0.5, 1.5), 100.0, 100.0, {}, 0.0
    obj = once(el, "objective", path, issues)
    if obj is not None:
        b = once(obj, "fibreLengthBand", path, issues)
        if b is not None:
            band = (_num(b.get("lower", "0.5"), "lower", path, b, issues, 0.5),
                    _num(b.get("upper", "1.5"), "upper", path, b, issues, 1.5))
            fw = _num(b.get("weight", "100"), "weight", path, b, issues, 100.0)
            if fw < 0:
                issues.append(Issue(path, b.sourceline, "fibreLengthBand", f"weight={fw:g} must be >= 0 (a negative "
                                    "weight would reward fibre lengths outside the band; 0 switches the penalty off)"))
            if not 0 < band[0] < band[1]:
                issues.append(Issue(path, b.sourceline, "fibreLengthBand", f"lower={band[0]:g}, upper={band[1]:g}: need 0 < lower < upper"))
        f = once(obj, "failedEquilibriumWeight", path, issues)
        if f is not None:
            ffail = _num(text(f), "failedEquilibriumWeight", path, f, issues, 100.0)
            if ffail < 0:
                issues.append(Issue(path, f.sourceline, "failedEquilibriumWeight", f"{ffail:g} must be >= 0 (a negative "
                                    "weight would reward failed equilibria; 0 switches the penalty off)"))
        for w in children(obj, "dofWeight"):
            if w.get("dof") not in dofs:
                issues.append(Issue(path, w.sourceline, "dofWeight", f"DOF '{w.get('dof')}' is not one of this step's DOFs ({', '.join(dofs)}){suggestion(w.get('dof'), dofs)}"))
            weights[w.get("dof")] = _num(text(w), "dofWeight", path, w, issues, 1.0)
            if weights[w.get("dof")] < 0:
                issues.append(Issue(path, w.sourceline, "dofWeight", "weights must be >= 0"))
        pr = once(obj, "prior", path, issues)
        if pr is not None:
            prior = _num(pr.get("weight"), "weight", path, pr, issues, 0.0)
            if prior < 0:
                issues.append(Issue(path, pr.sourceline, "prior", f"weight={pr.get('weight')} must be >= 0 "
                                    "(0 switches the pull toward the uncalibrated values off)"))
    return Step(name=name, dofs=dofs, parameters=params, fibre_band=band, fibre_weight=fw, failure_weight=ffail,
                dof_weights=weights, prior_weight=prior, line=el.sourceline,
                unidentifiable=el.get("unidentifiable", "free"))


def _check_fibre_length_shift(name, lo, hi, admissible, model, mtus, path, line, issues) -> None:
    """Every tendon slack length a ``<fibreLengths>`` range reaches (l_ts0 + x l0, x in [lo, hi]
    limited per MTU by :func:`nmsctl.specs.fibre_length_shift_range`) must be one the model reader
    accepts; the first MTU that leaves it is named.
    """
    a_lo, a_hi, lo_open, hi_open = admissible
    base = model.parameter_array("tendon_slack_length", mtus)
    l0 = model.parameter_array("optimal_fibre_length", mtus)
    bad = []
    for i in range(len(mtus)):
        s_lo, s_hi = fibre_length_shift_range(lo, hi, base[i:i + 1], l0[i:i + 1])
        low, high = base[i] + s_lo * l0[i], base[i] + s_hi * l0[i]
        if (low <= a_lo if lo_open else low < a_lo) or (high >= a_hi if hi_open else high > a_hi):
            bad.append((i, low, high))
    if bad:
        i, low, high = bad[0]
        issues.append(Issue(path, line, "fibreLengths", f"range [{lo:g}, {hi:g}] optimal fibre lengths takes "
                            f"{name} of {mtus[i]} (tendon slack length {base[i]:g} m, optimal fibre length "
                            f"{l0[i]:g} m) to {low:.4g}-{high:.4g} m, outside its admissible range "
                            f"({len(bad)} MTU(s) affected); narrow the range or correct the model's values"))


def _read_parameter(p, path, issues, model, step_mtus, activation) -> ParameterSpec | None:
    name = p.get("name")
    where = f"parameter name='{name}'"
    if name not in CALIBRATABLE:
        issues.append(Issue(path, p.sourceline, where, f"unknown parameter{suggestion(name, CALIBRATABLE)} "
                            f"(calibratable: {', '.join(CALIBRATABLE)})"))
        return None
    absolute, relative, shift = children(p, "absolute"), children(p, "relative"), children(p, "fibreLengths")
    if len(absolute) + len(relative) + len(shift) != 1:
        issues.append(Issue(path, p.sourceline, where, "give exactly one range: <absolute lo=... hi=.../>, <relative "
                            "lo=... hi=.../> or (tendonSlackLength only) <fibreLengths lo=... hi=.../>"))
        return None
    rng = (absolute or relative or shift)[0]
    mode = "absolute" if absolute else "relative" if relative else "fibre_lengths"
    if mode == "fibre_lengths" and name != "tendonSlackLength":
        issues.append(Issue(path, rng.sourceline, "fibreLengths", f"<fibreLengths> (a shift in optimal fibre lengths) "
                            f"is for tendonSlackLength only, not {name}; give <absolute> or <relative>"))
        return None
    n_before = len(issues)
    lo, hi = _num(rng.get("lo"), "lo", path, rng, issues, 0.0), _num(rng.get("hi"), "hi", path, rng, issues, 1.0)
    if len(issues) > n_before:
        return None
    if not lo < hi:
        issues.append(Issue(path, rng.sourceline, mode, f"lo={lo:g} must be below hi={hi:g}"))
        return None
    attr = CALIBRATABLE[name]
    sharing = p.get("sharing", "single")
    admissible = ADMISSIBLE[attr]
    if attr == "shape_factor":
        a_lo, a_hi = SHAPE_FACTOR_RANGES[activation]
        admissible = (a_lo, a_hi, True, False)
    if mode == "relative" and lo <= 0:
        issues.append(Issue(path, rng.sourceline, mode, f"relative range factors must be > 0 (got lo={lo:g})"))
    elif mode == "fibre_lengths":
        if model is not None and step_mtus:
            mtus = step_mtus
            if sharing == "groups":
                members = {m for g in children(p, "group") for m in text(g).split()}
                mtus = [m for m in step_mtus if m in members]
            _check_fibre_length_shift(name, lo, hi, admissible, model, mtus, path, rng.sourceline, issues)
    elif mode == "absolute":
        check_calibration_range(name, lo, hi, admissible, path=path, line=rng.sourceline, element=mode, issues=issues)
    elif model is not None and step_mtus:
        # the values are factors on each MTU's own value: every MTU the parameter sets must stay
        # admissible at both ends (the forward model and the model reader refuse anything else)
        mtus = step_mtus
        if sharing == "groups":
            members = {m for g in children(p, "group") for m in text(g).split()}
            mtus = [m for m in step_mtus if m in members]
        if mtus:
            check_calibration_range(name, lo, hi, admissible, base=model.parameter_array(attr, mtus), mtu_names=mtus,
                                    path=path, line=rng.sourceline, element=mode, issues=issues)
    groups = [unique_names(text(g), "MTU", path=path, line=g.sourceline, element="group", issues=issues)
              for g in children(p, "group")]
    if sharing == "groups":
        if not groups:
            issues.append(Issue(path, p.sourceline, where, "sharing=\"groups\" needs <group>mtu names</group> children"))
        seen = {}
        for g_el, g in zip(children(p, "group"), groups):
            for m in g:
                if model is not None and m not in model.mtu_names:
                    issues.append(Issue(path, g_el.sourceline, "group", f"MTU '{m}' is not in the model{suggestion(m, model.mtu_names)}"))
                elif model is not None and m not in step_mtus:
                    issues.append(Issue(path, g_el.sourceline, "group", f"MTU '{m}' does not span this step's DOFs"))
                if m in seen:
                    issues.append(Issue(path, g_el.sourceline, "group", f"MTU '{m}' is in two groups (also line {seen[m]})"))
                seen[m] = g_el.sourceline
    elif groups:
        issues.append(Issue(path, children(p, "group")[0].sourceline, "group", f"<group> needs sharing=\"groups\" (this parameter is '{sharing}')"))
    return ParameterSpec(name=name, sharing=sharing, lo=lo, hi=hi, mode=mode, groups=groups, line=p.sourceline)
