"""Prediction uncertainty of a calibrated model by bootstrap.

Each replicate repeats the whole calibration (every step, from the uncalibrated model) on a
resample of the calibration trials drawn with replacement, with its own multi-start seed. With
one calibration trial the resample is that trial, so the spread is over multi-start solutions
only. The replicates' parameter sets give, on any trial, a band (pointwise quantiles over the
replicates) of the predicted joint moments, MTU forces and joint stiffness.

What the band means: the spread of predictions caused by which trials (and which local optimum)
the calibration happened to get. It is not a prediction interval for the recorded moment: the
model's own error (EMG, moment arms, model form) is not in it, so its coverage of the recorded
moment on held-out frames is expected to be below its nominal level; that coverage is reported.

The replicates are stored beside the calibrated model as ``<model file>.bootstrap.json``
(:func:`sidecar_path`); ``nmsctl run --model <calibrated model>`` finds it there and adds
``<quantity>_lower`` / ``<quantity>_upper`` arrays to the results.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from nmsctl.errors import DataFileError, Issue
from nmsctl.model import Model

#: quantities that get a band: result array key -> True when per MTU (else per DOF)
BANDED = {"joint_moments": False, "force": True, "joint_stiffness": False}


def sidecar_path(model_path) -> Path:
    """Where the bootstrap replicates of a calibrated model file are stored."""
    p = Path(model_path)
    return p.with_name(p.name + ".bootstrap.json")


def _calibrated_attributes(setup) -> list[str]:
    return sorted({p.attribute for st in setup.steps for p in st.parameters})


def bootstrap(setup, n_replicates: int, *, seed: int = 0, level: float = 0.95, progress=None, cache=None) -> dict:
    """Calibrate ``n_replicates`` times on trial resamples; return the replicates.

    Parameters
    ----------
    setup : CalibrationSetup
    n_replicates : int
        Number of bootstrap calibrations (>= 2).
    seed : int
        Seed of the resampling; replicate ``i`` also uses optimiser seed ``seed + i``.
    level : float
        Nominal level of the bands later computed from the replicates (0.95: 2.5–97.5 %).
    progress : callable, optional
        ``progress(step_name, n_evaluations, best_objective)``.
    cache : dict, optional
        Loaded trial inputs shared with other calibrations.

    Returns
    -------
    dict
        ``method``, ``level``, ``seed``, ``attributes`` and ``replicates``: per replicate the
        trials used, its objective and ``parameters`` ``{mtu: {attribute: value}}``.
    """
    from nmsctl.calibration.calibrate import calibrate

    rng = np.random.default_rng(seed)
    attrs = _calibrated_attributes(setup)
    names = [t.name for t in setup.trials]
    reps = []
    for i in range(n_replicates):
        pick = rng.integers(0, len(setup.trials), len(setup.trials))
        trials = [setup.trials[j] for j in pick]
        opts = dict(setup.optimizer_options, seed=int(setup.optimizer_options.get("seed", 0)) + seed + i + 1)
        sub = replace(setup, trials=trials, optimizer_options=opts, validation_trials=[], leave_one_trial_out=False)
        res = calibrate(sub, progress=(lambda s, n, b, i=i: progress(f"bootstrap {i + 1}/{n_replicates}: {s}", n, b))
                        if progress else None, cache=cache, identify=False)
        reps.append({"trials": [names[j] for j in pick], "objective": res.objective,
                     "evaluations": sum(st.n_evaluations for st in res.steps),
                     "parameters": {m.name: {a: float(getattr(m, a)) for a in attrs} for m in res.model.mtus}})
    return {"method": "bootstrap over calibration trials" if len(names) > 1 else "multi-start (one calibration trial)",
            "level": level, "seed": seed, "attributes": attrs, "replicates": reps}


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
        ``<q>_lower``, ``<q>_upper`` for every ``q`` of :data:`BANDED`, shaped like ``q``.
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
    return res


def coverage(lower, upper, recorded) -> list[float]:
    """Per DOF, the fraction of frames (with a recorded value) where lower <= recorded <= upper."""
    rec = np.asarray(recorded, float)
    ok = ~np.isnan(rec)
    inside = (rec >= lower) & (rec <= upper) & ok
    return [float(inside[:, k].sum() / max(ok[:, k].sum(), 1)) for k in range(rec.shape[1])]


def write_sidecar(ensemble: dict, model_path) -> Path:
    """Write the replicates beside the calibrated model (with the model file's hash)."""
    from nmsctl.io.atomic import atomic_write

    path = sidecar_path(model_path)
    data = dict(ensemble, model_file=Path(model_path).name,
                model_sha256=hashlib.sha256(Path(model_path).read_bytes()).hexdigest())
    with atomic_write(path) as fh:
        json.dump(data, fh, indent=1)
        fh.write("\n")
    return path


def read_sidecar(model_path) -> dict | None:
    """The bootstrap replicates stored beside ``model_path``, or None when there are none.

    Raises
    ------
    DataFileError
        When the file exists but is not readable or belongs to another version of the model.
    """
    path = sidecar_path(model_path)
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        reps = data["replicates"]
        if not reps or not all(isinstance(r["parameters"], dict) for r in reps):
            raise ValueError("no replicates")
    except (ValueError, KeyError, TypeError) as e:
        raise DataFileError([Issue(path, None, "bootstrap", f"not a readable bootstrap file ({e}); delete it or "
                                   "re-run nmsctl calibrate with <uncertainty bootstrap=...>")]) from None
    sha = hashlib.sha256(Path(model_path).read_bytes()).hexdigest()
    if data.get("model_sha256") != sha:
        raise DataFileError([Issue(path, None, "model_sha256", f"was written for another version of "
                                   f"{Path(model_path).name} (the model file changed since calibration); delete it or "
                                   "re-run nmsctl calibrate")])
    return data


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
    ensemble = read_sidecar(setup.model.path)
    if ensemble is None:
        return None
    model = model or (setup.model.subset(setup.dofs) if setup.dofs else setup.model)
    by_name = {t.name: t for t in setup.trials}
    for res in results:
        inputs = load_trial(setup, by_name[res.name], model)
        res.arrays.update(bands(inputs, model, ensemble, tendon=setup.tendon, activation_model=setup.activation,
                                tolerance=setup.tolerance))
        if inputs.recorded_moments is not None:
            cov = coverage(res.arrays["joint_moments_lower"], res.arrays["joint_moments_upper"], inputs.recorded_moments)
            for d, c in zip(res.dof_names, cov):
                if d in res.metrics:
                    res.metrics[d]["band_coverage"] = c
    return ensemble
