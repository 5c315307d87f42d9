"""Read ``nmsctl run`` setups (``<nmsctlRun>``) and CEINMS excitation-generator mappings.

Every path in a setup resolves against the setup file's folder. All problems found (schema,
missing files, unknown names, parameters outside their admissible range) are reported at once,
each with file:line and the element.
"""
from __future__ import annotations

from pathlib import Path

from nmsctl.check import check_name, check_range, input_file_problem, parse_number, path_length_problem, unique_names
from nmsctl.errors import InputError, Issue, SetupError
from nmsctl.model import ExcitationSpec, MomentsSpec, RunSetup, Trial
from nmsctl.setup.mode_xml import read_mode_element
from nmsctl.setup.model_xml import read_model
from nmsctl.setup.xml import children, missing_files, once, parse_xml, resolve, suggestion, text, validate
from nmsctl.specs import SHAPE_FACTOR_RANGES  # noqa: F401 (re-exported)


def read_run_setup(path, *, results_dir=None, model_path=None) -> RunSetup:
    """Read and validate a run setup.

    Parameters
    ----------
    path : str or Path
        The ``<nmsctlRun>`` XML file.
    results_dir : str or Path, optional
        Overrides ``<resultsDirectory>`` (the CLI's ``-o``).
    model_path : str or Path, optional
        Overrides ``<model>`` (the CLI's ``--model``), e.g. a calibrated model on held-out trials.

    Raises
    ------
    SetupError
        Listing every problem found, each with file:line.
    """
    path = Path(path)
    tree = parse_xml(path)
    root = tree.getroot()
    if root.tag != "nmsctlRun":
        raise SetupError.at(path, root.sourceline, root.tag,
                            f"not a run setup: the root element must be <nmsctlRun>{suggestion(root.tag, ['nmsctlRun'])}"
                            + (" (this is a model file: name it in a run setup's <model>)" if root.tag in ("nmsctlModel", "subject") else ""))
    issues = validate(tree, "nmsctl_run.xsd", path)
    if issues:
        raise SetupError(issues + missing_files(root, path))
    lines = {}
    model, model_file = load_model_element(root, path, issues, override=model_path)
    inputs = [model_file] if model is not None else []
    if children(root, "model"):
        lines["model"] = children(root, "model")[0].sourceline

    def value(tag, default):
        el = once(root, tag, path, issues)
        if el is None:
            return default
        lines[tag] = el.sourceline
        return text(el)

    tendon = value("tendon", "stiff")
    activation = value("activation", model.activation if model else "exponential")
    tolerance = parse_number(value("tolerance", "1e-6"), "tolerance", path=path, line=lines.get("tolerance"),
                             element="tolerance", issues=issues)
    tolerance = 1e-6 if tolerance is None else tolerance
    write_sto = value("writeSto", "true") in ("true", "1")
    results = value("resultsDirectory", "results")
    results_path = Path(results_dir) if results_dir is not None else resolve(path, results)
    dofs_text = value("dofs", None)
    dofs = unique_names(dofs_text, "DOF", path=path, line=lines.get("dofs"), element="dofs",
                        issues=issues) if dofs_text else None
    compatibility = value("compatibility", "none")
    compatibility = None if compatibility == "none" else compatibility
    if compatibility == "ceinms09" and tendon != "stiff":
        issues.append(Issue(path, lines.get("compatibility"), "compatibility",
                            f"ceinms09 compatibility reproduces CEINMS 0.9 with a stiff tendon only, but <tendon> is "
                            f"'{tendon}'; set <tendon>stiff</tendon> or remove <compatibility>"))
    if not (0 < tolerance < 1e-2):
        issues.append(Issue(path, lines.get("tolerance"), "tolerance", f"{tolerance:g} must be in (0, 0.01)"))

    if model is not None:
        if dofs:
            for d in dofs:
                if d not in model.dof_names:
                    issues.append(Issue(path, lines["dofs"], "dofs", f"DOF '{d}' is not in the model{suggestion(d, model.dof_names)} (model DOFs: {', '.join(model.dof_names)})"))
        for d in model.dofs:  # they become file names (<trial>/moment_arms_<dof>.sto): checked before any work
            if d.name in (dofs or model.dof_names):
                check_name(d.name, "DOF name", path=model.path, line=d.line, element=f"dof name='{d.name}'", issues=issues)
        lo, hi = SHAPE_FACTOR_RANGES[activation]
        # the MTUs the run simulates: those of its <dofs>, else every MTU of the model (also one
        # that spans no DOF), so the checks below cover exactly what runs
        used = model.subset([d for d in dofs if d in model.dof_names]).mtus if dofs else model.mtus
        for m in used:
            if not (lo < m.shape_factor < hi or (activation == "exponential" and m.shape_factor == 0.0)
                    or (activation == "piecewise" and m.shape_factor == hi)):
                issues.append(Issue(model.path, m.line, f"mtu '{m.name}'",
                                    f"shapeFactor = {m.shape_factor:g} is outside the range for {activation} activation "
                                    f"({lo:g}, {hi:g}]; set <activation> in "
                                    f"{path.name} line {lines.get('activation', root.sourceline)} or fix the value"))
        if model_file is not None:
            # a calibrated model's bootstrap replicates (its prediction bands) are an input too:
            # hashed in the provenance, and a stale or unreadable file (or one with shape factors
            # this run's activation model cannot take for the MTUs it runs) is found now, not
            # after the run
            from nmsctl.io.bootstrap import read_sidecar, sidecar_path

            try:
                if read_sidecar(model_file, activation, mtus=[m.name for m in used],
                                model_mtus=model.mtu_names) is not None:
                    inputs.append(sidecar_path(model_file))
            except InputError as e:
                issues.extend(e.issues)

    trials, files = read_trials(root, path, issues, model, dofs)
    inputs += files
    mode = read_mode_element(root, path, issues, model, tendon=tendon, activation=activation)
    if mode is not None and mode.source is not None:
        inputs.append(mode.source)
    if compatibility == "ceinms09" and mode is not None and mode.kind != "openLoop":
        # the closed loop runs nmsctl's own activation scheme (EMG rate) and per-frame solver,
        # not 0.9's: results.h5 would say ceinms09 for a run that is not
        issues.append(Issue(path, lines.get("compatibility"), "compatibility",
                            f"ceinms09 compatibility reproduces CEINMS 0.9's open-loop evaluation only, but <mode> "
                            f"(line {mode.line}) asks for {mode.kind}, which nmsctl solves with its own activation "
                            "scheme and per-frame solver; remove <compatibility> or the <mode>"))
    policy, policy_line = read_unmapped_policy(root, path, issues, mode=mode)
    normalisation = read_emg_normalisation(root, path, issues, trials)
    if normalisation is not None:
        inputs += normalisation_files(normalisation, trials)
    if issues:
        raise SetupError(issues)
    return RunSetup(path=path, model=model, trials=trials, tendon=tendon, activation=activation,
                    dofs=dofs, results_dir=results_path, tolerance=tolerance, write_sto=write_sto,
                    input_files=inputs, lines=lines, compatibility=compatibility, mode=mode,
                    normalisation=normalisation, unmapped_policy=policy, unmapped_line=policy_line)


