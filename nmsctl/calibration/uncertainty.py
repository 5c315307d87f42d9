"""Prediction uncertainty of a calibrated model by bootstrap.

Each replicate repeats the whole calibration (every step, from the uncalibrated model) on a
resample drawn with replacement, with its own multi-start seed, of either

- the calibration **trials** (``over="trials"``): a trial drawn k times counts k times; with one
  calibration trial the resample is that trial, so the spread is over multi-start solutions
  only; or
- the calibration trials' **gait cycles** (``over="cycles"``): in each trial, its c complete
  cycles are drawn c times with replacement (a stratified bootstrap: every trial keeps its
  number of cycles); a cycle drawn k times weights its frames k in the objective
  (:class:`~nmsctl.calibration.objective.CalibrationProblem` ``frame_weights``), while the trial
  is still simulated once, whole. Cycles are found exactly as ``nmsctl report`` finds them
  (:func:`nmsctl.cycles.find_cycles`: the trial's ``<cycleStarts>``, else detected from
  the knee angle). Frames outside every complete cycle (before the first, after the last, or in
  a gap the detector left) keep weight 1 in every replicate: they are fitted as in the main
  calibration but not resampled, so each replicate's objective has the main one's structure and
  the spread comes from the cycles alone. A trial with fewer than 2 complete cycles cannot be
  resampled that way and is refused (file:line).

Default: ``trials`` with more than one calibration trial (trials are the units that differ most
— task, day, electrode placement — and resampling them asks "which trials did the calibration
get"); with one trial ``cycles`` when it has at least 2 complete cycles (a trial bootstrap of one
trial is multi-start only), else multi-start.

The replicates' parameter sets give, on any trial, a band (pointwise quantiles over the
replicates) of the predicted joint moments, MTU forces and joint stiffness.

What the band means: the spread of predictions caused by which trials or cycles (and which local
optimum) the calibration happened to get. It is not a prediction interval for the recorded
moment: the model's own error (EMG, moment arms, model form) is not in it, so its coverage of the
recorded moment on held-out frames is expected to be below its nominal level; that coverage is
reported.

The **prediction band** of the joint moments adds that error. Each replicate predicts the data it
did not see — the trials it did not draw, or the frames of the cycles it drew zero times — and
the data it fitted. The residuals (recorded − predicted moment) are each divided by
:func:`residual_scale`, ``|p(t)| + floor`` frame by frame (the error grows with the moment: a
running trial's is several times a walk's; ``floor``, :func:`scale_floor`, is the RMS of the
DOF's recorded moment over the calibration trials, stored with the residuals), pooled over the
replicates per DOF, out of bag and in sample, and blended with Efron's .632 weights
(:data:`OOB_WEIGHT`: a replicate saw about 63 % of the distinct units, so its out-of-bag error
overstates the error of the calibration on all of them, its in-sample error understates it).
With one trial and no cycles to resample nothing is left out, and only the in-sample residuals
are used, which is said. A trial or cycle a replicate drew k times contributes its in-sample
residuals once, as every unit left out contributes its out-of-bag residuals once: the .632 blend
estimates the error on the original sample, in which each unit appears once (the apparent error
of Efron's estimator is over the original points, not over the resample's copies); k times would
weight a replicate's in-sample pool toward the units it fitted hardest. The band at a frame is the quantile range, at the same level, of
``p_b(t) + (|p_b(t)| + floor) e`` over the replicates' predictions ``p_b`` and the pooled relative
residuals ``e`` (stored as :data:`RESIDUAL_LEVELS` quantiles): it depends on that frame only, not
on which other frames are run. It assumes the relative error's distribution is the same at every
frame and in every trial (no autocorrelation, no phase dependence); its held-out coverage is
reported next to the parameter band's.

The replicates are stored beside the calibrated model as ``<model file>.bootstrap.json``
(:func:`sidecar_path`) with what was resampled (``over``; for cycles the cycle boundaries of
every trial and each replicate's multiplicities); ``nmsctl run --model <calibrated model>``
finds it there and adds ``<quantity>_lower`` / ``<quantity>_upper`` arrays to the results, and
``joint_moments_prediction_lower`` / ``_upper``.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from nmsctl.cycles import find_cycles, frame_cycles
from nmsctl.errors import Issue
from nmsctl.io.bootstrap import read_sidecar, sidecar_path, write_sidecar  # noqa: F401 (re-exported)
from nmsctl.model import Model

#: quantities that get a band: result array key -> True when per MTU (else per DOF)
BANDED = {"joint_moments": False, "force": True, "joint_stiffness": False}
#: levels at which the pooled residuals are stored: midpoints of 200 equal bins, so the stored
#: values are an equal-weight sample of the residual distribution
RESIDUAL_LEVELS = (np.arange(200) + 0.5) / 200


#: Efron's .632 weight: a bootstrap fit's out-of-bag error overstates the error of the fit on all
#: the data (each replicate saw about 63.2 % of the distinct units), its in-sample error understates
#: it; the out-of-bag pool gets this share of the weight, the in-sample pool the rest
OOB_WEIGHT = 0.632


def residual_quantiles(residuals, weights=None) -> list[float]:
    """A residual pool summarised at :data:`RESIDUAL_LEVELS` (NaNs ignored; empty: []).

    ``weights`` (same shape, >= 0): weighted quantiles — the value below which that share of the
    total weight lies, with each sample's weight centred on its position (the midpoint rule, so
    equal weights give numpy's default quantiles up to interpolation at the ends).
    """
    r = np.asarray(residuals, dtype=float).ravel()
    w = np.ones_like(r) if weights is None else np.asarray(weights, dtype=float).ravel()
    ok = np.isfinite(r) & np.isfinite(w) & (w > 0)
    r, w = r[ok], w[ok]
    if r.size == 0:
        return []
    if weights is None:
        return [float(v) for v in np.quantile(r, RESIDUAL_LEVELS)]
    order = np.argsort(r, kind="stable")
    r, w = r[order], w[order]
    centre = (np.cumsum(w) - 0.5 * w) / w.sum()
    return [float(v) for v in np.interp(RESIDUAL_LEVELS, centre, r)]


def residual_scale(predicted, floor: float) -> np.ndarray:
    """The pointwise scale a residual is expressed in: ``|predicted| + floor``.

    The error grows with the size of the moment (a running trial's error is several times a
    walk's), and the prediction is known without the recording, so the same scale serves at
    prediction time; ``floor`` (a per-DOF constant of the calibration, :func:`scale_floor`) keeps
    frames near zero moment from dividing by zero. Pointwise, so a frame's band does not depend
    on which other frames are run.
    """
    return np.abs(np.asarray(predicted, dtype=float)) + floor


def scale_floor(recorded) -> float:
    """The per-DOF floor of :func:`residual_scale`: the RMS of the recorded moment over the
    calibration trials' frames (NaN without any).
    """
    r = np.asarray(recorded, dtype=float).ravel()
    r = r[np.isfinite(r)]
    return float(np.sqrt(np.mean(r ** 2))) if r.size else float("nan")


#: residuals kept per replicate, pool and DOF (:func:`thin_residuals`): bounds the memory of the
#: pools for long trials at the excitation rate (120,000 frames a minute at 2 kHz)
RESIDUALS_PER_REPLICATE = 20_000


def thin_residuals(r, keep: int = RESIDUALS_PER_REPLICATE) -> np.ndarray:
    """At most ``keep`` of the residuals ``r``, evenly spaced (deterministic): consecutive frames'
    residuals are strongly correlated, so an even thinning loses little of their distribution.
    """
    r = np.asarray(r, dtype=float)
    if r.size <= keep:
        return r
    return r[np.linspace(0, r.size - 1, keep).round().astype(np.int64)]


#: values in one block of :func:`prediction_band` (2**21: 16 MB, whatever the number of
#: replicates and residuals)
BAND_BLOCK_VALUES = 2 ** 21


def relative_residuals(recorded, predicted, floor: float, keep=None) -> np.ndarray:
    """Recorded − predicted moment on the frames ``keep``, divided by :func:`residual_scale`;
    frames without a recorded value dropped, and all frames when ``floor`` is not a positive
    finite number (a DOF without a scale to express its error in).
    """
    if not (np.isfinite(floor) and floor > 0):
        return np.empty(0)
    rec = np.asarray(recorded, dtype=float)
    pred = np.asarray(predicted, dtype=float)
    sel = slice(None) if keep is None else np.asarray(keep, dtype=bool)
    with np.errstate(invalid="ignore"):
        r = (rec[sel] - pred[sel]) / residual_scale(pred[sel], floor)
    return r[np.isfinite(r)]


def prediction_band(predictions, residual_q, level: float, floor: float, chunk: int | None = None):
    """Pointwise quantile range of ``p_b(t) + s_b(t) e`` over replicates ``b`` and residuals ``e``.

    ``s_b(t)`` is :func:`residual_scale` of replicate ``b``'s prediction at frame ``t``
    (``|p_b(t)| + floor``), the scale the residuals were pooled in.

    Parameters
    ----------
    predictions : array_like, shape (n_replicates, n_frames)
        One DOF's predicted moment of every replicate on the whole trial.
    residual_q : array_like, shape (k,)
        Equal-weight sample of the relative residual distribution (:func:`residual_quantiles`).
    level : float
        Nominal level (0.95: the 2.5 % and 97.5 % quantiles).
    floor : float
        The DOF's :func:`scale_floor` stored with the residuals.
    chunk : int, optional
        Frames per block (the memory is about 3 * n_replicates * k * chunk values); default: as
        many as keep a block within :data:`BAND_BLOCK_VALUES` values (at least one frame).

    Returns
    -------
    lower, upper : ndarray, shape (n_frames,)
        NaN everywhere when ``residual_q`` is empty.
    """
    p = np.atleast_2d(np.asarray(predictions, dtype=float))
    e = np.asarray(residual_q, dtype=float)
    n = p.shape[1]
    lower, upper = np.full(n, np.nan), np.full(n, np.nan)
    if e.size == 0:
        return lower, upper
    q = [(1 - level) / 2, 1 - (1 - level) / 2]
    scale = residual_scale(p, floor)
    if chunk is None:
        chunk = max(1, BAND_BLOCK_VALUES // (p.shape[0] * e.size))
    for a in range(0, n, chunk):
        sums = (p[:, None, a:a + chunk] + scale[:, None, a:a + chunk] * e[None, :, None]).reshape(-1, min(chunk, n - a))
        lower[a:a + chunk], upper[a:a + chunk] = np.quantile(sums, q, axis=0)
    return lower, upper


def _residual_pool(setup, model, trials, dofs, cache, floors, frame_masks=None) -> dict[str, np.ndarray]:
    """Recorded − predicted moments of ``model`` per DOF on ``trials`` (optionally on the frames
    of ``frame_masks``, one boolean array per trial), divided by :func:`residual_scale` with the
    DOF's floor; frames without a recorded value dropped.
    """
    from nmsctl.calibration.calibrate import trial_inputs
    from nmsctl.pipeline import simulate

    pool: dict[str, list] = {d: [] for d in dofs}
    sub = model.subset(dofs)
    for k, trial in enumerate(trials):
        inputs = trial_inputs(setup, trial, model, dofs, cache)
        if inputs.recorded_moments is None:
            continue
        out = simulate(inputs, sub, tendon=setup.tendon, activation_model=setup.activation,
                       tolerance=setup.tolerance)
        keep = np.ones(inputs.time.size, dtype=bool) if frame_masks is None else frame_masks[k]
        for d in dofs:
            if d in inputs.dof_names:
                c = inputs.dof_names.index(d)
                pool[d].append(relative_residuals(inputs.recorded_moments[:, c], out["joint_moments"][:, c], floors[d],
                                                  keep))
    return {d: np.concatenate(v) if v else np.empty(0) for d, v in pool.items()}


def _scale_floors(setup, dofs, cache) -> dict[str, float]:
    """:func:`scale_floor` of every DOF over the calibration trials' recorded moments."""
    from nmsctl.calibration.calibrate import trial_inputs

    rec: dict[str, list] = {d: [] for d in dofs}
    for trial in setup.trials:
        inputs = trial_inputs(setup, trial, setup.model, dofs, cache)
        if inputs.recorded_moments is None:
            continue
        for d in dofs:
            if d in inputs.dof_names:
                rec[d].append(inputs.recorded_moments[:, inputs.dof_names.index(d)])
    return {d: scale_floor(np.concatenate(v)) if v else float("nan") for d, v in rec.items()}


def _calibrated_attributes(setup) -> list[str]:
    return sorted({p.attribute for st in setup.steps for p in st.parameters})


def cycle_plan(setup, cache=None, *, strict=True) -> list[dict]:
    """The complete gait cycles of every calibration trial, for the cycle bootstrap.

    Parameters
    ----------
    setup : CalibrationSetup
        Cycle start times come from its trials' ``<cycleStarts>`` (``setup.uncertainty``);
        otherwise cycles are detected as the report detects them: from the knee angle (also when
        the knee is not calibrated), else from the calibrated DOFs' angles.
    cache : dict, optional
        Loaded trial inputs (see :func:`nmsctl.calibration.calibrate.trial_inputs`).
    strict : bool
        Raise when a trial has fewer than 2 complete cycles (else return the plan as is).

    Returns
    -------
    list of dict
        Per trial (``setup.trials`` order): ``trial``, ``cycles`` (c, 2) start/end times,
        ``how`` they were found, ``frame_cycle`` (n,) cycle index of each frame (-1 outside).

    Raises
    ------
    SetupError
        ``strict`` and a trial with fewer than 2 complete cycles (all such trials at once).
    """
    from nmsctl.calibration.calibrate import calibrated_dofs, trial_inputs
    from nmsctl.errors import NmsctlError, SetupError

    dofs = calibrated_dofs(setup)
    # the report finds cycles from the knee angle first: give it the knee even when only other
    # DOFs are calibrated (if the trial has no data for it, the calibrated DOFs are used)
    knees = [d for d in setup.model.dof_names if "knee" in d.lower() and d not in dofs]
    starts = (setup.uncertainty or {}).get("cycle_starts") or {}
    plan, issues = [], []
    for trial in setup.trials:
        inputs = None
        if knees and trial.name not in starts:
            try:
                inputs = trial_inputs(setup, trial, setup.model, dofs + knees, cache)
            except NmsctlError:
                pass
        if inputs is None:
            inputs = trial_inputs(setup, trial, setup.model, dofs, cache)
        cyc, how = find_cycles(inputs.time, inputs.joint_angles, inputs.dof_names, starts.get(trial.name))
        plan.append({"trial": trial.name, "cycles": cyc, "how": how, "frame_cycle": frame_cycles(inputs.time, cyc)})
        if len(cyc) < 2:
            issues.append(Issue(setup.path, trial.line, f"trial name='{trial.name}'",
                                f"the cycle bootstrap (<uncertainty over=\"cycles\">) needs at least 2 complete gait "
                                f"cycles in every calibration trial; found {len(cyc)} ({how}, "
                                f"{inputs.time[0]:g}-{inputs.time[-1]:g} s); give the cycle start times in "
                                "<cycleStarts> or use over=\"trials\""))
    if issues and strict:
        raise SetupError(issues)
    return plan


def cycle_multiplicities(rng, plan) -> list[np.ndarray]:
    """One replicate's draw: per trial, how often each of its cycles was drawn (sums to c)."""
    out = []
    for p in plan:
        c = len(p["cycles"])
        out.append(np.bincount(rng.integers(0, c, c), minlength=c))
    return out


def cycle_frame_weights(frame_cycle, multiplicity) -> np.ndarray:
    """Frame weights from cycle multiplicities: a frame of cycle j weighs ``multiplicity[j]``,
    a frame outside every cycle (index -1) weighs 1.
    """
    idx = np.asarray(frame_cycle)
    m = np.asarray(multiplicity, dtype=float)
    return np.where(idx >= 0, m[np.clip(idx, 0, None)], 1.0)


def resampling(setup, cache=None) -> tuple[str, list[dict] | None, str]:
    """What a bootstrap of ``setup`` resamples: (``"trials"`` | ``"cycles"``, cycle plan, why).

    ``over`` given in ``<uncertainty>`` is used as is (cycles: every trial must have at least 2
    complete cycles, see :func:`cycle_plan`). By default: trials when there are several, cycles
    when the one trial has at least 2 complete cycles, else trials (multi-start only).
    """
    unc = setup.uncertainty or {}
    over = unc.get("over")
    if over == "trials":
        return "trials", None, "over=\"trials\" in the setup"
    if over == "cycles":
        return "cycles", cycle_plan(setup, cache), "over=\"cycles\" in the setup"
    if len(setup.trials) > 1:
        return "trials", None, "default with several calibration trials"
    plan = cycle_plan(setup, cache, strict=False)
    if len(plan[0]["cycles"]) >= 2:
        return "cycles", plan, "default with one calibration trial that has at least 2 complete cycles"
    return "trials", None, f"default with one calibration trial and no 2 complete cycles ({plan[0]['how']})"


def trial_picks(n_trials: int, n_replicates: int, seed: int) -> list[np.ndarray]:
    """The trial indices each replicate of a trial bootstrap draws (with replacement); the same
    ``seed`` gives the same draws (:func:`bootstrap` uses them).
    """
    rng = np.random.default_rng(seed)
    return [rng.integers(0, n_trials, n_trials) for _ in range(n_replicates)]


def check_resamples(setup, cache) -> None:
    """Refuse, before any work, a trial bootstrap with a replicate that draws no trial with
    recorded moments for one of a step's DOFs: that replicate would fit nothing there and put the
    start values into the band as if calibrated. Trials must be loaded in ``cache`` (every
    problem is raised at once as a :class:`~nmsctl.errors.SetupError`).
    """
    from nmsctl.calibration.calibrate import _has_moments
    from nmsctl.errors import SetupError

    unc = setup.uncertainty or {}
    if not unc or len(setup.trials) < 2 or resampling(setup, cache)[0] != "trials":
        return
    picks = trial_picks(len(setup.trials), int(unc["bootstrap"]), int(unc.get("seed", 0)))
    issues = []
    for step in setup.steps:
        sub = setup.model.subset(step.dofs)
        loaded = [cache[(t.name, tuple(step.dofs), tuple(sub.mtu_names))] for t in setup.trials]
        for d in step.dofs:
            bad = [i for i, pick in enumerate(picks) if not any(_has_moments(loaded[j], d) for j in set(pick))]
            if bad:
                drawn = ", ".join(setup.trials[j].name for j in picks[bad[0]])
                issues.append(Issue(setup.path, unc.get("line"), "uncertainty",
                                    f"{len(bad)} of {len(picks)} bootstrap replicates (seed {unc.get('seed', 0)}; "
                                    f"the first, #{bad[0] + 1}, draws {drawn}) have no trial with recorded moments for "
                                    f"DOF '{d}' of step '{step.name}', so they could not fit it; give every trial "
                                    f"'{d}' moments, use over=\"cycles\", or change seed="))
    if issues:
        raise SetupError(issues)


def bootstrap(setup, n_replicates: int, *, seed: int = 0, level: float = 0.95, progress=None, cache=None,
              over: str | None = None) -> dict:
    """Calibrate ``n_replicates`` times on resamples of the trials or cycles; return the replicates.

    Parameters
    ----------
    setup : CalibrationSetup
    n_replicates : int
        Number of bootstrap calibrations (>= 2).
    seed : int
        Seed of the resampling; replicate ``i`` also uses optimiser seed ``seed + i + 1`` (plus
        the setup's optimiser seed).
    level : float
        Nominal level of the bands later computed from the replicates (0.95: 2.5–97.5 %).
    progress : callable, optional
        ``progress(step_name, n_evaluations, best_objective)``.
    cache : dict, optional
        Loaded trial inputs shared with other calibrations.
    over : {"trials", "cycles"}, optional
        What to resample; default ``setup.uncertainty["over"]``, then :func:`resampling`'s rule.

    Returns
    -------
    dict
        ``method``, ``over``, ``over_reason``, ``level``, ``seed``, ``attributes`` and
        ``replicates``: per replicate the trials used, its objective, evaluations and
        ``parameters`` ``{mtu: {attribute: value}}``; with cycles also ``cycles`` (per trial the
        boundaries in s, how they were found, frames inside and outside cycles) and per
        replicate ``multiplicities`` ``{trial: [count per cycle]}``.
    """
    from nmsctl.calibration.calibrate import calibrate, calibrated_dofs

    if over is not None:
        setup = replace(setup, uncertainty=dict(setup.uncertainty or {}, over=over))
    over, plan, why = resampling(setup, cache)
    rng = np.random.default_rng(seed)
    picks = trial_picks(len(setup.trials), n_replicates, seed) if over != "cycles" else None
    attrs = _calibrated_attributes(setup)
    names = [t.name for t in setup.trials]
    dofs = calibrated_dofs(setup)
    floors = _scale_floors(setup, dofs, cache)
    pools: dict[str, list] = {d: [] for d in dofs}  # out of bag
    fitted: dict[str, list] = {d: [] for d in dofs}  # in sample
    in_sample = over != "cycles" and len(names) == 1  # multi-start: nothing is left out
    reps = []
    for i in range(n_replicates):
        rec = {}
        weights = None
        if over == "cycles":
            mult = cycle_multiplicities(rng, plan)
            weights = [cycle_frame_weights(p["frame_cycle"], m) for p, m in zip(plan, mult)]
            trials, rec["trials"] = list(setup.trials), list(names)
            rec["multiplicities"] = {p["trial"]: [int(v) for v in m] for p, m in zip(plan, mult)}
            # out of bag: the frames of the cycles drawn zero times
            oob_trials = fit_trials = list(setup.trials)
            oob_masks = [(p["frame_cycle"] >= 0) & (np.asarray(m)[np.maximum(p["frame_cycle"], 0)] == 0)
                         for p, m in zip(plan, mult)]
            fit_masks = [~mask for mask in oob_masks]
        else:
            pick = picks[i]
            trials, rec["trials"] = [setup.trials[j] for j in pick], [names[j] for j in pick]
            drawn = {int(j) for j in pick}
            oob_trials = [] if in_sample else [t for j, t in enumerate(setup.trials) if j not in drawn]
            fit_trials = [setup.trials[j] for j in sorted(drawn)]
            oob_masks = fit_masks = None
        opts = dict(setup.optimizer_options, seed=int(setup.optimizer_options.get("seed", 0)) + seed + i + 1)
        sub = replace(setup, trials=trials, optimizer_options=opts, validation_trials=[], leave_one_trial_out=False)
        res = calibrate(sub, progress=(lambda s, n, b, i=i: progress(f"bootstrap {i + 1}/{n_replicates}: {s}", n, b))
                        if progress else None, cache=cache, identify=False, frame_weights=weights,
                        require_moments=False)
        reps.append(dict(rec, objective=res.objective, evaluations=sum(st.n_evaluations for st in res.steps),
                         parameters={m.name: {a: float(getattr(m, a)) for a in attrs} for m in res.model.mtus}))
        for target, tr, masks in ((pools, oob_trials, oob_masks), (fitted, fit_trials, fit_masks)):
            if tr:
                for d, r in _residual_pool(setup, res.model, tr, dofs, cache, floors, masks).items():
                    target[d].append(thin_residuals(r))
    if over == "cycles":
        method = "bootstrap over gait cycles (stratified by calibration trial)"
    else:
        method = "bootstrap over calibration trials" if len(names) > 1 else "multi-start (one calibration trial)"
    out = {"method": method, "over": over, "over_reason": why, "level": level, "seed": seed, "attributes": attrs}
    if over == "cycles":
        out["cycles"] = {p["trial"]: {"boundaries_s": [[float(a), float(b)] for a, b in p["cycles"]], "how": p["how"],
                                      "frames_in_cycles": int((p["frame_cycle"] >= 0).sum()),
                                      "frames_outside_cycles_weight_1": int((p["frame_cycle"] < 0).sum())}
                         for p in plan}
    oob = {d: np.concatenate(v) if v else np.empty(0) for d, v in pools.items()}
    ins = {d: np.concatenate(v) if v else np.empty(0) for d, v in fitted.items()}
    per_dof = {}
    for d in dofs:
        a, b = oob[d], ins[d]
        if a.size and b.size:  # Efron's .632 blend of the two pools
            r = np.concatenate([a, b])
            w = np.concatenate([np.full(a.size, OOB_WEIGHT / a.size), np.full(b.size, (1 - OOB_WEIGHT) / b.size)])
        else:
            r, w = (a, None) if a.size else (b, None)
        rms = lambda x: float(np.sqrt(np.mean(x ** 2))) if x.size else None  # noqa: E731
        per_dof[d] = {"frames_out_of_bag": int(a.size), "frames_in_sample": int(b.size),
                      "relative_rms_out_of_bag": rms(a), "relative_rms_in_sample": rms(b),
                      # the share of the out-of-bag pool in the quantiles (None: no residuals)
                      "out_of_bag_weight": (OOB_WEIGHT if a.size and b.size else 1.0 if a.size else
                                            0.0 if b.size else None),
                      "scale_floor": floors[d] if np.isfinite(floors[d]) else None,
                      "quantiles": residual_quantiles(r, w)}
    # the replicates may have left nothing out (every one drew every trial / cycle): say so
    nothing_left_out = not in_sample and not any(v["frames_out_of_bag"] for v in per_dof.values())
    out["prediction"] = {
        "source": ("in-sample residuals of the replicates (one calibration trial, multi-start: nothing was "
                   "left out, so the band is narrower than an unseen trial's error)" if in_sample else
                   "in-sample residuals of the replicates (every replicate drew every " +
                   ("cycle" if over == "cycles" else "trial") + ": nothing was left out, so the band is "
                   "narrower than an unseen trial's error)" if nothing_left_out else
                   f"{OOB_WEIGHT:g} out-of-bag + {1 - OOB_WEIGHT:.3g} in-sample residuals (Efron's .632 blend): each "
                   "replicate on the " + ("frames of the cycles it drew zero times" if over == "cycles" else
                                          "trials it did not draw") + " and on those it fitted"),
        "scale": "residuals divided by |predicted moment| + scale_floor (the RMS of the DOF's recorded moment "
                 "over the calibration trials), frame by frame",
        "dofs": per_dof,
    }
    out["replicates"] = reps
    return out


def replicate_models(model: Model, ensemble: dict) -> list[Model]:
    """``model`` with each replicate's calibrated values (MTUs absent from a replicate keep theirs)."""
    out = []
    for rep in ensemble["replicates"]:
        mtus = [replace(m, **rep["parameters"][m.name]) if m.name in rep["parameters"] else m for m in model.mtus]
        out.append(replace(model, mtus=mtus))
    return out


def bands(inputs, model: Model, ensemble: dict, *, tendon="stiff", activation_model="exponential",
          tolerance=1e-6) -> dict[str, np.ndarray]:
    """Pointwise lower/upper quantiles over the replicates on one trial.

    Returns
    -------
    dict of ndarray
        ``<q>_lower``, ``<q>_upper`` for every ``q`` of :data:`BANDED`, shaped like ``q``; with
        pooled residuals in ``ensemble`` also ``joint_moments_prediction_lower/_upper`` (NaN for a
        DOF without residuals, e.g. one the calibration did not calibrate; absent when no DOF has
        them).
    """
    from nmsctl.pipeline import simulate

    level = float(ensemble.get("level", 0.95))
    q = [(1 - level) / 2, 1 - (1 - level) / 2]
    stacks: dict[str, list] = {k: [] for k in BANDED}
    for m in replicate_models(model, ensemble):
        out = simulate(inputs, m, tendon=tendon, activation_model=activation_model, tolerance=tolerance)
        for k in BANDED:
            stacks[k].append(out[k])
    res = {}
    for k, v in stacks.items():
        lo, hi = np.quantile(np.stack(v), q, axis=0)
        res[f"{k}_lower"], res[f"{k}_upper"] = lo, hi
    per_dof = (ensemble.get("prediction") or {}).get("dofs")
    if per_dof is not None:
        moments = np.stack(stacks["joint_moments"])  # (replicates, frames, DOFs)
        lo = np.full(moments.shape[1:], np.nan)
        hi = np.full(moments.shape[1:], np.nan)
        for c, d in enumerate(inputs.dof_names):
            if d in per_dof:
                lo[:, c], hi[:, c] = prediction_band(moments[:, :, c], per_dof[d]["quantiles"], level,
                                                     per_dof[d].get("scale_floor") or float("nan"))
        # no DOF with pooled residuals (none calibrated in this run, or no residuals): no band at
        # all; else DOFs without one are NaN columns
        if np.isfinite(lo).any():
            res["joint_moments_prediction_lower"], res["joint_moments_prediction_upper"] = lo, hi
    return res


def coverage(lower, upper, recorded) -> list[float]:
    """Per DOF, the fraction of frames (with a recorded value) where lower <= recorded <= upper
    (NaN for a DOF without any recorded value).
    """
    rec = np.asarray(recorded, float)
    ok = ~np.isnan(rec)
    inside = (rec >= lower) & (rec <= upper) & ok
    return [float(inside[:, k].sum() / ok[:, k].sum()) if ok[:, k].any() else float("nan")
            for k in range(rec.shape[1])]


def add_bands(setup, results, model: Model | None = None) -> dict | None:
    """Add bootstrap bands to run results when the run's model file has replicates beside it.

    Parameters
    ----------
    setup : RunSetup
        The run (its model's file is looked up with :func:`sidecar_path`).
    results : list of TrialResult
        From :func:`nmsctl.pipeline.run_setup`; ``arrays`` gain ``<q>_lower`` / ``<q>_upper``.
    model : Model, optional
        The model the results were computed with (default: the setup's, restricted to its DOFs).

    Returns
    -------
    dict or None
        The replicates used (None when the model has none).
    """
    from nmsctl.pipeline import load_trial

    if setup.model.path is None:
        return None
    model = model or (setup.model.subset(setup.dofs) if setup.dofs else setup.model)
    ensemble = read_sidecar(setup.model.path, setup.activation, mtus=model.mtu_names,
                           model_mtus=setup.model.mtu_names)
    if ensemble is None:
        return None
    by_name = {t.name: t for t in setup.trials}
    for res in results:
        inputs = load_trial(setup, by_name[res.name], model)
        res.arrays.update(bands(inputs, model, ensemble, tendon=setup.tendon, activation_model=setup.activation,
                                tolerance=setup.tolerance))
        if inputs.recorded_moments is not None:
            cov = coverage(res.arrays["joint_moments_lower"], res.arrays["joint_moments_upper"], inputs.recorded_moments)
            for d, c in zip(res.dof_names, cov):
                if d in res.metrics and np.isfinite(c):
                    res.metrics[d]["band_coverage"] = c
            if "joint_moments_prediction_lower" in res.arrays:
                cov = coverage(res.arrays["joint_moments_prediction_lower"], res.arrays["joint_moments_prediction_upper"],
                               inputs.recorded_moments)
                for c_, (d, c) in enumerate(zip(res.dof_names, cov)):
                    if (d in res.metrics and np.isfinite(c)
                            and np.isfinite(res.arrays["joint_moments_prediction_lower"][:, c_]).any()):
                        res.metrics[d]["prediction_band_coverage"] = c
    return ensemble
