"""The curve sets as plain data: names, parameters, defaults, valid ranges, CEINMS' point lists.

The model readers (:mod:`nmsctl.setup.model_xml`, the importers) check a model's curve set
against these definitions, and the numerics (:mod:`nmsctl.mtu.curves`,
:mod:`nmsctl.mtu.analytic`) build the curves from them: one home for both, no numerics here.
"""
from __future__ import annotations

__all__ = ["CEINMS_DEFAULT_POINTS", "CURVE_SETS", "CURVE_SET_DEFAULTS", "CURVE_SET_COMMON", "CURVE_SET_PARAMETERS",
           "curve_parameter_problem", "curve_set_problem"]

import math
from difflib import get_close_matches

#: CEINMS' default curve point lists ``(x, y)`` (its ``mtuDefault``), by curve name.
CEINMS_DEFAULT_POINTS = {
    "active_force_length": (
        [-5, 0, 0.401, 0.402, 0.4035, 0.52725, 0.62875, 0.71875, 0.86125, 1.045, 1.2175,
         1.43875, 1.61875, 1.62, 1.621, 2.2, 5],
        [0, 0, 0, 0, 0, 0.226667, 0.636667, 0.856667, 0.95, 0.993333, 0.77, 0.246667, 0, 0, 0,
         0, 0],
    ),
    "passive_force_length": (
        [-5, 0.998, 0.999, 1, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.601, 1.602, 5],
        [0, 0, 0, 0, 0.035, 0.12, 0.26, 0.55, 1.17, 2, 2, 2, 2],
    ),
    "force_velocity": (
        [-10, -1, -0.6, -0.3, -0.1, 0, 0.1, 0.3, 0.6, 0.8, 10],
        [0, 0, 0.08, 0.2, 0.55, 1, 1.4, 1.6, 1.7, 1.75, 1.75],
    ),
    "tendon_force_strain": (
        [-10, -0.002, -0.001, 0, 0.00131, 0.00281, 0.00431, 0.00581, 0.00731, 0.00881, 0.0103,
         0.0118, 0.0123, 9.2, 9.201, 9.202, 20],
        [0, 0, 0, 0, 0.0108, 0.0257, 0.0435, 0.0652, 0.0915, 0.123, 0.161, 0.208, 0.227, 345,
         345, 345, 345],
    ),
}

#: Curve sets selectable by name (``<curveSet>`` in the model XML).
CURVE_SETS = ("ceinms", "deGrooteFregly2016", "thelen2003")
#: OpenSim 4.6's class defaults of the analytic sets' parameters (OpenSim property names).
CURVE_SET_DEFAULTS = {
    "deGrooteFregly2016": {
        "active_force_width_scale": 1.0,
        "passive_fiber_strain_at_one_norm_force": 0.6,
        "tendon_strain_at_one_norm_force": 0.049,
    },
    "thelen2003": {
        "FmaxTendonStrain": 0.04,
        "FmaxMuscleStrain": 0.6,
        "KshapeActive": 0.45,
        "KshapePassive": 5.0,
        "Af": 0.25,
        "Flen": 1.4,
        "fv_linear_extrap_threshold": 0.95,
    },
}
#: nmsctl's own parameters of every analytic set (not OpenSim properties): ``forceVelocityScale``
#: kappa in [0, 1] makes the force-velocity curve 1 + kappa (fv - 1) (the calibration setups'
#: ``<forceVelocityScale>``; 1 is the published curve, bit for bit).
CURVE_SET_COMMON = {"forceVelocityScale": 1.0}
#: Parameters of each curve set and their defaults.
CURVE_SET_PARAMETERS = {"ceinms": {}, **{k: {**v, **CURVE_SET_COMMON} for k, v in CURVE_SET_DEFAULTS.items()}}


def curve_parameter_problem(curve_set: str, params: dict) -> str | None:
    """What is wrong with a complete set of an analytic curve set's parameters, or None.

    Parameters
    ----------
    curve_set : {"deGrooteFregly2016", "thelen2003"}
    params : dict
        Every parameter of the set (:data:`CURVE_SET_PARAMETERS`), finite floats.

    Returns
    -------
    str or None
        The first violated condition, as ``"<name> = <value> must be ..."``.
    """
    p = params
    if not 0.0 <= p["forceVelocityScale"] <= 1.0:
        return f"forceVelocityScale = {p['forceVelocityScale']:g} must be in [0, 1]"
    if curve_set == "deGrooteFregly2016":
        if not p["active_force_width_scale"] >= 1.0:
            return f"active_force_width_scale = {p['active_force_width_scale']:g} must be >= 1"
        for k in ("passive_fiber_strain_at_one_norm_force", "tendon_strain_at_one_norm_force"):
            if not 0.0 < p[k] < 1.0:
                return f"{k} = {p[k]:g} must be in (0, 1)"
    elif curve_set == "thelen2003":
        for k in ("FmaxTendonStrain", "FmaxMuscleStrain", "KshapeActive", "KshapePassive", "Af"):
            if not p[k] > 0.0:
                return f"{k} = {p[k]:g} must be > 0"
        if not p["Flen"] > 1.0:
            return f"Flen = {p['Flen']:g} must be > 1"
        if not 1.0 / p["Flen"] < p["fv_linear_extrap_threshold"] < 1.0:
            return f"fv_linear_extrap_threshold = {p['fv_linear_extrap_threshold']:g} must be in (1/Flen, 1)"
    return None


def curve_set_problem(curve_set: str, params: dict) -> str | None:
    """What is wrong with a curve set chosen by name with these parameters, or None.

    The one check behind ``<curveSet>`` in the model XML and
    :meth:`nmsctl.mtu.curves.CurveSet.named`: a known name (with the closest one suggested),
    no parameters for CEINMS' point lists, only the set's own parameters, finite values, and the
    ranges of :func:`curve_parameter_problem` (missing parameters take their defaults).

    Parameters
    ----------
    curve_set : str
    params : dict of str to float

    Returns
    -------
    str or None
        The message, naming the set (as ``ValueError`` texts of the curve constructors).
    """
    if curve_set == "ceinms":
        if params:
            return (f"curve set 'ceinms' takes no parameters (got {', '.join(sorted(params))}); "
                    "give point lists with <curve> instead")
        return None
    if curve_set not in CURVE_SETS:
        close = get_close_matches(curve_set, CURVE_SETS, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        return f"unknown curve set '{curve_set}'{hint} (expected one of {', '.join(CURVE_SETS)})"
    known = CURVE_SET_PARAMETERS[curve_set]
    unknown = sorted(set(params) - set(known))
    if unknown:
        return f"curve set '{curve_set}': unknown parameter(s) {', '.join(unknown)}; expected {', '.join(known)}"
    full = {k: float(params.get(k, v)) for k, v in known.items()}
    for k, v in full.items():
        if not math.isfinite(v):
            return f"curve set '{curve_set}': {k} = {v!r} must be finite"
    problem = curve_parameter_problem(curve_set, full)
    return f"curve set '{curve_set}': {problem}" if problem else None
