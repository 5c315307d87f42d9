"""The bootstrap replicates file beside a calibrated model (``<model>.bootstrap.json``).

``nmsctl calibrate`` with ``<uncertainty>`` writes it; ``nmsctl run`` with that model reads it
(prediction bands) and the run setup reader takes it as one of the run's inputs. The numerics
that make and use the replicates are in :mod:`nmsctl.calibration.uncertainty`.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from nmsctl.check import interval_text, is_admissible
from nmsctl.errors import DataFileError, Issue
from nmsctl.specs import ADMISSIBLE, SHAPE_FACTOR_RANGES

__all__ = ["sidecar_path", "read_sidecar", "write_sidecar"]


def sidecar_path(model_path) -> Path:
    """Where the bootstrap replicates of a calibrated model file are stored."""
    p = Path(model_path)
    return p.with_name(p.name + ".bootstrap.json")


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


def _is_json_number(v) -> bool:
    """A JSON number (``true``/``false`` are not, although Python's bool is an int)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _admissible(attr: str, activation: str | None):
    """``(low, high, low_open, high_open)`` of a replicate's ``attr``: the shape factor's is the
    run's activation model's when known (the union over the models otherwise).
    """
    if attr == "shape_factor" and activation in SHAPE_FACTOR_RANGES:
        return (*SHAPE_FACTOR_RANGES[activation], True, False)
    return ADMISSIBLE[attr]


def read_sidecar(model_path, activation: str | None = None, mtus=None, model_mtus=None) -> dict | None:
    """The bootstrap replicates stored beside ``model_path``, or None when there are none.

    Parameters
    ----------
    model_path : path
    activation : {"exponential", "piecewise"}, optional
        The activation model of the run that applies the replicates: their shape factors must
        lie in its range (without it, in the union of the models' ranges).
    mtus : iterable of str, optional
        The MTUs the run applies the replicates to: the activation's range is checked on those
        (default: all); the others' shape factors only against the union.
    model_mtus : iterable of str, optional
        Every MTU of the model file: each replicate must give values for exactly these (nmsctl
        writes all of them; an MTU missing would silently keep the model's value in that
        replicate and narrow the band, a name the model lacks would be ignored). With the file's
        ``attributes`` (the calibrated attributes), every MTU of every replicate must give exactly
        those, for the same reason.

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
        run_mtus = None if mtus is None else set(mtus)
        attrs = data.get("attributes")  # the calibrated attributes (files nmsctl writes have them)
        if attrs is not None and not (isinstance(attrs, list) and all(isinstance(a, str) for a in attrs)):
            raise ValueError("attributes is not a list of texts")
        for k, r in enumerate(reps):
            if attrs is not None:
                for mtu, values in r["parameters"].items():
                    if not isinstance(values, dict):
                        raise ValueError(f"replicate {k + 1}: parameters of {mtu} are not an object")
                    lacking = [a for a in attrs if a not in values]
                    other = [a for a in values if a not in attrs]
                    if lacking:
                        raise ValueError(f"replicate {k + 1}: no value of {', '.join(lacking)} for MTU '{mtu}' (the "
                                         "file's calibrated attributes)")
                    if other:
                        raise ValueError(f"replicate {k + 1}: {', '.join(other)} of MTU '{mtu}' is not one of the "
                                         f"file's calibrated attributes ({', '.join(attrs) or 'none'})")
            if model_mtus is not None:
                names = list(model_mtus)
                extra = [m for m in r["parameters"] if m not in set(names)]
                missing = [m for m in names if m not in r["parameters"]]
                if extra or missing:
                    raise ValueError(f"replicate {k + 1}: " + "; ".join(
                        ([f"MTU {', '.join(repr(m) for m in extra[:3])}{' ...' if len(extra) > 3 else ''} not in the "
                          "model"] if extra else []) +
                        ([f"no values for MTU {', '.join(repr(m) for m in missing[:3])}"
                          f"{' ...' if len(missing) > 3 else ''} of the model"] if missing else [])))
            for mtu, values in r["parameters"].items():
                if not isinstance(values, dict):
                    raise ValueError(f"replicate {k + 1}: parameters of {mtu} are not an object")
                for attr, v in values.items():
                    if attr not in ADMISSIBLE:
                        raise ValueError(f"replicate {k + 1}: '{attr}' of {mtu} is not a calibratable MTU parameter")
                    adm = _admissible(attr, activation if run_mtus is None or mtu in run_mtus else None)
                    if not (_is_json_number(v) and is_admissible(v, adm)):
                        raise ValueError(f"replicate {k + 1}: {attr} of {mtu} = {v!r} is outside its admissible range "
                                         f"{interval_text(*adm)}" + (f" for {activation} activation"
                                                                      if adm != ADMISSIBLE[attr] else ""))
        level = data["level"]
        if not (_is_json_number(level) and 0 < level < 1):
            raise ValueError(f"level {level!r} is not a number strictly between 0 and 1")
        if not isinstance(data["method"], str):
            raise ValueError("method is not a text")
        pred = data.get("prediction")
        pred = {} if pred is None else pred  # absent in files written before the prediction band
        if not isinstance(pred, dict) or pred and not (isinstance(pred.get("dofs"), dict)
                                                       and isinstance(pred.get("source"), str)):
            raise ValueError('"prediction" is not an object with a "source" text and "dofs" an object')
        for dof, p in pred.get("dofs", {}).items():
            q = p["quantiles"]
            if not (isinstance(q, list) and all(_is_json_number(v) and math.isfinite(v) for v in q) and q == sorted(q)):
                raise ValueError(f"prediction residuals of {dof} are not a sorted list of finite numbers")
            floor = p.get("scale_floor")
            if q and "scale_floor" not in p:
                raise ValueError(f"written by an earlier nmsctl: the prediction residuals of {dof} are stored "
                                 "relative to the predicted moment's range over the trial, no scale_floor, and "
                                 "cannot give a band on the current scale (|predicted moment| + floor)")
            if q and not (_is_json_number(floor) and math.isfinite(floor) and floor > 0):
                raise ValueError(f"prediction residuals of {dof} have no scale_floor > 0 (got {floor!r})")
    except RecursionError:  # nested deeper than the JSON reader recurses: not a file nmsctl wrote
        raise DataFileError([Issue(path, None, "bootstrap", "not a readable bootstrap file (nested too deeply to be "
                                   "read); delete it or re-run nmsctl calibrate with <uncertainty bootstrap=...>")]) from None
    except (ValueError, KeyError, TypeError) as e:
        raise DataFileError([Issue(path, None, "bootstrap", f"not a readable bootstrap file ({e}); delete it or "
                                   "re-run nmsctl calibrate with <uncertainty bootstrap=...>")]) from None
    sha = hashlib.sha256(Path(model_path).read_bytes()).hexdigest()
    if data.get("model_sha256") != sha:
        raise DataFileError([Issue(path, None, "model_sha256", f"was written for another version of "
                                   f"{Path(model_path).name} (the model file changed since calibration); delete it or "
                                   "re-run nmsctl calibrate")])
    return data