#: closed-loop modes that synthesise the excitations of MTUs without a recorded one
SYNTHESISING_MODES = ("hybrid", "synergyExtrapolation", "emgAssisted", "staticOptimisation")


def read_unmapped_policy(root, path: Path, issues: list[Issue], *, mode=None, calibration: bool = False):
    """``<unmappedMTUs policy="error|zero|synthesise"/>``: (policy, line); ("error", None) when absent."""
    el = once(root, "unmappedMTUs", path, issues)
    if el is None:
        return "error", None
    policy = el.get("policy")
    if policy == "synthesise":
        if calibration:
            issues.append(Issue(path, el.sourceline, "unmappedMTUs", "policy=\"synthesise\" needs a closed-loop "
                                "<mode>, and a calibration runs the model open loop; use policy=\"zero\" (their "
                                "parameters then act through passive force only), or map the MTUs"))
        elif mode is None or mode.kind not in SYNTHESISING_MODES:
            now = "no <mode> (open loop)" if mode is None else f"<mode type=\"{mode.kind}\">"
            issues.append(Issue(path, el.sourceline, "unmappedMTUs", f"policy=\"synthesise\" needs a closed-loop mode "
                                f"that synthesises excitations ({', '.join(SYNTHESISING_MODES)}), but this setup has "
                                f"{now}; add <mode type=\"hybrid\"/> (or synergyExtrapolation), or use "
                                "policy=\"zero\""))
    return policy, el.sourceline


