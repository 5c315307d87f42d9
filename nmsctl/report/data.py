"""Reading what a report shows: ``results.h5`` + ``metrics.json`` of a run, optionally
``calibration.json`` of a calibration and ``decomposition.h5`` of a decomposition.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from nmsctl.check import check_json_shape
from nmsctl.errors import DataFileError
from nmsctl.io.analysis_io import read_unit_set
from nmsctl.setup.cycles_xml import cycle_starts_from_setup  # noqa: F401 (re-exported for the report)

__all__ = ["RunData", "read_run", "read_calibration", "calibration_mismatch", "read_decomposition",
           "cycle_starts_from_setup"]


@dataclass
class RunData:
    """One results directory: per trial every array of results.h5, plus metrics.json."""

    name: str
    path: Path
    trials: dict
    metrics: dict
    provenance: dict
    files: list = field(default_factory=list)
    events: dict | None = None  # trial -> cycle start times (from the setup's <cycleStarts>)
    warnings: list = field(default_factory=list)  # found while reading (the report prints them)


def _json(path: Path) -> dict:
    """A JSON file another nmsctl command wrote; anything else is a DataFileError naming it."""
    try:
        with open(path, encoding="utf-8") as fh:
            out = json.load(fh)
        # a "\ud800" escape is valid JSON but no character: the page could not be written
        json.dumps(out, ensure_ascii=False).encode("utf-8")
    except json.JSONDecodeError as e:
        raise DataFileError.at(path, e.lineno, None, f"not valid JSON ({e.msg}); re-run the command that wrote it") from None
    except UnicodeDecodeError as e:
        raise DataFileError.at(path, None, None, f"not UTF-8 text (byte {e.start}); re-run the command that wrote "
                               "it") from None
    except UnicodeEncodeError as e:
        raise DataFileError.at(path, None, None, f"holds an escape {e.object[e.start]!r} that is not a character (a "
                               "lone surrogate); re-run the command that wrote it, or restore its original "
                               "content") from None
    except ValueError as e:  # an integer of more digits than Python converts (4300)
        raise DataFileError.at(path, None, None, f"not readable JSON ({e}); re-run the command that wrote "
                               "it") from None
    except RecursionError:
        raise DataFileError.at(path, None, None, "nested too deeply to be read (not a file nmsctl writes); re-run "
                               "the command that wrote it") from None
    return out


def read_run(results_dir, name: str | None = None, setup=None) -> RunData:
    """Read a run's ``results.h5`` and ``metrics.json``, and check that they belong together.

    Parameters
    ----------
    results_dir : path-like
    name : str, optional
        The run's name on the pages (default: the directory's name).
    setup : path-like, optional
        The run setup the results are reported as: its SHA-256 must be the one in the provenance
        (results of another setup are refused; the same setup file edited since is a warning).

    Checks, each a :class:`DataFileError` naming the file: both files of one run (the same
    ``run_id`` in results.h5's attributes and metrics.json's provenance); both as their commit
    wrote them (size and SHA-256 in the manifest of ``.nmsctl-results``, when there is one); the
    directory not replaced by another command while they are read (its commit id the same
    before and after); joint moments that are numbers (a DOF without a finite moment in any
    frame is refused, some frames NaN or infinite a warning with the count).

    Raises
    ------
    DataFileError
        When a file is missing (the message says which command makes it), damaged, or belongs
        to another run or setup.
    """
    from nmsctl.io.commit import read_marker

    d = Path(results_dir).resolve()
    h5p, mp = d / "results.h5", d / "metrics.json"
    missing = [p for p in (h5p,) if not p.is_file()]
    if missing:
        from nmsctl.io.commit import interrupted_commit

        aside = interrupted_commit(d)
        if aside is not None:
            raise DataFileError.at(d, None, None, f"missing: a command writing it was interrupted (killed) between "
                                   f"the two renames of its commit, and the previous results are in {aside}; the "
                                   "next nmsctl command writing this results directory restores them (run the "
                                   "setup again)")
        raise DataFileError.at(missing[0], None, None,
                               f"not found (looked for {missing[0]}); run `nmsctl run` on the setup first "
                               "(or pass its results directory with --results)")
    marker = read_marker(d)
    trials, shape_issues = {}, []
    try:
        with h5py.File(h5p, "r") as h5:
            h5_run_id = h5.attrs.get("run_id")
            for tname, g in h5.items():
                t = {"time": g["time"][()], "dofs": [str(x) for x in g.attrs["dof_names"]],
                     "mtus": [str(x) for x in g.attrs["mtu_names"]],
                     "warnings": [str(x) for x in g.attrs.get("warnings", [])],
                     "n_failed_equilibria": int(g.attrs.get("n_failed_equilibria", 0))}
                for key, ds in g.items():
                    if key != "time":
                        t[key] = ds[()]
                if "joint_moments" not in t:
                    raise DataFileError.at(h5p, None, f"'/{tname}/joint_moments'", "missing: this results file "
                                           "is incomplete or not written by `nmsctl run`; run it again")
                shape_issues += _trial_shape_issues(h5p, tname, t)
                trials[tname] = t
    except (OSError, KeyError, TypeError, ValueError, AttributeError) as exc:  # truncated, corrupt or not ours
        raise DataFileError.at(h5p, None, None, f"cannot be read as nmsctl results ({type(exc).__name__}: "
                               f"{str(exc).splitlines()[0][:120] if str(exc) else 'unreadable'}); run `nmsctl run` "
                               "again to rewrite it") from None
    if shape_issues:
        raise DataFileError(shape_issues)
    if not mp.is_file():
        raise DataFileError.at(mp, None, None, f"not found (looked for {mp}); run `nmsctl run` on the setup first "
                               "(or pass its results directory with --results)")
    metrics = _json(mp)
    issues = check_json_shape(metrics, METRICS_JSON, path=mp)
    if issues:
        raise DataFileError(issues)
    after = read_marker(d)
    if (marker or {}).get("commit_id") != (after or {}).get("commit_id"):
        raise DataFileError.at(d, None, None, "was replaced by another command while the report read it (its "
                               "commit id changed), so the files read may belong to two runs; run the report again")
    provenance = dict(metrics.get("provenance", {}))
    _check_same_run(d, h5p, mp, h5_run_id, provenance.get("run_id"), marker)
    warnings = _check_setup(mp, provenance, setup)
    issues, more = _moment_issues(h5p, trials)
    if issues:
        raise DataFileError(issues)
    return RunData(name=name or d.name, path=d, trials=trials, metrics=metrics,
                   provenance=provenance, files=[h5p, mp], warnings=warnings + more)


def _run_id(value) -> str | None:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return str(value) if value is not None else None


def _check_same_run(d: Path, h5p: Path, mp: Path, h5_run_id, json_run_id, marker) -> None:
    """results.h5 and metrics.json of one commit: the same run id, and (with a manifest) the
    size and SHA-256 their commit wrote. Raises DataFileError naming the odd file.
    """
    from nmsctl.io.commit import manifest_problems

    problems = manifest_problems(d, marker, only=["results.h5", "metrics.json"]) if marker else None
    if problems:
        odd = mp if problems[0].startswith("metrics.json") else h5p
        raise DataFileError.at(odd, None, None, f"is not the file its run committed ({problems[0]}): a file of "
                               "another run copied in, or changed since; run the setup again")
    a, b = _run_id(h5_run_id), _run_id(json_run_id)
    if (a or b) and a != b:
        raise DataFileError.at(mp, None, None, f"belongs to another run (run id {b or 'none'}) than {h5p} beside it "
                               f"(run id {a or 'none'}): the folder mixes files of two runs; run the setup again to "
                               "make both")


def _check_setup(mp: Path, provenance: dict, setup) -> list[str]:
    """The results must have been made from ``setup``; returns warnings, raises DataFileError.

    The same bytes (``setup_sha256``) are that setup. Otherwise the same setup for what the
    results depend on is too: the same ``setup_results_sha256``
    (:func:`~nmsctl.setup.run_xml.setup_results_identity`: the setup without what `run` ignores,
    ``<cycleStarts>`` added for the report, ``<resultsDirectory>``, a description, comments,
    layout; the files it names by their SHA-256, so a copy elsewhere whose relative paths name
    other files is another setup). Else the same setup file edited since is a warning (the page
    shows its earlier version's results), and any other setup is refused.
    """
    if setup is None or not provenance.get("setup_sha256"):
        return []
    from nmsctl.provenance import file_sha256

    sp = Path(setup).resolve()
    if file_sha256(sp) == provenance["setup_sha256"]:
        return []
    if provenance.get("setup_results_sha256"):
        from nmsctl.setup.run_xml import setup_results_identity

        if setup_results_identity(sp) == provenance["setup_results_sha256"]:
            return []
    made_from = provenance.get("setup")
    if made_from and Path(made_from) == sp:
        return [f"the setup {sp} changed since these results were made ({mp} records another SHA-256); the page "
                "shows the results of its earlier version: run it again to report the current one"]
    raise DataFileError.at(mp, None, None, f"these results were made from another setup ({made_from or 'unknown'}), "
                           f"not from {sp} (another SHA-256); run {sp.name} first, or report the results directory "
                           "itself")


def _moment_issues(h5p: Path, trials: dict) -> tuple[list, list[str]]:
    """(issues, warnings) of the predicted joint moments: a DOF with no finite moment in any frame
    is an issue (nothing to show: not what `nmsctl run` writes); some frames not finite a warning.
    """
    from nmsctl.errors import Issue

    issues, warnings = [], []
    for tname, t in trials.items():
        m = np.asarray(t["joint_moments"], dtype=float)
        bad = ~np.isfinite(m)
        for k, dof in enumerate(t["dofs"]):
            n_bad, n = int(bad[:, k].sum()), m.shape[0]
            if n and n_bad == n:
                issues.append(Issue(h5p, None, f"'/{tname}/joint_moments'", f"DOF {dof} is not a number in every "
                                    f"frame ({n} frames NaN or infinite): these results hold no moment to show; "
                                    "they are damaged or not written by `nmsctl run`: run it again"))
            elif n_bad:
                first = float(np.asarray(t["time"])[np.argmax(bad[:, k])])
                warnings.append(f"{h5p}: '/{tname}/joint_moments': DOF {dof}: {n_bad} of {n} frames are NaN or "
                                f"infinite (the first at {first:g} s); the figures leave them out")
    return issues, warnings


#: What the report reads of a run's ``metrics.json`` and as what (:func:`nmsctl.check.check_json_shape`):
#: every DOF's metrics are written with all four numbers (NaN where undefined), the figures' titles
#: and metrics.csv read each of them.
METRICS_JSON = {
    "provenance": ["map", "str"], "tendon": "any", "activation": "any",
    "trials": ["map", {
        "dofs": ["map", {"r2!": "real", "rmse!": "real", "nrmse!": "real", "pearson_r!": "real", "n_frames": "count",
                         "band_coverage": "num", "prediction_band_coverage": "num"}],
        "n_failed_equilibria": "int", "warnings": ["list", "str"],
        # how the excitations were made (nmsctl.pipeline.TrialInputs.emg)
        "excitations": {"file": "str", "type": "str", "envelope": "any",
                        "c3d": {"format": "str", "analog_rate_hz": "num", "first_sample_time_s": "num"},
                        "normalisation": {"method": "str",
                                          "channels": ["map", {"divisor!": "real", "unit!": "str", "source!": "str",
                                                               "trial_peak_over_divisor!": "real"}]},
                        "unmapped_mtus": {"policy": "str", "mtus": ["list", "str"]}}}],
}


def _trial_shape_issues(h5p: Path, tname: str, t: dict) -> list:
    """The datasets of one trial the report reads, against the shapes ``nmsctl run`` writes: a
    numeric, finite, increasing ``time`` of n >= 1 frames, per-DOF arrays (n, DOFs), per-MTU
    arrays (n, MTUs), moment arms (n, MTUs, DOFs), the closed-loop role (MTUs,).
    """
    from nmsctl.errors import Issue
    from nmsctl.io.results import DOF_OUTPUTS, MTU_OUTPUTS

    def issue(key, what):
        return Issue(h5p, None, f"'/{tname}/{key}'", f"{what}: this results file is damaged or not written by "
                     "`nmsctl run`; run it again")

    def numeric(a):
        return isinstance(a, np.ndarray) and a.dtype.kind in "biuf"

    time = t["time"]
    if not (numeric(time) and time.ndim == 1 and time.size >= 1 and np.all(np.isfinite(time))
            and np.all(np.diff(time) > 0)):
        return [issue("time", f"{_describe(time)}, expected the frame times (finite and increasing, at least one)")]
    n, nd, nm = time.size, len(t["dofs"]), len(t["mtus"])
    expected = {k: (n, nd) for k in DOF_OUTPUTS} | {k: (n, nm) for k in MTU_OUTPUTS}
    expected |= {"moment_arms": (n, nm, nd), "closed_loop_role": (nm,)}
    out = []
    for key, shape in expected.items():
        a = t.get(key)
        if a is not None and not (numeric(a) and a.shape == shape):
            axes = ([] if key == "closed_loop_role" else [f"{n} frames"]) + \
                ([f"{nm} MTUs"] if key not in DOF_OUTPUTS else []) + \
                ([f"{nd} DOFs"] if key in DOF_OUTPUTS or key == "moment_arms" else [])
            out.append(issue(key, f"{_describe(a)}, expected numbers of shape {shape} ({', '.join(axes)})"))
    return out


def _describe(a) -> str:
    if not isinstance(a, np.ndarray):
        return f"is {type(a).__name__}"
    kind = "numbers" if a.dtype.kind in "biuf" else "not numbers"
    return f"has shape {a.shape} ({kind})"


def read_calibration(path) -> dict:
    """``calibration.json`` (a file, or the calibration's results directory)."""
    p = Path(path)
    if p.is_dir():
        p = p / "calibration.json"
    if not p.is_file():
        raise DataFileError.at(p.resolve(), None, None, f"not found (looked for {p.resolve()}); run "
                               "`nmsctl calibrate` first or name its calibration.json")
    out = _json(p)
    issues = check_json_shape(out, CALIBRATION_JSON, path=p.resolve())
    if issues:
        raise DataFileError(issues)
    out["_path"] = str(p.resolve())
    return out


_SCORES = ["map", ["map", {"r2": "num", "rmse": "num"}]]  # trial -> DOF -> metrics
#: What the report reads of a ``calibration.json`` and as what (:func:`nmsctl.check.check_json_shape`).
CALIBRATION_JSON = {
    "optimizer": "any", "seconds": "num", "force_velocity_scale": "num", "model_force_velocity_scale": "num",
    "calibrated_model": "str",
    "steps": ["list", {
        "name": "any", "objective_start": "num", "objective": "num", "n_evaluations": "int",
        "history": ["list", {"stage": "any", "start": "any", "evaluations": "num", "objective": "num"}],
        "parameters": ["list", {"parameter!": "str", "start": "num", "value": "num", "lower": "num", "upper": "num",
                                "at_bound": "bool"}],
        "metrics_before": _SCORES, "metrics_after": _SCORES,
        "identifiability": {"rank": "int", "n_parameters": "int", "condition_number": "num",
                            "sensitivity_limit": "num", "correlation_limit": "num",
                            "parameters": ["list", {"parameter!": "str", "sensitivity": "num", "correlation": "num",
                                                    "most_correlated_with": "any", "identifiable": "bool"}]}}],
    "validation": {
        "validation_trials": _SCORES, "leave_one_trial_out": _SCORES,
        "validation_trials_mean": ["map", {"r2": "num", "rmse": "num", "n_trials": "int"}],
        "leave_one_trial_out_mean": ["map", {"r2": "num", "rmse": "num", "n_trials": "int"}],
        "band_coverage": ["map", ["map", "real"]], "prediction_band_coverage": ["map", ["map", "real"]],
        "parameter_stability": {"n_folds": "int", "interval_limit": "real", "unstable": ["list", "str"],
                                "left_out": ["list", "str"],
                                "parameters": ["list", {"parameter!": "str", "value": "num", "lower": "num",
                                                        "upper": "num", "fold_min": "num", "fold_max": "num",
                                                        "jackknife_std_error": "real", "stable!": "bool"}]}},
    "bootstrap": {"over": "any", "method": "any", "level": "real",
                  "cycles": ["map", {"boundaries_s": ["list", "any"], "how": "any", "frames_in_cycles": "int",
                                     "frames_outside_cycles_weight_1": "int"}],
                  "replicates": ["list", {"trials": ["list", "str"]}]},
}


def _input_hashes(run: RunData) -> set[str]:
    return {v for k, v in run.provenance.items() if k.startswith("input:") and isinstance(v, str)}


def calibrated_model_file(cal: dict) -> Path | None:
    """The calibrated model of ``cal``: where calibration.json says it is, else beside
    calibration.json; None when not found (or named so that the file system refuses the name).
    """
    named = cal.get("calibrated_model")
    if not named:
        return None

    def is_file(p):  # a hand-edited name may be one the file system refuses (too long)
        try:
            return p.is_file()
        except (OSError, ValueError):
            return False

    for model in (Path(named), Path(cal["_path"]).parent / Path(named).name):
        if is_file(model):
            return model
    return None


def calibration_mismatch(run: RunData, cal: dict) -> str | None:
    """A warning when ``run`` was not computed with the calibrated model of ``cal``, else None.

    The run's provenance holds the SHA-256 of every input file; the calibrated model
    (:func:`calibrated_model_file`) must be one of them, or the page would show a calibration
    next to results of another model (e.g. the run was made without --model).
    """
    hashes = _input_hashes(run)
    named = cal.get("calibrated_model")
    if not hashes or not named:
        return None  # older results or calibration files: nothing to compare
    model = calibrated_model_file(cal)
    if model is None:
        return (f"the calibrated model {named} of {cal['_path']} is not found, so whether the results in "
                f"{run.path} were computed with it cannot be checked")
    from nmsctl.provenance import file_sha256

    if file_sha256(model) in hashes:
        return None
    return (f"the results in {run.path} were not computed with the calibrated model of {cal['_path']} ({model}: "
            "no input of the run has its SHA-256), so the calibration shown is not the model of these results; "
            f"run the setup with --model {model} first")


def calibration_run(runs, cal: dict) -> tuple[int | None, str]:
    """(index of the first run computed with the calibrated model of ``cal`` — its SHA-256 among
    the run's input hashes — or None, and why not when None).
    """
    named = cal.get("calibrated_model")
    if not named:
        return None, "it names no calibrated model (an older calibration.json), so it cannot be matched to a run"
    model = calibrated_model_file(cal)
    if model is None:
        return None, f"its calibrated model {named} is not found, so it cannot be matched to a run"
    from nmsctl.provenance import file_sha256

    sha = file_sha256(model)
    for i, run in enumerate(runs):
        if sha in _input_hashes(run):
            return i, ""
    return None, "no run was computed with its calibrated model (no input of a run has its SHA-256)"


def read_decomposition(path) -> dict:
    """Grids of ``decomposition.h5`` (a file, or the decomposition's results directory)."""
    p = Path(path)
    if p.is_dir():
        p = p / "decomposition.h5"
    if not p.is_file():
        raise DataFileError.at(p.resolve(), None, None, f"not found (looked for {p.resolve()}); run "
                               "`nmsctl decompose` first or name its decomposition.h5")
    grids, issues = {}, []
    try:
        with h5py.File(p, "r") as h5:
            for gname, g in h5.items():
                if not isinstance(g, h5py.Group) or "discharge_sample" not in g:
                    continue
                # what analyze checks (rate, length, discharges), the same way; then what the page
                # reads besides (SIL and the per-unit lists, templates)
                units = read_unit_set(gname, g, p.resolve(), issues, load_sources=False)
                if units is None:
                    continue
                grid = {k: g[k][()] for k in ("discharge_unit", "discharge_sample", "sil", "pnr", "mean_rate_hz",
                                              "n_discharges", "cov_isi") if k in g}
                grid["muap_templates"] = g["muap_templates"][()] if "muap_templates" in g else None
                grid["channels_used"] = g["channels_used"][()] if "channels_used" in g else None
                for k in ("discharge_unit", "discharge_sample"):  # whole numbers (checked), as indices
                    grid[k] = grid[k].astype(np.int64)
                grid["fs"], grid["n_samples"], grid["start_sample"] = units.fs, units.n_samples, units.start_sample
                grid["muscle"] = units.muscle
                grid["grid_layout"] = np.asarray(g.attrs["grid_layout"]) if "grid_layout" in g.attrs else None
                issues += _grid_issues(p.resolve(), gname, grid)
                grids[gname] = grid
    except (OSError, KeyError, TypeError, ValueError) as exc:  # not HDF5, truncated, or not a decomposition
        raise DataFileError.at(p.resolve(), None, None, f"cannot be read as an nmsctl decomposition "
                               f"({type(exc).__name__}); name the decomposition.h5 that `nmsctl decompose` "
                               "wrote") from None
    if issues:
        raise DataFileError(issues)
    return {"path": str(p.resolve()), "grids": grids}


def _grid_issues(path: Path, gname: str, grid: dict) -> list:
    """What the report reads of one grid besides what :func:`~nmsctl.io.analysis_io.read_unit_set`
    checks (rate, length, integer discharges of one length): the SIL list with the discharge units
    within it, the per-unit lists 1-D of one length per unit, templates (units x channels x samples).
    """
    from nmsctl.errors import Issue

    out = []

    def bad(key, what):
        out.append(Issue(path, None, f"'/{gname}/{key}'", f"{what}: this decomposition file is damaged or not written "
                         "by `nmsctl decompose`; run it again"))

    sil = np.asarray(grid.get("sil", np.zeros(0)))
    if sil.ndim != 1 or sil.dtype.kind not in "biuf":
        bad("sil", f"has shape {sil.shape}, expected one number per unit")
        return out
    nu = sil.size
    unit = grid["discharge_unit"]
    if unit.size and unit.max() >= nu:
        bad("discharge_unit", f"units {int(unit.min())}..{int(unit.max())}, but the SIL list has {nu} units")
    for key in ("pnr", "mean_rate_hz", "n_discharges", "cov_isi"):
        a = grid.get(key)
        if a is not None and not (np.ndim(a) == 1 and np.size(a) == nu and np.asarray(a).dtype.kind in "biuf"):
            bad(key, f"has shape {np.shape(a)}, expected one number per unit ({nu})")
    tpl = grid.get("muap_templates")
    if tpl is not None and len(np.shape(tpl)) and np.shape(tpl)[0] and not (np.ndim(tpl) == 3 and np.shape(tpl)[0] == nu):
        bad("muap_templates", f"has shape {np.shape(tpl)}, expected (units ({nu}), channels, samples)")
    return out
