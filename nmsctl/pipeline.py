"""The one place where the stages are composed: inputs → activations → MTU states → moments.

``load_trial`` reads one trial's files (:func:`nmsctl.io.trial.read_raw_trial`, the only I/O) and
``prepare_trial`` checks and aligns them;
``simulate`` is a pure function of arrays; ``run_setup`` does both for every trial.
Shapes: ``(n_frames, n_mtus)`` for MTU quantities, ``(n_frames, n_mtus, n_dofs)`` for moment
arms, ``(n_frames, n_dofs)`` for joint quantities.
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field

import numpy as np

from nmsctl import activation as act
from nmsctl import excitation as exc
from nmsctl import joints, metrics
from nmsctl.check import (
    check_angle_units,
    check_covers,
    check_duration,
    check_outliers,
    check_sampling,
    check_unit_interval,
    closest,
    suggestion,
)
from nmsctl.closedloop import run_closed_loop
from nmsctl.errors import DataFileError, InputError, Issue, SetupError
from nmsctl.io.sto import Table
from nmsctl.io.trial import RawTrial, read_raw_trial
from nmsctl.kinematics import SplineGrid, evaluate_bspline, out_of_grid
from nmsctl.model import Model, RunSetup, Trial
from nmsctl.mtu.curves import CurveSet
from nmsctl.mtu.dynamics import MTUParameters, solve_elastic, solve_stiff
from nmsctl.mtu.model_inputs import (
    FORWARD_PARAMETERS,
    curve_set,
    model_parameters,
)
from nmsctl.mtu.nonphysical import (
    count_nonphysical,
    nonphysical_extremes,
    nonphysical_warnings,
)

log = logging.getLogger("nmsctl")



@dataclass
class TrialInputs:
    """One trial's inputs, aligned and in SI units.

    ``excitation`` is sampled at ``excitation_time`` (the EMG rate); everything else at ``time``.
    ``dmoment_arms`` is None when moment arms come from files (no joint angles to differentiate).
    """

    name: str
    mtu_names: list[str]
    dof_names: list[str]
    excitation_time: np.ndarray
    excitation: np.ndarray
    time: np.ndarray
    mtu_length: np.ndarray
    moment_arms: np.ndarray
    dmoment_arms: np.ndarray | None
    joint_angles: np.ndarray | None = None
    recorded_moments: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    #: the excitation already is the twitch response (type="muTwitch"): Eq. 1 is not applied again
    twitch_applied: bool = False
    #: MTUs without an EMG channel that a closed-loop mode must synthesise (<unmappedMTUs policy="synthesise">)
    synthesise: list[str] = field(default_factory=list)
    #: MTUs without an EMG channel held at zero excitation (<unmappedMTUs policy="zero">): a
    #: closed-loop mode does not synthesise them unless its <predictedMTUs> names them
    held_zero: list[str] = field(default_factory=list)
    #: how the excitations were made (file, envelope pipeline, normalisation divisors, unmapped MTUs),
    #: written to metrics.json and shown by the report
    emg: dict = field(default_factory=dict)


@dataclass
class TrialResult:
    """Outputs of one trial (see :func:`simulate` for the arrays)."""

    name: str
    time: np.ndarray
    mtu_names: list[str]
    dof_names: list[str]
    arrays: dict[str, np.ndarray]
    metrics: dict
    n_failed_equilibria: int
    warnings: list[str]
    #: kind -> {mtu: frames} of non-physical states (see :mod:`nmsctl.mtu.nonphysical`)
    nonphysical: dict[str, dict[str, int]] = field(default_factory=dict)
    #: how the excitations were made (:attr:`TrialInputs.emg`)
    emg: dict = field(default_factory=dict)


def _column(table: Table, candidates, what: str):
    for c in candidates:
        if c in table.labels:
            return table.data[:, table.labels.index(c)]
    raise DataFileError.at(table.path, table.label_line, f"column '{candidates[0]}'",
                           f"no column for {what} (looked for {', '.join(repr(c) for c in candidates)})"
                           f"{suggestion(candidates[0], table.labels)}")


def _resample(t_src, values, t_dst, axis=0):
    """Linear interpolation of ``values`` along ``axis`` from times ``t_src`` to ``t_dst``.

    Values beyond the ends are held (as :func:`numpy.interp`). Vectorised over all other axes.
    """
    values = np.asarray(values, dtype=float)
    if values.shape[axis] == t_dst.shape[0] and np.array_equal(t_src, t_dst):
        return values
    i1 = np.clip(np.searchsorted(t_src, t_dst, side="right"), 1, t_src.shape[0] - 1)
    i0 = i1 - 1
    w = np.clip((t_dst - t_src[i0]) / (t_src[i1] - t_src[i0]), 0.0, 1.0)
    shape = [1] * values.ndim
    shape[axis] = -1
    w = w.reshape(shape)
    return np.take(values, i0, axis=axis) * (1.0 - w) + np.take(values, i1, axis=axis) * w


#: Lowest plausible sampling rates (Hz) of a trial's files. Raw EMG below 500 Hz is aliased (its
#: power reaches 250-500 Hz); envelopes and CSTs drive the twitch filter at their own rate, which
#: needs >= 50 Hz to resolve delays of 10-100 ms; kinematics and moments are interpolated and need
#: >= 10 Hz for gait. A file with its time column in milliseconds reads 1000 times too slow.
MIN_RATE_HZ = {"raw": 500.0, "envelope": 50.0, "cst": 50.0, "muTwitch": 50.0, "kinematics": 10.0}


#: No human MTU is longer than a few metres, and no moment arm exceeds a few decimetres: beyond
#: these a unit slip (millimetres) or a broken spline is certain.
MAX_MTU_LENGTH_M = 5.0
MAX_MOMENT_ARM_M = 0.5
#: No human joint moment reaches 5 kN*m (peak knee and hip moments are a few hundred N*m): beyond
#: it the file is in N*mm or corrupt.
MAX_JOINT_MOMENT_NM = 5000.0


def _moment_value_issues(table, j) -> list:
    """A joint-moment column's values: no isolated outlier (one 1e300 made R2 nan and RMSE inf),
    nothing beyond :data:`MAX_JOINT_MOMENT_NM`.
    """
    bad = check_outliers(table, [j], "joint-moment", part="column")
    if bad:
        return bad
    x = table.data[:, j]
    big = np.abs(x) > MAX_JOINT_MOMENT_NM
    if big.any():
        r = int(np.argmax(np.abs(x)))
        n = int(big.sum())
        why = ("N*mm given?): joint moments are in N*m" if n > 0.05 * x.size else
               "a corrupt value?): remove or interpolate it, or crop the trial to exclude it")
        return [Issue(table.path, table.line_of(r), f"column '{table.labels[j]}'",
                      f"joint moment {x[r]:.4g} N*m in row {r + 1} is beyond {MAX_JOINT_MOMENT_NM:g} N*m "
                      f"({n} such row{'s' if n > 1 else ''}; {why}")]
    return []


def _check_table(table, what, min_rate, issues):
    issues.extend(check_sampling(table, what, min_rate=min_rate))


def _missing_channels(mtu_names, etab, mapping, setup, spec) -> tuple[list, list]:
    """Channels the mapping names that the excitation file lacks (one Issue each), and the MTUs
    with no mapping and no channel of their name (handled by the setup's ``<unmappedMTUs>``).
    """
    labels = set(etab.labels)
    issues, unmapped = [], []
    for m in mtu_names:
        if m not in mapping:
            if m not in labels:
                unmapped.append(m)
            continue
        for c in [c if isinstance(c, str) else c[0] for c in mapping[m]]:
            if c not in labels:
                issues.append(Issue(etab.path, etab.label_line or None, f"column '{c}'",
                                    f"MTU '{m}' mapped to channel '{c}', which {etab.path.name} does not have"
                                    f"{suggestion(c, etab.labels)}; map it in <excitations> ({setup.path.name} line "
                                    f"{spec.line}) or fix the file"))
    return issues, unmapped


def _unmapped_issue(unmapped, etab, setup, spec) -> Issue:
    """One problem for every MTU without a channel (policy "error"): the list once, and the ways out."""
    def named(m):  # a channel named almost like the MTU is likely a typo in one of them
        best = closest(m, etab.labels)
        return f"{m} (did you mean channel '{best}'?)" if best else m

    shown = ", ".join(named(m) for m in unmapped[:40]) + (f", ... ({len(unmapped) - 40} more)"
                                                          if len(unmapped) > 40 else "")
    return Issue(setup.path, spec.line, "unmappedMTUs",
                 f"{len(unmapped)} of the model's MTUs have no EMG channel (no <mtu> mapping in <excitations> and no "
                 f"channel of their name in {etab.path.name}): {shown}; map them in <excitations> "
                 "(<mtu name=\"...\"><channel>label</channel></mtu>), or say what to do with them: "
                 "<unmappedMTUs policy=\"zero\"/> (no excitation: passive force only) or policy=\"synthesise\" "
                 "(excitations made by a closed-loop <mode type=\"hybrid\"> or synergyExtrapolation)")


@dataclass
class EmgDivisors:
    """What every raw EMG channel's envelope is divided by (:func:`emg_normalisation`).

    ``by_value``, ``by_mvc`` and ``by_trials`` map a channel to ``(divisor in V, source)``; ``method``
    says which applies to a channel in none of the first two; ``skipped`` maps a channel that
    could not give a maximum (flat, non-finite) to why.
    """

    method: str
    by_value: dict = field(default_factory=dict)
    by_mvc: dict = field(default_factory=dict)
    by_trials: dict = field(default_factory=dict)
    skipped: dict = field(default_factory=dict)
    envelope: dict = field(default_factory=dict)

    def divisor(self, channel: str):
        """``(divisor, source)``, or None when the channel takes its trial's own maximum."""
        for table in (self.by_value, self.by_mvc):
            if channel in table:
                return table[channel]
        if self.method == "maxOverTrials":
            return self.by_trials.get(channel, (None, self.skipped.get(channel, "in no recording of the set")))
        if self.method == "mvc":
            return (None, self.skipped.get(channel, "in no <mvc> recording"))
        return None


def _envelope_peaks(table, spec, issues, what) -> tuple[dict, dict]:
    """Per channel of ``table``: (maximum of its envelope, where), and why a channel has none."""
    peaks, skipped = {}, {}
    issues.extend(check_sampling(table, what, min_rate=MIN_RATE_HZ["raw"]))
    if table.time.size < 2 or issues:
        return peaks, skipped
    nyq = table.sampling_rate / 2
    for attr, v in (("bandHigh", spec.band_hz[1]), ("lowPass", spec.lowpass_hz)):
        if v >= nyq:
            issues.append(Issue(table.path, None, None, f"{attr}={v:g} Hz of the trials' <excitations> is not below "
                                f"the Nyquist frequency of this recording ({nyq:g} Hz); lower {attr}"))
            return peaks, skipped
    for j, ch in enumerate(table.labels):
        x = table.data[:, j]
        if not np.all(np.isfinite(x)):
            skipped[ch] = f"non-finite samples in {table.path.name}"
            continue
        if np.ptp(x) == 0:
            skipped[ch] = f"constant in {table.path.name}"
            continue
        try:
            env = exc.emg_envelope(x, table.sampling_rate, band=spec.band_hz, lowpass=spec.lowpass_hz,
                                   order=spec.order, zero_phase=spec.zero_phase, rectification=spec.rectification,
                                   normalise_to=1.0)
        except ValueError as e:
            issues.append(Issue(table.path, None, f"column '{ch}'", f"cannot compute its envelope ({e}); give a longer "
                                "recording"))
            continue
        k = int(np.argmax(env))
        peaks[ch] = (float(env[k]), float(table.time[k]))
    return peaks, skipped


def emg_normalisation(setup) -> EmgDivisors | None:
    """The divisors of ``setup``'s ``<emgNormalisation>`` (None without one), computed once.

    Each recording of the set (``method="maxOverTrials"``) and each MVC recording is read
    (:func:`nmsctl.io.trial.read_excitation_table`: tables or C3D files) and every channel's envelope
    computed with the trials' envelope pipeline, unnormalised (volts for EMG in volts); a channel's
    divisor is the largest envelope value over the recordings that have it. The result is kept on
    the specification, so that every trial, fold and replicate of a setup uses the same divisors.

    Raises
    ------
    DataFileError
        A recording that cannot be read, or too slow a sampling rate for the envelope filters;
        an MVC recording without a channel it is named for.
    """
    from nmsctl.io.trial import read_excitation_table

    spec = getattr(setup, "normalisation", None)
    if spec is None:
        return None
    if spec.result is not None:
        return spec.result
    env = spec.envelope
    out = EmgDivisors(method=spec.method, envelope=env.envelope_settings())
    issues: list[Issue] = []

    def peaks_of(path, what):
        try:
            table = read_excitation_table(path)
        except DataFileError as e:
            issues.extend(e.issues)
            return None, {}, {}
        n0 = len(issues)
        peaks, skipped = _envelope_peaks(table, env, issues, what)
        return (table if len(issues) == n0 else None), peaks, skipped

    if spec.method == "maxOverTrials":
        for name, path, _ in spec.recordings:
            table, peaks, skipped = peaks_of(path, "raw EMG")
            for ch, (v, t) in peaks.items():
                if ch not in out.by_trials or v > out.by_trials[ch][0]:
                    out.by_trials[ch] = (v, t, name)
            for ch, why in skipped.items():
                out.skipped.setdefault(ch, why)
        names = ", ".join(n for n, _, _ in spec.recordings)
        out.by_trials = {ch: (v, f"maximum over the trials {names} (at {t:.3f} s of {n})")
                         for ch, (v, t, n) in out.by_trials.items()}
    for path, chans, line in spec.mvc:
        table, peaks, skipped = peaks_of(path, "MVC EMG")
        if table is None:
            continue
        for ch in chans or table.labels:
            if ch not in table.labels:
                issues.append(Issue(setup.path, line, "mvc", f"channel '{ch}' is not in {path.name}"
                                    f"{suggestion(ch, table.labels)}"))
            elif ch in peaks:
                v, t = peaks[ch]
                if ch not in out.by_mvc or v > out.by_mvc[ch][0]:
                    out.by_mvc[ch] = (v, f"MVC {path.name} (maximum at {t:.3f} s)")
            elif chans:  # named for this channel, which gives no maximum
                issues.append(Issue(path, None, f"column '{ch}'", f"the MVC recording's channel '{ch}' has no envelope "
                                    f"maximum ({skipped.get(ch)}); record the MVC again or remove it from <mvc> "
                                    f"({setup.path.name} line {line})"))
    known = set()  # the channels of the trials' raw EMG, which a <value> must name
    for path in spec.trial_files if spec.values else ():
        try:
            known.update(read_excitation_table(path).labels)
        except DataFileError:
            known = None  # the trial reports its own file
            break
    for ch, (v, line) in spec.values.items():
        if known is not None and ch not in known:
            issues.append(Issue(setup.path, line, "value", f"channel '{ch}' is in no raw EMG file of this setup's "
                                f"trials{suggestion(ch, sorted(known))}; name one of their channels, or remove it"))
        out.by_value[ch] = (v, f"given in {setup.path.name} line {line}")
    if issues:
        raise DataFileError(issues)
    spec.result = out
    return out


#: a trial's envelope peak this many times above or below its divisor suggests a unit mistake
#: (mV against V) rather than physiology: warned about
UNIT_MISTAKE_RATIO = 100.0


def _raw_envelopes(etab, used, spec, divisors, trial, setup, warnings) -> tuple[np.ndarray, dict]:
    """Envelopes of the used raw channels, each divided by its divisor; and the divisors, for the outputs."""
    raw = etab.data[:, used]
    bad = [(etab.labels[j], ~np.isfinite(etab.data[:, j])) for j in used if not np.all(np.isfinite(etab.data[:, j]))]
    if bad:
        raise DataFileError([Issue(etab.path, None, f"column '{c}'",
                                   f"{int(gap.sum())} of {gap.size} raw EMG samples are NaN or infinite (the first at "
                                   f"{etab.time[np.argmax(gap)]:g} s); the channel has gaps: fill them in the "
                                   "acquisition software, or map another channel")
                             for c, gap in bad])
    try:
        env = exc.emg_envelope(raw, etab.sampling_rate, band=spec.band_hz, lowpass=spec.lowpass_hz, order=spec.order,
                               zero_phase=spec.zero_phase, rectification=spec.rectification, normalise_to=1.0)
    except ValueError as e:  # a record too short for the zero-lag filters
        raise DataFileError.at(etab.path, None, None, f"cannot compute the envelope of this raw EMG ({e}); "
                               "give a longer record") from None
    factors, problems, own = {}, [], []
    unit = {etab.labels[j]: etab.metadata.get(f"unit:{etab.labels[j]}") for j in used}
    for k, j in enumerate(used):
        ch = etab.labels[j]
        got = divisors.divisor(ch) if divisors is not None else None
        if got is None:
            d, source = float(env[:, k].max()), "this trial's own maximum"
            own.append(ch)
        elif got[0] is None:
            where = setup.normalisation.line if setup.normalisation is not None else None
            problems.append(Issue(setup.path, where, "emgNormalisation",
                                  f"trial '{trial.name}' uses channel '{ch}', which has no divisor: {got[1]} "
                                  f"(method=\"{divisors.method}\"); add an <mvc> recording or a "
                                  f"<value channel=\"{ch}\"> for it, or name trials that have it"))
            continue
        else:
            d, source = got
        factors[ch] = {"divisor": d, "unit": unit[ch] or "as in the file", "source": source,
                       "trial_peak_over_divisor": float(env[:, k].max() / d)}
        env[:, k] /= d
    if problems:
        raise SetupError(problems)
    not_volts = sorted(ch for ch in unit if unit[ch] not in (None, "V"))
    if not_volts:
        warnings.append(f"{trial.name}: channel(s) {', '.join(repr(c) for c in not_volts)} of {etab.path.name} have "
                        f"ANALOG:UNITS {', '.join(repr(unit[c]) for c in not_volts)}, not a voltage; used as raw EMG "
                        "as stored (check that they are EMG channels)")
    if own and len(own) == len(used):
        warnings.append(f"{trial.name}: raw EMG envelopes normalised to each channel's own maximum in this trial "
                        f"({len(own)} channels): a task's own maximum is not a maximal contraction, so every muscle "
                        "reaches full activation at its peak; normalise across the subject's trials with "
                        f"<emgNormalisation method=\"maxOverTrials\"/> in {setup.path.name} (or to MVC trials: "
                        "<mvc file=\"...\"/>), or calibrate the strength")
    units_hint = ("check that the divisor's recording and the trial are in the same unit (an MVC in mV for a trial "
                  "in V is a factor 1000) and that a <value> is in volts")
    over = {ch: f["trial_peak_over_divisor"] for ch, f in factors.items() if f["trial_peak_over_divisor"] > 1 + 1e-9}
    if over:
        worst = max(over, key=over.get)
        warnings.append(f"{trial.name}: the envelope of {len(over)} channel(s) exceeds its divisor (worst '{worst}': "
                        f"{over[worst]:.3g} x its divisor, {factors[worst]['source']}); excitations above 1 are "
                        "clipped" + (f"; {units_hint}" if over[worst] >= UNIT_MISTAKE_RATIO else ""))
    # a divisor far above everything the trial reaches leaves the muscle silent: a unit mistake
    # far more often than a muscle that never exceeds 1 % of its maximum
    under = {ch: f["trial_peak_over_divisor"] for ch, f in factors.items()
             if f["trial_peak_over_divisor"] < 1 / UNIT_MISTAKE_RATIO}
    if under:
        worst = min(under, key=under.get)
        warnings.append(f"{trial.name}: the envelope of {len(under)} channel(s) peak below "
                        f"{100 / UNIT_MISTAKE_RATIO:g}% of their divisor (worst '{worst}': {under[worst]:.3g} x its "
                        f"divisor, {factors[worst]['source']}), so their excitation stays near zero; {units_hint}")
    return env, factors


def load_trial(setup: RunSetup, trial: Trial, model: Model) -> TrialInputs:
    """Read one trial's files (:func:`nmsctl.io.trial.read_raw_trial`), then check and align them
    (:func:`prepare_trial`).

    Every check ``run`` relies on happens here (``run --check`` calls this through
    :func:`load_setup`), and the problems of all the trial's files are reported together.

    Raises
    ------
    DataFileError, SetupError
        Naming the file and the column/row, or the setup's line (e.g. a time range outside the data).
    """
    model_dofs = model.dof_names
    return prepare_trial(setup, trial, model, read_raw_trial(trial, model_dofs))


def prepare_trial(setup: RunSetup, trial: Trial, model: Model, raw: RawTrial) -> TrialInputs:
    """Check one trial's tables and turn them into aligned model inputs (no file is read here).

    Checks sampling, coverage, units and value ranges (:mod:`nmsctl.check`), maps EMG channels to
    MTUs, computes the envelope (raw EMG) or CST excitation, evaluates the B-splines (or takes
    lengths and moment arms from the tables), and keeps the frames inside the time range and the
    excitations' span. Each phase reports every problem it finds at once (``DataFileError``).
    """
    warnings: list[str] = []
    mapped = _check_trial_tables(setup, trial, model, raw, warnings)
    excitation, emg = _trial_excitations(setup, trial, model, raw.excitations, mapped, warnings)
    twitch_applied = trial.excitations.kind == "muTwitch"  # mu_twitch.sto of `nmsctl analyze twitch`, used as is
    if trial.joint_angles is not None:
        time, lengths, arms, darms, angles = _kinematics_from_angles(setup, trial, model, raw.kinematics, warnings)
    else:
        time, lengths, arms = _kinematics_from_tables(trial, model, raw.kinematics, raw.moment_arms, warnings)
        darms = angles = None
    keep = _frames_kept(setup, trial, raw.excitations.time, time, warnings)
    t_first, t_last = float(time[keep][0]), float(time[keep][-1])
    recorded = _recorded_moments(trial, model, raw.moments, time, t_first, t_last)
    sel = lambda a: None if a is None else a[keep]  # noqa: E731
    return TrialInputs(name=trial.name, mtu_names=model.mtu_names, dof_names=model.dof_names,
                       excitation_time=raw.excitations.time, excitation=excitation, time=time[keep],
                       mtu_length=lengths[keep], moment_arms=arms[keep], dmoment_arms=sel(darms),
                       joint_angles=sel(angles), recorded_moments=sel(recorded), warnings=warnings,
                       twitch_applied=twitch_applied, synthesise=mapped.synthesise,
                       held_zero=mapped.unmapped if mapped.policy == "zero" else [], emg=emg)


@dataclass
class _Mapped:
    """The channel -> MTU mapping of a trial, after its checks (:func:`_check_trial_tables`)."""

    weights: np.ndarray
    unmapped: list
    policy: str
    synthesise: list


def _check_trial_tables(setup: RunSetup, trial: Trial, model: Model, raw: RawTrial, warnings: list) -> _Mapped:
    """Phase 1: sampling and values of every table, the channel mapping (every problem at once)."""
    mtu_names = model.mtu_names
    issues: list = []
    spec = trial.excitations
    etab, ktab, mtabs, idtabs = raw.excitations, raw.kinematics, raw.moment_arms, raw.moments
    weights = None
    _check_table(etab, {"raw": "raw EMG", "cst": "CST"}.get(spec.kind, "EMG envelope"),
                 MIN_RATE_HZ[spec.kind], issues)
    # the mapping may cover MTUs this run does not simulate (<dofs> restricts the model)
    mapping = {k: v for k, v in spec.mapping.items() if k in mtu_names}
    missing, unmapped = _missing_channels(mtu_names, etab, mapping, setup, spec)
    issues += missing
    policy = getattr(setup, "unmapped_policy", "error")
    synthesise = []
    if unmapped:
        if policy == "error":
            issues.append(_unmapped_issue(unmapped, etab, setup, spec))
        else:  # "zero" or "synthesise": no excitation recorded for them
            mapping.update({m: [] for m in unmapped})
            if policy == "zero":
                warnings.append(f"{trial.name}: {len(unmapped)} MTUs without an EMG channel get zero excitation "
                                f"(<unmappedMTUs policy=\"zero\">, {setup.path.name} line {setup.unmapped_line}), so "
                                f"passive force only: {', '.join(unmapped)}")
            else:
                synthesise = list(unmapped)
    if not missing and not (unmapped and policy == "error"):
        try:
            weights = exc.mapping_matrix(mtu_names, etab.labels, mapping)
        except ValueError as e:
            issues.append(Issue(etab.path, etab.label_line, "excitation channels",
                                f"{e} (mapping in {setup.path.name} line {spec.line})"))
    if weights is not None:
        used = [int(j) for j in np.flatnonzero(np.any(weights != 0, axis=0))]
        if spec.kind == "envelope":
            bad, warn = check_unit_interval(etab, used, "EMG envelopes")
            issues += bad
            warnings += [f"{trial.name}: {w}" for w in warn]
        elif spec.kind == "raw":
            issues += check_outliers(etab, used, "raw EMG")
            # the zero-lag low-pass needs about one period of its cut-off: shorter records gave
            # garbage envelopes (all negative) instead of an error
            issues += check_duration(etab, 1.0 / spec.lowpass_hz, "raw EMG",
                                     f"an envelope low-passed at {spec.lowpass_hz:g} Hz (lowPass of <excitations>, "
                                     f"{setup.path.name} line {spec.line})")
            if etab.time.size >= 2:
                nyq = etab.sampling_rate / 2
                for attr, v in (("bandHigh", spec.band_hz[1]), ("lowPass", spec.lowpass_hz)):
                    if v >= nyq:
                        issues.append(Issue(setup.path, spec.line, "excitations",
                                            f"{attr}={v:g} Hz is not below the Nyquist frequency of "
                                            f"{etab.path.name} ({nyq:g} Hz); lower {attr}"))
        elif spec.kind == "cst" and spec.smoothing_s is not None and etab.time.size >= 2:
            duration = float(etab.time[-1] - etab.time[0])
            if spec.smoothing_s > duration:
                issues.append(Issue(setup.path, spec.line, "excitations",
                                    f"smoothing={spec.smoothing_s:g} s is longer than the CST record "
                                    f"({duration:g} s in {etab.path.name}); use a window of 0.05-0.5 s"))
    _check_table(ktab, "joint-angle" if trial.joint_angles is not None else "MTU-length",
                 MIN_RATE_HZ["kinematics"], issues)
    for d, t in mtabs.items():
        _check_table(t, f"moment-arm ('{d}')", MIN_RATE_HZ["kinematics"], issues)
    for _, t in idtabs:
        _check_table(t, "joint-moment", MIN_RATE_HZ["kinematics"], issues)
    if issues:
        raise DataFileError(issues)
    return _Mapped(weights=weights, unmapped=unmapped, policy=policy, synthesise=synthesise)


def _trial_excitations(setup: RunSetup, trial: Trial, model: Model, etab: Table, mapped: _Mapped,
                       warnings: list) -> tuple[np.ndarray, dict]:
    """Phase 2: the MTU excitations (envelopes, CST, normalisation, channel weights) and the
    record of how they were made (``emg`` of the results).
    """
    mtu_names, spec = model.mtu_names, trial.excitations
    weights, unmapped, policy = mapped.weights, mapped.unmapped, mapped.policy
    data = etab.data
    emg = {"file": str(etab.path), "type": spec.kind}
    if unmapped:
        emg["unmapped_mtus"] = {"policy": policy, "mtus": list(unmapped)}
    if "c3d" in etab.metadata:
        emg["c3d"] = json.loads(etab.metadata["c3d"])
    if spec.kind == "raw":
        # only the channels the mapping uses: an unused flat channel (a disconnected electrode) is fine
        used = [int(j) for j in np.flatnonzero(np.any(weights != 0, axis=0))]
        flat = [etab.labels[j] for j in used if np.ptp(etab.data[:, j]) == 0]
        if flat:
            raise DataFileError([Issue(etab.path, etab.label_line or None, f"column '{c}'",
                                       "raw EMG is constant over the whole file (a disconnected electrode?), so it "
                                       "has no envelope to normalise; map another channel or none to this MTU")
                                 for c in flat])
        data = np.zeros_like(etab.data)
        divisors = emg_normalisation(setup)
        data[:, used], factors = _raw_envelopes(etab, used, spec, divisors, trial, setup, warnings)
        emg["envelope"] = spec.envelope_settings()
        emg["normalisation"] = {"method": divisors.method if divisors is not None else "trial",
                                "channels": factors}
    elif spec.kind == "cst":
        data = exc.cst_excitation(data, etab.sampling_rate, smoothing_s=spec.smoothing_s)
    if spec.baseline_percentile is not None:
        data = exc.remove_baseline(data, spec.baseline_percentile)
    excitation = exc.map_excitations(data, weights)
    # channel weights summing above 1 can lift an excitation made of normalised channels above 1,
    # where the model clips it: count those samples (a mean's weights sum to 1)
    for i, m in enumerate(mtu_names):
        total = float(weights[i].sum())
        over = excitation[:, i] > 1.0 + 1e-6
        if total > 1.0 + 1e-9 and over.any():
            peak = int(np.nanargmax(excitation[:, i]))
            warnings.append(f"{trial.name}: MTU '{m}': its channel weights sum to {total:g} (mapping in "
                            f"{setup.path.name} line {spec.line}), so its excitation exceeds 1 on {int(over.sum())} "
                            f"of {over.size} samples (max {float(excitation[peak, i]):.4g} at {etab.time[peak]:g} s); "
                            "clipped to 1")
    return excitation, emg


def _kinematics_from_angles(setup: RunSetup, trial: Trial, model: Model, atab: Table, warnings: list):
    """Phase 3 (joint angles): MTU lengths, moment arms and their derivatives from the B-splines;
    ``(time, lengths, arms, darms, angles)``.
    """
    mtu_names, dof_names = model.mtu_names, model.dof_names
    issues: list = []
    deg = atab.in_degrees if trial.angles_in_degrees is None else trial.angles_in_degrees
    needed = sorted({d for g in model.spline_groups for d in g.dofs}, key=lambda d: (d not in dof_names, d))
    cols, col_index = [], []
    for d in needed:
        col = trial.angle_columns.get(d)
        try:
            cols.append(_column(atab, [col] if col else [d], f"joint angle '{d}'"))
            col_index.append(atab.labels.index(col or d))
        except DataFileError as e:
            issues.extend(e.issues)
    source = ("unit in " + setup.path.name if trial.angles_in_degrees is not None
              else f"inDegrees={'yes' if atab.in_degrees else 'no'} in its header"
              if any(k.lower() == "indegrees" for k in atab.metadata) else "no inDegrees in its header")
    bad, warn = check_angle_units(atab, col_index, deg, trial.angles_in_degrees is not None, source=source,
                                  declared_at=f"unit=\"{'deg' if deg else 'rad'}\" in {setup.path.name} line "
                                              f"{trial.lines.get('jointAngles')}")
    issues += bad
    warnings += [f"{trial.name}: {w}" for w in warn]
    if issues:
        raise DataFileError(issues)
    angle_by_dof = {d: (np.radians(c) if deg else c) for d, c in zip(needed, cols)}
    time = atab.time
    n = time.shape[0]
    lengths = np.zeros((n, len(mtu_names)))
    arms = np.zeros((n, len(mtu_names), len(dof_names)))
    darms = np.zeros_like(arms)
    index = {m: i for i, m in enumerate(mtu_names)}
    for g in model.spline_groups:
        members = [i for i, m in enumerate(g.mtus) if m in index]
        if not members:
            continue
        grid = SplineGrid(names=tuple(g.dofs), lower=g.lower, upper=g.upper, n_nodes=g.n_nodes)
        q = np.column_stack([angle_by_dof[d] for d in g.dofs])
        outside = out_of_grid(grid, q)
        for d, count in zip(g.dofs, outside):
            if count:
                c = g.dofs.index(d)
                beyond = np.maximum(grid.lower[c] - q[:, c], q[:, c] - grid.upper[c])
                far = int(np.argmax(beyond))
                w = (f"{trial.name}: {count} frames of '{d}' outside the B-spline grid "
                     f"[{np.degrees(grid.lower[c]):.1f}, {np.degrees(grid.upper[c]):.1f}] deg (farthest "
                     f"{np.degrees(q[far, c]):.1f} deg at {time[far]:g} s); clamped")
                if w not in warnings:
                    warnings.append(w)
        L, r, dr = evaluate_bspline(grid, g.coefficients[members], q, derivatives=2)
        cols_m = [index[g.mtus[i]] for i in members]
        lengths[:, cols_m] = L
        for j, d in enumerate(g.dofs):
            if d in dof_names:
                k = dof_names.index(d)
                arms[:, cols_m, k] = r[:, :, j]
                darms[:, cols_m, k] = dr[:, :, j]
        for i, c in zip(members, cols_m):
            bad = ~(np.isfinite(lengths[:, c]) & (lengths[:, c] > 0) & (lengths[:, c] <= MAX_MTU_LENGTH_M))
            if bad.any():
                issues.append(Issue(model.path, g.line, f"mtu name='{g.mtus[i]}'",
                                    f"its B-spline gives {int(bad.sum())} MTU lengths that are not finite or outside "
                                    f"(0, {MAX_MTU_LENGTH_M:g}] m over trial '{trial.name}' (e.g. "
                                    f"{lengths[np.argmax(bad), c]:g} m); check the spline coefficients (they are "
                                    "MTU lengths in metres)"))
            big = np.abs(arms[:, c]).max(axis=1) > MAX_MOMENT_ARM_M
            if big.any() and not bad.any():
                issues.append(Issue(model.path, g.line, f"mtu name='{g.mtus[i]}'",
                                    f"its B-spline gives moment arms beyond {MAX_MOMENT_ARM_M:g} m on {int(big.sum())} "
                                    f"frames of trial '{trial.name}' (largest {np.abs(arms[:, c]).max():g} m); check "
                                    "the spline coefficients (MTU lengths in metres, angles in radians)"))
    angles = np.column_stack([angle_by_dof.get(d, np.full(n, np.nan)) for d in dof_names])
    if issues:
        raise DataFileError(issues)
    return time, lengths, arms, darms, angles


def _kinematics_from_tables(trial: Trial, model: Model, ltab: Table, mtabs: dict, warnings: list):
    """Phase 3 (lengths and moment arms given as tables): ``(time, lengths, arms)``."""
    mtu_names, dof_names = model.mtu_names, model.dof_names
    issues: list = []
    time = ltab.time
    lengths = np.zeros((time.shape[0], len(mtu_names)))
    for i, m in enumerate(mtu_names):
        try:
            lengths[:, i] = _column(ltab, [m], f"MTU length of '{m}'")
        except DataFileError as e:
            issues.extend(e.issues)
            continue
        bad = (lengths[:, i] <= 0) | (lengths[:, i] > MAX_MTU_LENGTH_M)
        if bad.any():
            r = int(np.argmax(bad))
            issues.append(Issue(ltab.path, ltab.line_of(r), f"column '{m}'",
                                f"MTU length {lengths[r, i]:g} m in row {r + 1} is not in (0, {MAX_MTU_LENGTH_M:g}] m "
                                f"({int(bad.sum())} such rows); MTU lengths are in metres"))
    arms = np.zeros((time.shape[0], len(mtu_names), len(dof_names)))
    for k, d in enumerate(dof_names):
        mtab = mtabs[d]
        spanning = model.dof(d).mtus
        try:
            vals = np.column_stack([_column(mtab, [m], f"moment arm of '{m}' about '{d}'") for m in spanning])
        except DataFileError as e:
            issues.extend(e.issues)
            continue
        issues.extend(check_covers(mtab, time[0], time[-1], f"the moment arms in {mtab.path.name}"))
        for j, m in enumerate(spanning):
            big = np.abs(vals[:, j]) > MAX_MOMENT_ARM_M
            if big.any():
                r = int(np.argmax(big))
                issues.append(Issue(mtab.path, mtab.line_of(r), f"column '{m}'",
                                    f"moment arm {vals[r, j]:g} m in row {r + 1} is beyond {MAX_MOMENT_ARM_M:g} m "
                                    f"({int(big.sum())} such rows): moment arms are in metres (millimetres "
                                    "given?)"))
        vals = _resample(mtab.time, vals, time)
        for j, m in enumerate(spanning):
            arms[:, mtu_names.index(m), k] = vals[:, j]
    warnings.append(f"{trial.name}: moment arms come from files, so the dr/dtheta*F term of joint stiffness is omitted")
    if issues:
        raise DataFileError(issues)
    return time, lengths, arms


def _frames_kept(setup: RunSetup, trial: Trial, etime: np.ndarray, time: np.ndarray, warnings: list) -> np.ndarray:
    """Phase 4: the kinematic frames inside the time range and the excitations' span."""
    # time range: frames inside the requested range and inside the excitation span
    t0, t1 = etime[0], etime[-1]
    kin_file = (trial.joint_angles or trial.mtu_lengths).name
    spans = (f"{trial.excitations.file.name} covers {t0:g}-{t1:g} s and {kin_file} {time[0]:g}-{time[-1]:g} s"
             + ("" if max(time[0], t0) < min(time[-1], t1) else
                ", which do not overlap: put the files' time columns on one clock"))
    if trial.time_range is not None:
        start, end = trial.time_range
        span = (max(time[0], t0), min(time[-1], t1))
        if start < span[0] - 1e-9 or end > span[1] + 1e-9:
            fix = f"; choose a window within {span[0]:g}-{span[1]:g} s" if span[0] < span[1] else ""
            raise SetupError.at(setup.path, trial.lines.get("timeRange"), "timeRange",
                                f"start={start:g}, end={end:g} s is outside the data of trial '{trial.name}': "
                                f"{spans}{fix}")
    else:
        start, end = t0, t1
    keep = (time >= start - 1e-9) & (time <= end + 1e-9) & (time >= t0 - 1e-9) & (time <= t1 + 1e-9)
    if trial.time_range is None and keep.sum() >= 4:
        # no window given: the trial is the kinematics, and the frames the excitations do not
        # cover are dropped -- say so, with the count, so that a short EMG file is not missed
        dropped = int((~keep).sum())
        if dropped:
            warnings.append(f"{trial.name}: the excitations in {trial.excitations.file.name} cover {t0:g}-{t1:g} s "
                            f"but the kinematics {time[0]:g}-{time[-1]:g} s; {dropped} of {time.shape[0]} kinematic "
                            "frames outside the excitations are not simulated (give <timeRange> to choose the window)")
    if keep.sum() < 4:
        window = (f" and the time range {trial.time_range[0]:g}-{trial.time_range[1]:g} s"
                  if trial.time_range is not None else "")
        raise DataFileError.at(trial.excitations.file, None, "time",
                               f"trial '{trial.name}': fewer than 4 kinematic frames lie inside both the excitations "
                               f"and the kinematics{window} ({spans}); check the files' time columns")
    return keep


def _recorded_moments(trial: Trial, model: Model, idtabs, time: np.ndarray, t_first: float, t_last: float):
    """Phase 5: the inverse-dynamics moments per DOF on the kinematic frames, or None."""
    dof_names = model.dof_names
    issues: list = []
    # recorded moments: they must cover the frames used (values held beyond the ends of the file
    # would be compared with the model as if they were measured)
    recorded = None
    if trial.moments:
        recorded = np.full((time.shape[0], len(dof_names)), np.nan)
        for spec_m, mt in idtabs:
            issues.extend(check_covers(mt, t_first, t_last, f"the joint moments in {mt.path.name}",
                                       element="column 'time'"))
            for k, d in enumerate(dof_names):
                cands = [spec_m.columns[d]] if d in spec_m.columns else [d, f"{d}_moment", f"{d}_force"]
                found = [c for c in cands if c in mt.labels]
                if len(found) > 1:  # e.g. the angle 'knee' beside 'knee_moment': which one is the moment?
                    issues.append(Issue(mt.path, mt.label_line or None,
                                        f"column '{found[0]}'",
                                        f"{len(found)} columns could be the joint moment of '{d}' "
                                        f"({', '.join(repr(c) for c in found)}); name the one to use with "
                                        f"<dof name=\"{d}\" column=\"...\"/> inside <jointMoments>"))
                    continue
                for c in cands:
                    if c in mt.labels:
                        j = mt.labels.index(c)
                        bad = _moment_value_issues(mt, j)
                        issues += bad
                        if not bad:
                            recorded[:, k] = _resample(mt.time, mt.data[:, j], time)
                        break
                else:
                    if d in spec_m.columns:
                        try:
                            _column(mt, cands, f"joint moment of '{d}'")
                        except DataFileError as e:
                            issues.extend(e.issues)
        if issues:
            raise DataFileError(issues)
        if np.all(np.isnan(recorded)):
            files = ", ".join(s.file.name for s in trial.moments)
            raise DataFileError.at(trial.moments[0].file, None, "columns",
                                   f"no joint-moment column matches any model DOF ({', '.join(dof_names)}; looked for "
                                   f"'<dof>', '<dof>_moment', '<dof>_force') in {files}; map them with "
                                   f"<dof name=... column=.../> inside <jointMoments>")
    return recorded


#: per-MTU model attributes that the forward model reads (all calibratable)
def forward(inputs: TrialInputs, params: dict[str, np.ndarray], curves: CurveSet, *, tendon: str = "stiff",
            activation_model: str = "exponential", tolerance: float = 1e-6, compatibility: str | None = None) -> dict:
    """The forward model for one or many parameter sets (pure: arrays in, arrays out).

    Parameters
    ----------
    inputs : TrialInputs
    params : dict of ndarray
        The :data:`FORWARD_PARAMETERS`, each of shape (n_mtus,) or (n_sets, n_mtus).
    curves : CurveSet
    tendon, activation_model : str
    tolerance : float
        Elastic-tendon equilibrium tolerance.
    compatibility : {None, "ceinms09"}
        ``"ceinms09"`` reproduces the CEINMS 0.9 binary's offline evaluation (stiff tendon
        only): the twitch filter updated once per kinematic frame
        (:func:`nmsctl.activation.twitch_response_ceinms09`) and the fibre velocity from an FMM
        spline, normalised by ``l0 vmax`` (:func:`nmsctl.mtu.dynamics.solve_stiff`).

    Returns
    -------
    dict
        ``u``, ``activation`` (n_sets, n, m) at the kinematic frames; ``state``, the
        :class:`~nmsctl.mtu.dynamics.MTUState` over (n, n_sets * m) columns (set-major);
        ``joint_moments`` (n_sets, n, d); ``n_sets``.
    """
    p = {k: np.atleast_2d(np.asarray(params[k], dtype=float)) for k in FORWARD_PARAMETERS}
    n_sets = max(v.shape[0] for v in p.values())
    p = {k: np.broadcast_to(v, (n_sets, v.shape[1])) for k, v in p.items()}
    if compatibility not in (None, "ceinms09"):
        raise ValueError(f"compatibility must be None or 'ceinms09', got {compatibility!r}")
    if compatibility == "ceinms09" and tendon != "stiff":
        raise ValueError("compatibility='ceinms09' is only reproduced for a stiff tendon")
    fs = 1.0 / np.median(np.diff(inputs.excitation_time))
    positions = np.interp(inputs.time, inputs.excitation_time, np.arange(inputs.excitation_time.shape[0]))
    if compatibility == "ceinms09":
        u_k = act.twitch_response_ceinms09(inputs.excitation, inputs.excitation_time, inputs.time,
                                           p["c1"], p["c2"], p["em_delay"])
    elif inputs.twitch_applied:  # motor-unit-specific twitches were summed already
        u_k = act.delayed_at(inputs.excitation, p["em_delay"] * fs, positions)
    else:
        # The filter runs at the EMG rate; u is read at the kinematic frames (the delay applied
        # there) and the instantaneous non-linearity applied at those frames only.
        u_k = act.twitch_response_at(inputs.excitation, p["c1"], p["c2"], p["em_delay"] * fs, positions)
    A = p["shape_factor"][:, None, :]
    a_k = act.piecewise_activation(u_k, A) if activation_model == "piecewise" else act.exponential_activation(u_k, A)
    a_k = np.clip(a_k, 0.0, 1.0)
    n, m = inputs.mtu_length.shape
    cols = lambda v: np.ascontiguousarray(np.moveaxis(v, 0, 1).reshape(n, n_sets * m))  # noqa: E731
    mtu = MTUParameters.from_arrays(
        optimal_fibre_length=p["optimal_fibre_length"].ravel(), pennation_at_optimal=p["pennation_angle"].ravel(),
        tendon_slack_length=p["tendon_slack_length"].ravel(), max_isometric_force=p["max_isometric_force"].ravel(),
        strength_coefficient=p["strength_coefficient"].ravel(),
        max_contraction_velocity=p["max_contraction_velocity"].ravel(), damping=p["damping"].ravel(),
        percentage_change=p["percentage_change"].ravel())
    lmt = np.tile(inputs.mtu_length, (1, n_sets))
    if tendon == "elastic":
        state = solve_elastic(inputs.time, cols(a_k), lmt, mtu, curves, tol=tolerance)
    elif compatibility == "ceinms09":
        state = solve_stiff(inputs.time, cols(a_k), lmt, mtu, curves, velocity_spline="fmm",
                            velocity_normalisation="l0")
    else:
        state = solve_stiff(inputs.time, cols(a_k), lmt, mtu, curves)
    force = np.asarray(state.force).reshape(n, n_sets, m)
    moments = np.einsum("npm,nmd->pnd", force, inputs.moment_arms)
    return {"u": u_k, "activation": a_k, "state": state, "joint_moments": moments, "n_sets": n_sets}


def simulate(inputs: TrialInputs, model: Model, *, tendon: str = "stiff", activation_model: str = "exponential",
             tolerance: float = 1e-6, compatibility: str | None = None) -> dict[str, np.ndarray]:
    """Run the forward model of ``model`` on aligned inputs and derive every output.

    Returns
    -------
    dict of ndarray
        ``excitation, neural_activation (u), activation`` (n, m) at the kinematic frames;
        the MTU state fields of :class:`nmsctl.mtu.dynamics.MTUState`; ``mtu_length``,
        ``moment_arms`` (n, m, d); ``joint_moments``, ``joint_stiffness``,
        ``coactivation_index`` (n, d).
    """
    core = forward(inputs, model_parameters(model, inputs.mtu_names), curve_set(model), tendon=tendon,
                   activation_model=activation_model, tolerance=tolerance, compatibility=compatibility)
    state = core["state"]
    a_k = core["activation"][0]
    e_k = _resample(inputs.excitation_time, np.clip(inputs.excitation, 0, 1), inputs.time)
    out = {"excitation": e_k, "neural_activation": core["u"][0], "activation": a_k,
           "mtu_length": inputs.mtu_length, "moment_arms": inputs.moment_arms}
    for f in ("fibre_length", "norm_fibre_length", "fibre_velocity", "norm_fibre_velocity", "pennation",
              "tendon_length", "tendon_strain", "force", "active_force", "passive_force", "muscle_stiffness",
              "tendon_stiffness", "mtu_stiffness", "converged"):
        out[f] = np.ascontiguousarray(getattr(state, f))
    if tendon != "elastic":
        del out["tendon_stiffness"]  # infinite for a rigid tendon: nothing to report
    out["joint_moments"] = core["joint_moments"][0]
    darms = inputs.dmoment_arms if inputs.dmoment_arms is not None else np.zeros_like(inputs.moment_arms)
    out["joint_stiffness"] = joints.joint_stiffness(out["mtu_stiffness"], inputs.moment_arms, darms, out["force"])
    if inputs.dmoment_arms is not None:
        out["dmoment_arms"] = inputs.dmoment_arms
    out["coactivation_index"] = joints.coactivation_index(a_k, inputs.moment_arms, out["force"])
    out["n_failed"] = np.array(state.n_failed)
    return out


def run_trial(setup: RunSetup, trial: Trial, model: Model, inputs: TrialInputs | None = None) -> TrialResult:
    """Load (unless ``inputs`` are given), simulate and score one trial."""
    if inputs is None:
        inputs = load_trial(setup, trial, model)
    arrays = simulate(inputs, model, tendon=setup.tendon, activation_model=setup.activation,
                      tolerance=setup.tolerance, compatibility=setup.compatibility)
    mode = getattr(setup, "mode", None)
    if mode is not None and mode.kind != "openLoop":
        arrays = run_closed_loop(inputs, model, mode, arrays, tendon=setup.tendon, activation_model=setup.activation,
                                 tolerance=setup.tolerance)
        arrays = {k: v for k, v in arrays.items() if not k.startswith("_")}
        err = float(np.sqrt(np.mean(arrays["table_error"] ** 2)))
        if setup.tendon == "elastic" or err > 0.5:
            i, k = np.unravel_index(int(np.argmax(np.abs(arrays["table_error"]))), arrays["table_error"].shape)
            inputs.warnings.append(f"{trial.name}: closed-loop solver's force tables differ from the full model's moments "
                                   f"by {err:.2f} N*m RMS (largest {arrays['table_error'][i, k]:.3g} N*m: "
                                   f"{inputs.dof_names[k]} at {inputs.time[i]:g} s; closed_loop_table_errors); the "
                                   f"{setup.tendon} tendon's "
                                   "tables are approximate" + ("; a stiff tendon makes them exact up to interpolation"
                                                               if setup.tendon == "elastic" else ""))
    n_failed = int(arrays.pop("n_failed"))
    if inputs.recorded_moments is not None:
        arrays["recorded_moments"] = inputs.recorded_moments
        scored = [k for k in range(len(inputs.dof_names)) if not np.all(np.isnan(inputs.recorded_moments[:, k]))]
        m = metrics.moment_metrics(inputs.time, arrays["joint_moments"][:, scored],
                                   inputs.recorded_moments[:, scored], [inputs.dof_names[k] for k in scored])
        if "open_loop_moments" in arrays:  # closed loop: keep the open-loop figures beside
            ol = metrics.moment_metrics(inputs.time, arrays["open_loop_moments"][:, scored],
                                        inputs.recorded_moments[:, scored], [inputs.dof_names[k] for k in scored])
            for dof, v in ol.items():
                m[dof].update({f"open_loop_{k}": x for k, x in v.items() if k in ("r2", "rmse")})
    else:
        m = {}
    if inputs.joint_angles is not None:
        arrays["joint_angles"] = inputs.joint_angles
    warnings = list(inputs.warnings)
    curves = curve_set(model)
    nonphysical = count_nonphysical(arrays, inputs.mtu_names, curves)
    extremes = nonphysical_extremes(arrays, inputs.mtu_names, curves, inputs.time)
    if n_failed:
        ranked = sorted(nonphysical["failed_equilibrium"].items(), key=lambda kv: (-kv[1], kv[0]))
        worst = ", ".join(f"{k} {v}/{inputs.time.shape[0]}" for k, v in ranked[:3])
        first = extremes.get("failed_equilibrium")
        at = f"; first at {first[2]:g} s in {first[1]}" if first else ""
        warnings.append(f"{trial.name}: tendon equilibrium had no root on {n_failed} MTU-frames "
                        f"({100 * n_failed / arrays['force'].size:.2f} %; worst: {worst}{at}); the stiff-tendon "
                        "solution was used there")
    warnings += nonphysical_warnings(trial.name, nonphysical, inputs.time.shape[0], curves, extremes=extremes)
    return TrialResult(name=trial.name, time=inputs.time, mtu_names=inputs.mtu_names, dof_names=inputs.dof_names,
                       arrays=arrays, metrics=m, n_failed_equilibria=n_failed, warnings=warnings,
                       nonphysical=nonphysical, emg=inputs.emg)


def _dofs_without_moments(setup: RunSetup, trial: Trial, inputs: TrialInputs) -> list[Issue]:
    """A run's trial with joint moments must have them for every DOF it simulates (a missing
    column was an internal error when the results were written). A calibration's trial may lack
    a DOF (the step fits it on the other trials), so only ``run`` asks this.
    """
    if inputs.recorded_moments is None:
        return []
    files = ", ".join(m.file.name for m in trial.moments)
    return [Issue(setup.path, trial.moments[0].line, "jointMoments",
                  f"trial '{trial.name}': no joint-moment column for DOF '{d}' in {files} (looked for '{d}', "
                  f"'{d}_moment', '{d}_force'); add the column, name it with <dof name=\"{d}\" column=\"...\"/> inside "
                  "<jointMoments>, or leave the DOF out with <dofs>")
            for k, d in enumerate(inputs.dof_names) if np.all(np.isnan(inputs.recorded_moments[:, k]))]


def load_trials(setup: RunSetup, trials, model: Model, *, every_dof_moment: bool = False) -> list[TrialInputs]:
    """:func:`load_trial` for each of ``trials``, the problems of all of them raised together.

    ``every_dof_moment``: a trial with joint moments must have them for every DOF (``run``; a
    calibration trial may lack some).

    Raises
    ------
    DataFileError
        Listing every problem of every trial.
    """
    inputs, problems = [], []
    for trial in trials:
        try:
            inputs.append(load_trial(setup, trial, model))
        except InputError as exc:
            problems += exc.issues
            continue
        if every_dof_moment:
            problems += _dofs_without_moments(setup, trial, inputs[-1])
    if problems:
        # a problem of what the trials share (an MVC recording of <emgNormalisation>, a channel
        # map) is found by each trial: reported once
        unique = list({str(p): p for p in problems}.values())
        raise DataFileError(unique)
    return inputs


def load_setup(setup: RunSetup) -> tuple[Model, list[TrialInputs]]:
    """Read and check every trial of ``setup`` before anything is computed.

    This is all of ``run --check``: the problems of every trial are collected and raised together.

    Raises
    ------
    DataFileError
        Listing every problem of every trial.
    """
    model = setup.model.subset(setup.dofs) if setup.dofs else setup.model
    return model, load_trials(setup, setup.trials, model, every_dof_moment=True)


def run_setup(setup: RunSetup, progress=None) -> list[TrialResult]:
    """Run every trial of ``setup`` (restricted to its DOFs) and return the results.

    Every trial is read and checked first, so a bad file in the last trial is reported before
    minutes are spent on the first ones.
    """
    model, inputs = load_setup(setup)
    results = []
    for i, (trial, trial_inputs) in enumerate(zip(setup.trials, inputs)):
        if progress:
            progress(i, len(setup.trials), trial.name)
        results.append(run_trial(setup, trial, model, trial_inputs))
    return results