def _envelope_key(spec: ExcitationSpec) -> tuple:
    return (tuple(spec.band_hz), spec.lowpass_hz, spec.order, spec.zero_phase, spec.rectification)


def read_emg_normalisation(root, path: Path, issues: list[Issue], trials, extra_trials=()):
    """``<emgNormalisation>`` of a run or calibration setup (None when absent).

    ``trials`` are the setup's trials, ``extra_trials`` a calibration's validation trials: the
    default set of ``method="maxOverTrials"`` is every raw trial of both. Problems go to ``issues``.
    """
    el = once(root, "emgNormalisation", path, issues)
    if el is None:
        return None
    from nmsctl.model import EmgNormalisationSpec

    spec = EmgNormalisationSpec(method=el.get("method", "trial"), line=el.sourceline)
    everything = list(trials) + list(extra_trials)
    raw = [t for t in everything if t.excitations.kind == "raw"]
    if not raw:
        issues.append(Issue(path, el.sourceline, "emgNormalisation", "normalises raw EMG envelopes, but no trial has "
                            "<excitations type=\"raw\">; remove it, or give the raw EMG"))
        return None
    # one envelope pipeline for every raw trial: the divisors are maxima of those envelopes
    first = raw[0]
    for t in raw[1:]:
        if _envelope_key(t.excitations) != _envelope_key(first.excitations):
            issues.append(Issue(path, t.excitations.line, "excitations", f"trial '{t.name}' computes its envelope with "
                                f"{t.excitations.envelope_settings()}, trial '{first.name}' (line "
                                f"{first.excitations.line}) with {first.excitations.envelope_settings()}; with "
                                "<emgNormalisation> (line "
                                f"{el.sourceline}) every raw trial needs the same bandLow, bandHigh, lowPass, order, "
                                "zeroPhase and rectification (the divisors are maxima of these envelopes)"))
    spec.envelope = first.excitations
    spec.trial_files = list(dict.fromkeys(t.excitations.file for t in raw))
    names_el = once(el, "trials", path, issues)
    by_name = {t.name: t for t in everything}
    if names_el is not None:
        chosen = []
        for name in text(names_el).split():
            t = by_name.get(name)
            if t is None:
                issues.append(Issue(path, names_el.sourceline, "trials", f"trial '{name}' is not a trial of this setup"
                                    f"{suggestion(name, list(by_name))} (trials: {', '.join(by_name)})"))
            elif t.excitations.kind != "raw":
                issues.append(Issue(path, names_el.sourceline, "trials", f"trial '{name}' has <excitations type=\""
                                    f"{t.excitations.kind}\">, not raw EMG; list trials with raw EMG only"))
            else:
                chosen.append(t)
    else:
        chosen = raw
    spec.recordings = [(t.name, t.excitations.file, t.excitations.line) for t in chosen]
    for r in children(el, "recording"):
        f = _file(r, "file", path, issues, "EMG recording")
        spec.recordings.append((Path(r.get("file")).name, f, r.sourceline))
    for m in children(el, "mvc"):
        f = _file(m, "file", path, issues, "MVC recording")
        chans = [text(c) for c in children(m, "channel")]
        spec.mvc.append((f, chans or None, m.sourceline))
    for v in children(el, "value"):
        ch = v.get("channel", "").strip()
        if ch in spec.values:
            issues.append(Issue(path, v.sourceline, "value", f"channel '{ch}' is given a value twice (also line "
                                f"{spec.values[ch][1]}); keep one"))
            continue
        x = parse_number(text(v), f"the divisor of channel '{ch}'", path=path, line=v.sourceline, element="value",
                         issues=issues)
        if x is not None:
            x = check_range(x, f"the divisor of channel '{ch}'", 0.0, None, low_open=True, unit="V", path=path,
                            line=v.sourceline,
                            element="value", issues=issues)
        if x is not None:
            spec.values[ch] = (x, v.sourceline)
    if spec.method == "maxOverTrials" and not spec.recordings:
        issues.append(Issue(path, el.sourceline, "emgNormalisation", "method=\"maxOverTrials\" has no recording to "
                            "take the maxima over; name trials in <trials> or add <recording file=.../>"))
    if spec.method == "mvc" and not spec.mvc:
        issues.append(Issue(path, el.sourceline, "emgNormalisation", "method=\"mvc\" names no MVC recording; add "
                            "<mvc file=\"...\"/> (its channels' envelope maxima divide those channels)"))
    return spec


def normalisation_files(spec, trials) -> list[Path]:
    """The files ``<emgNormalisation>`` reads beyond the trials' own (for provenance hashes)."""
    seen = {t.excitations.file for t in trials}
    out = []
    for f in [f for _, f, _ in spec.recordings] + [f for f, _, _ in spec.mvc]:
        if f not in seen:
            seen.add(f)
            out.append(f)
    return out


def load_model_element(root, path: Path, issues: list[Issue], *, override=None):
    """Read the model named by ``<model>`` of a setup (or ``override``); problems go to ``issues``.

    Returns
    -------
    (Model or None, Path or None)
    """
    model_el = once(root, "model", path, issues, required=override is None)
    if override is not None:
        model_path = Path(override)
        problem = input_file_problem("model file", str(override), model_path)
        if problem:
            raise SetupError([Issue(None, None, "--model", problem)])
    elif model_el is not None:
        model_path = resolve(path, text(model_el))
        problem = input_file_problem("model file", text(model_el), model_path)
        if problem:
            hint = ("; if it is made by `nmsctl calibrate`, run that first (or give --model)"
                    if not path_length_problem(model_path) and not model_path.exists() else "")
            issues.append(Issue(path, model_el.sourceline, "model", problem + hint))
            return None, None
    else:
        return None, None
    try:
        return read_model(model_path), model_path
    except SetupError as exc:
        issues.extend(exc.issues)
        return None, None


def read_trials(root, path: Path, issues: list[Issue], model, dofs) -> tuple[list[Trial], list[Path]]:
    """Every ``<trial>`` of a setup (names unique) and the data files they read."""
    trials, files, names = [], [], {}
    for el in children(root, "trial"):
        trial = _read_trial(el, path, issues, model, dofs)
        if trial is None:
            continue
        check_name(trial.name, "trial name", path=path, line=el.sourceline, element="trial", issues=issues)
        if trial.name in names:
            issues.append(Issue(path, el.sourceline, "trial", f"trial name '{trial.name}' used twice (also line "
                                f"{names[trial.name]}); names must be unique (they name the output folders)"))
        names[trial.name] = el.sourceline
        trials.append(trial)
        files += _trial_files(trial)
    if not trials and not children(root, "trial"):
        issues.append(Issue(path, root.sourceline, root.tag, "no <trial> given; add at least one"))
    return trials, files


def _trial_files(trial: Trial) -> list[Path]:
    files = [trial.excitations.file]
    files += [f for f in (trial.joint_angles, trial.mtu_lengths) if f is not None]
    files += list(trial.moment_arms.values()) + [m.file for m in trial.moments]
    return files


def _file(el, attr, path, issues, what):
    p = resolve(path, el.get(attr))
    problem = input_file_problem(f"{what} file", el.get(attr), p)
    if problem:
        issues.append(Issue(path, el.sourceline, el.tag, problem))
    return p


def _number(el, attr, default, path, issues, low=None, high=None, *, low_open=True, unit=""):
    """A finite number from attribute ``attr`` of ``el`` (``default`` when absent), in [low, high]
    (low end open unless told); None after a recorded problem.
    """
    raw = el.get(attr)
    if raw is None:
        return default
    v = parse_number(raw, attr, path=path, line=el.sourceline, element=el.tag, issues=issues)
    if v is None or (low is None and high is None):
        return v
    return check_range(v, attr, low, high, low_open=low_open, unit=unit, path=path, line=el.sourceline,
                       element=el.tag, issues=issues)


#: Bounds of the signal-processing attributes of <excitations> (Hz, seconds). The envelope
#: low-pass must also be below the file's Nyquist frequency (checked when the file is read).
LOWPASS_RANGE_HZ = (0.0, 1000.0)
SMOOTHING_RANGE_S = (0.0, 10.0)
#: Butterworth orders of the envelope filters: above 8 the band-pass of a 2 kHz recording is
#: numerically fragile and no EMG recipe uses one
MAX_FILTER_ORDER = 8


def _check_dof_columns(el, path, issues, model) -> None:
    """``<dof name=... column=.../>`` children of ``el`` must name model DOFs, each once (a typo
    used to be ignored, and the column looked for under the DOF's own name instead).
    """
    seen = {}
    for d in children(el, "dof"):
        name = d.get("name")
        if model is not None and name not in model.dof_names:
            issues.append(Issue(path, d.sourceline, f"dof name='{name}'", f"DOF '{name}' is not in the model"
                                f"{suggestion(name, model.dof_names)} (model DOFs: {', '.join(model.dof_names)})"))
        if name in seen:
            issues.append(Issue(path, d.sourceline, f"dof name='{name}'", f"DOF '{name}' given twice in "
                                f"<{el.tag}> (also line {seen[name]}); keep one"))
        seen.setdefault(name, d.sourceline)


def _read_trial(el, path, issues, model, dofs) -> Trial | None:
    name = el.get("name")
    lines = {}
    exc_el = once(el, "excitations", path, issues, required=True)
    excitation = None
    if exc_el is not None:
        lines["excitations"] = exc_el.sourceline
        kind = exc_el.get("type", "envelope")
        mapping = {}
        for m in children(exc_el, "mapping"):
            mp = _file(m, "file", path, issues, "excitation mapping")
            if mp.is_file():
                try:
                    mapping.update(read_ceinms_excitation_mapping(mp))
                except SetupError as exc:
                    issues.extend(exc.issues)
        mapped_at = {}
        for m in children(exc_el, "mtu"):
            if m.get("name") in mapped_at:
                issues.append(Issue(path, m.sourceline, f"mtu name='{m.get('name')}'", f"MTU '{m.get('name')}' is mapped "
                                    f"twice (also line {mapped_at[m.get('name')]}); give one <mtu> with a <channel> "
                                    "for each channel it takes"))
            mapped_at.setdefault(m.get("name"), m.sourceline)
            chans, chan_at = [], {}
            for c in children(m, "channel"):
                w = _number(c, "weight", 1.0, path, issues, 0.0, None, low_open=False)
                if text(c) in chan_at:  # it would count twice, silently
                    issues.append(Issue(path, c.sourceline, "channel", f"channel '{text(c)}' is listed twice for MTU "
                                        f"'{m.get('name')}' (also line {chan_at[text(c)]}); list it once (with "
                                        "weight=\"...\" for more weight)"))
                chan_at.setdefault(text(c), c.sourceline)
                chans.append((text(c), 1.0 if w is None else w))
            if model is not None and m.get("name") not in model.mtu_names:
                issues.append(Issue(path, m.sourceline, "mtu", f"MTU '{m.get('name')}' is not in the model{suggestion(m.get('name'), model.mtu_names)}"))
            mapping[m.get("name")] = chans
        n_before = len(issues)
        band = (_number(exc_el, "bandLow", 30.0, path, issues), _number(exc_el, "bandHigh", 300.0, path, issues))
        if len(issues) == n_before and not 0 < band[0] < band[1]:
            issues.append(Issue(path, exc_el.sourceline, "excitations", f"bandLow={band[0]:g}, bandHigh={band[1]:g}: need 0 < bandLow < bandHigh"))
        for attr in ("bandLow", "bandHigh", "lowPass", "order", "zeroPhase", "rectification"):
            if exc_el.get(attr) is not None and kind != "raw":
                issues.append(Issue(path, exc_el.sourceline, "excitations",
                                    f"{attr}={exc_el.get(attr)} applies to type=\"raw\" only (this trial's type is "
                                    f"\"{kind}\"); remove it, or set type=\"raw\" if the file holds raw EMG"))
        lowpass = _number(exc_el, "lowPass", 6.0, path, issues, *LOWPASS_RANGE_HZ, unit="Hz")
        smoothing = None
        if exc_el.get("smoothing") is not None:
            if kind != "cst":
                issues.append(Issue(path, exc_el.sourceline, "excitations",
                                    f"smoothing={exc_el.get('smoothing')} applies to type=\"cst\" only; remove it"))
            else:
                smoothing = _number(exc_el, "smoothing", None, path, issues, *SMOOTHING_RANGE_S, unit="s")
        baseline = _number(exc_el, "baselinePercentile", None, path, issues)
        if baseline is not None and not 0 <= baseline < 50:
            issues.append(Issue(path, exc_el.sourceline, "excitations",
                                f"baselinePercentile={exc_el.get('baselinePercentile')} must be in [0, 50) (e.g. 5: "
                                "each channel's floor is its 5th percentile over the trial)"))
            baseline = None
        order = _number(exc_el, "order", 2, path, issues, 1, MAX_FILTER_ORDER, low_open=False)
        excitation = ExcitationSpec(file=_file(exc_el, "file", path, issues, "excitation"), kind=kind,
                                    mapping=mapping, band_hz=band,
                                    lowpass_hz=6.0 if lowpass is None else lowpass,
                                    smoothing_s=smoothing,
                                    baseline_percentile=baseline,
                                    line=exc_el.sourceline,
                                    order=2 if order is None else int(order),
                                    zero_phase=exc_el.get("zeroPhase", "true") in ("true", "1"),
                                    rectification=exc_el.get("rectification", "full"))
    ja = once(el, "jointAngles", path, issues)
    lm = once(el, "mtuLengths", path, issues)
    joint_angles = mtu_lengths = None
    angle_columns, angle_deg = {}, None
    moment_arms = {}
    wanted = dofs or (model.dof_names if model else [])
    if ja is not None and lm is not None:
        issues.append(Issue(path, lm.sourceline, "mtuLengths", "give either <jointAngles> (lengths from the model's B-splines) or <mtuLengths> with <momentArms>, not both"))
    elif ja is not None:
        lines["jointAngles"] = ja.sourceline
        joint_angles = _file(ja, "file", path, issues, "joint-angle")
        angle_columns = {d.get("name"): d.get("column") for d in children(ja, "dof")}
        _check_dof_columns(ja, path, issues, model)
        angle_deg = {"deg": True, "rad": False}.get(ja.get("unit"))
        if model is not None:
            covered = {d for g in model.spline_groups for d in g.dofs}
            if not model.spline_groups:
                issues.append(Issue(path, ja.sourceline, "jointAngles", f"model '{model.path.name}' has no B-spline <kinematics>, so MTU lengths cannot be computed from joint angles; give <mtuLengths> and <momentArms> instead"))
            else:
                for d in wanted:
                    if d not in covered and d in model.dof_names:
                        issues.append(Issue(path, ja.sourceline, "jointAngles", f"DOF '{d}' is not in the model's B-spline kinematics (they cover {', '.join(sorted(covered))})"))
                # the run simulates every MTU of the model without <dofs>, also one spanning no DOF:
                # without a spline its length was 0 and the run an internal error
                splined = {m for g in model.spline_groups for m in g.mtus}
                run_mtus = model.subset([d for d in dofs if d in model.dof_names]).mtus if dofs else model.mtus
                for m in run_mtus:
                    if m.name not in splined:
                        issues.append(Issue(model.path, m.line, f"mtu '{m.name}'", "has no B-spline in <kinematics>, "
                                            "so its length cannot be computed from the joint angles (it spans no DOF, "
                                            "and a run without <dofs> simulates every MTU); add its spline, remove "
                                            f"the MTU, or list the DOFs to run in <dofs> of {path.name}"))
    elif lm is not None:
        lines["mtuLengths"] = lm.sourceline
        mtu_lengths = _file(lm, "file", path, issues, "MTU-length")
        for ma in children(el, "momentArms"):
            dof = ma.get("dof")
            if model is not None and dof not in model.dof_names:
                issues.append(Issue(path, ma.sourceline, "momentArms", f"DOF '{dof}' is not in the model{suggestion(dof, model.dof_names)}"))
            moment_arms[dof] = _file(ma, "file", path, issues, "moment-arm")
        for d in wanted:
            if d not in moment_arms and model is not None and d in model.dof_names:
                issues.append(Issue(path, lm.sourceline, "momentArms", f"no <momentArms dof=\"{d}\" file=\"...\"/> for DOF '{d}' (restrict the DOFs with <dofs> if it is not needed)"))
    else:
        issues.append(Issue(path, el.sourceline, f"trial name='{name}'", "needs <jointAngles file=.../> or <mtuLengths file=.../> with <momentArms>"))
    if children(el, "momentArms") and lm is None:
        issues.append(Issue(path, children(el, "momentArms")[0].sourceline, "momentArms", "<momentArms> goes with <mtuLengths>; with <jointAngles> the moment arms come from the B-splines"))
    moments = []
    for m in children(el, "jointMoments"):
        _check_dof_columns(m, path, issues, model)
        moments.append(MomentsSpec(file=_file(m, "file", path, issues, "joint-moment"),
                                   columns={d.get("name"): d.get("column") for d in children(m, "dof")},
                                   line=m.sourceline))
    tr = once(el, "timeRange", path, issues)
    time_range = None
    if tr is not None:
        lines["timeRange"] = tr.sourceline
        n_before = len(issues)
        time_range = (_number(tr, "start", None, path, issues), _number(tr, "end", None, path, issues))
        if len(issues) > n_before:
            time_range = None
        elif not time_range[1] > time_range[0]:
            issues.append(Issue(path, tr.sourceline, "timeRange", f"start={time_range[0]:g} must be before end={time_range[1]:g}"))
    if excitation is None:
        return None
    return Trial(name=name, excitations=excitation, joint_angles=joint_angles, angle_columns=angle_columns,
                 angles_in_degrees=angle_deg, mtu_lengths=mtu_lengths, moment_arms=moment_arms,
                 moments=moments, time_range=time_range, line=el.sourceline, lines=lines)


def read_ceinms_excitation_mapping(path) -> dict[str, list[tuple[str, float]]]:
    """Read a CEINMS excitation generator (``<emgGenerator>``) into MTU → [(channel, weight)].

    ``operation="assign"`` maps one channel; ``"mean"`` averages the listed channels;
    ``"nil"`` gives no excitation; ``"weightedSum"`` reads ``<input weight="w">ch</input>``
    children (or ``ch*w`` tokens). MTUs that the generator does not list and that have a channel
    of the same name keep the identity mapping.
    """
    path = Path(path)
    tree = parse_xml(path)
    root = tree.getroot()
    issues = []
    if root.tag not in ("emgGenerator", "excitationGenerator"):
        raise SetupError.at(path, root.sourceline, root.tag, "not a CEINMS excitation generator (root <emgGenerator>)")
    mapping = {}
    mapped_at = {}
    m_el = once(root, "mapping", path, issues)
    for e in children(m_el, "emg") + children(m_el, "excitation") if m_el is not None else []:
        mtu = e.get("id")
        if mtu is None:
            issues.append(Issue(path, e.sourceline, e.tag, "attribute 'id' is required (the MTU); add id=\"...\""))
            continue
        if mtu in mapped_at:
            issues.append(Issue(path, e.sourceline, f"{e.tag} id='{mtu}'", f"MTU '{mtu}' is mapped twice (also line "
                                f"{mapped_at[mtu]}); keep one"))
            continue
        mapped_at[mtu] = e.sourceline
        op = e.get("operation", "assign")
        inputs = [c for c in e if isinstance(c.tag, str)]
        tokens = text(e).split()
        # a channel twice would count twice (a mean's weights would no longer be equal)
        unique_names([t.partition("*")[0] for t in tokens] + [text(c) for c in inputs], "channel", path=path,
                     line=e.sourceline, element=f"{e.tag} id='{mtu}'", issues=issues)
        if op == "nil":
            mapping[mtu] = []
        elif op == "assign":
            if len(tokens) != 1:
                issues.append(Issue(path, e.sourceline, "emg", f"operation 'assign' for '{mtu}' needs exactly one channel, got {len(tokens)}"))
                continue
            mapping[mtu] = [(tokens[0], 1.0)]
        elif op == "mean":
            if not tokens:
                issues.append(Issue(path, e.sourceline, "emg", f"operation 'mean' for '{mtu}' lists no channel"))
                continue
            mapping[mtu] = [(t, 1.0 / len(tokens)) for t in tokens]
        elif op in ("weightedSum", "sum"):
            pairs = []
            for c in inputs:
                w = _number(c, "weight", 1.0, path, issues, 0.0, None, low_open=False)
                pairs.append((text(c), 1.0 if w is None else w))
            for t in tokens:
                ch, _, w_text = t.partition("*")
                w = 1.0
                if w_text:
                    w = parse_number(w_text, f"in {t!r}, the weight", path=path, line=e.sourceline,
                                     element=e.tag, issues=issues)
                    if w is not None:
                        w = check_range(w, f"in {t!r}, the weight", 0.0, None, path=path, line=e.sourceline, element=e.tag,
                                        issues=issues)
                pairs.append((ch, 1.0 if w is None else w))
            mapping[mtu] = pairs
        else:
            issues.append(Issue(path, e.sourceline, "emg", f"unknown operation '{op}'{suggestion(op, ['assign', 'mean', 'nil', 'weightedSum'])}"))
    if issues:
        raise SetupError(issues)
    return mapping


#: elements of a run setup that `nmsctl run` does not compute with: where the results go, a
#: description, and the report's cycle start times
NOT_COMPUTED = ("resultsDirectory", "description", "cycleStarts")


def setup_results_identity(path) -> str:
    """SHA-256 of what in the run setup ``path`` the results depend on.

    The setup's XML without comments, processing instructions, whitespace-only text and the
    elements in :data:`NOT_COMPUTED`, with every file it names (``file=`` attributes and
    ``<model>``, as :func:`~nmsctl.setup.xml.named_files` finds them) replaced by the SHA-256 of
    that file, in canonical form (C14N). So a copy of the setup given ``<cycleStarts>`` after the
    run (for the report), or moved with absolute paths to the same files, has the same identity;
    one that names other files, other contents or other values has another.
    """
    import copy
    import hashlib

    from lxml import etree

    from nmsctl.provenance import file_sha256

    path = Path(path)

    def content(value: str) -> str:
        f = resolve(path, value)
        return f"sha256:{file_sha256(f)}" if f.is_file() else f"missing:{value.strip()}"

    root = copy.deepcopy(parse_xml(path).getroot())
    for el in list(root.iter(etree.Comment, etree.ProcessingInstruction, *NOT_COMPUTED)):
        if el.getparent() is not None:  # (setups hold no mixed content: the tail removed with it is blank)
            el.getparent().remove(el)
    for el in root.iter():
        if el.get("file") is not None:
            el.set("file", content(el.get("file")))
        if el.tag == "model" and el.text and el.text.strip():
            el.text = content(el.text)
        if el.text is not None and not el.text.strip():
            el.text = None
        if el.tail is not None and not el.tail.strip():
            el.tail = None
    return hashlib.sha256(etree.tostring(root, method="c14n")).hexdigest()
