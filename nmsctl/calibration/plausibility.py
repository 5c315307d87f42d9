"""Are the calibrated muscles physiologically plausible? Operating ranges, passive force, bounds.

A calibration can fit the moments with muscles no biomechanist would accept: fibres far from
their optimal length through the whole stance, a muscle carrying hundreds of newtons of passive
force at low excitation, many parameters pressed against their bounds. :func:`plausibility`
simulates the calibrated model on the calibration trials and reports, per MTU:

- the fibre operating range: the 1st and 99th percentiles (and the extremes) of l_m / l0 over
  all frames of all trials; outside :data:`FIBRE_WARN_BAND` (0.6–1.4 l0; fibres operate within
  roughly 0.5–1.5 l0, the band of CEINMS' fibre-length penalty) it is a warning;
- the passive elastic fibre force F_iso fp(l_m / l0) (the viscous damping term excluded), its peak
  as a share of F_iso = strength × F_max and the activation at that frame; above
  :data:`PASSIVE_PEAK_LIMIT` it is a warning;
- the passive share of the MTU's force: Σ_t F_p / Σ_t (F_a + F_p) over all frames (fibre-force
  impulse); above :data:`PASSIVE_SHARE_LIMIT` (the passive force carries most of the muscle's
  work) it is a warning;
- the peak tendon strain, next to the tendon curve's strain at F_iso (3–5 % for human tendons;
  CEINMS' curve 3.2 %, Thelen 2003's 4 %).

and, per step, the calibrated parameters that ended at a bound (one warning listing them). Each
warning gives the count and the worst value. Pure: it takes loaded trial inputs and a model.
"""
from __future__ import annotations

import numpy as np

from nmsctl.model import Model
from nmsctl.pipeline import curve_set, simulate

#: normalised fibre lengths (1st–99th percentile over the trials) outside which a warning is given
FIBRE_WARN_BAND = (0.6, 1.4)
#: peak passive elastic fibre force, as a share of F_iso, above which a warning is given (CEINMS'
#: passive curve reaches it at 1.27 l0, Thelen 2003's at 1.45 l0)
PASSIVE_PEAK_LIMIT = 0.2
#: passive share of the fibre-force impulse above which a warning is given
PASSIVE_SHARE_LIMIT = 0.5
#: a passive share is only judged for MTUs whose peak fibre force reaches this share of F_iso
#: (a muscle that hardly produces force has an ill-defined share)
SHARE_MIN_FORCE = 0.05


def tendon_strain_at_fmax(curves, hi: float = 0.2) -> float:
    """The tendon strain at which the tendon curve reaches one normalised force (F_iso).

    Found on a 1e-5 grid of strains in [0, ``hi``]; NaN when the curve stays below 1 there.
    """
    e = np.linspace(0.0, hi, round(hi / 1e-5) + 1)
    f = np.asarray(curves.tendon_force_strain(e), dtype=float)
    above = np.nonzero(f >= 1.0)[0]
    return float(e[above[0]]) if above.size else float("nan")


def mtu_figures(outputs: list[dict], model: Model, mtu_names: list[str], curves) -> list[dict]:
    """Per-MTU plausibility figures from simulated trials.

    Parameters
    ----------
    outputs : list of dict
        :func:`nmsctl.pipeline.simulate` outputs, one per trial, on ``mtu_names``.
    model : Model
        The simulated model (for F_iso = strength × F_max).
    mtu_names : list of str
    curves : CurveSet
        The model's curves (the passive force–length curve gives the elastic passive force).

    Returns
    -------
    list of dict
        One row per MTU: ``fibre_length_p01``, ``fibre_length_p99``, ``fibre_length_min``,
        ``fibre_length_max`` (× l0), ``passive_peak_share`` (peak F_p / F_iso),
        ``passive_peak_n`` (N), ``activation_at_passive_peak``, ``passive_share`` (impulse
        share, NaN when the peak fibre force is below :data:`SHARE_MIN_FORCE` F_iso),
        ``peak_force_share`` (peak fibre force / F_iso), ``tendon_strain_max``.
    """
    f_iso = model.parameter_array("max_isometric_force", mtu_names) * model.parameter_array(
        "strength_coefficient", mtu_names)
    lm = np.vstack([np.asarray(o["norm_fibre_length"]) for o in outputs])
    act = np.vstack([np.asarray(o["activation"]) for o in outputs])
    fa = np.vstack([np.asarray(o["active_force"]) for o in outputs])
    strain = np.vstack([np.asarray(o["tendon_strain"]) for o in outputs])
    fp = np.asarray(curves.passive_force_length(lm.ravel()), dtype=float).reshape(lm.shape) * f_iso[None, :]
    fp = np.maximum(fp, 0.0)
    total = np.abs(fa) + fp
    rows = []
    for j, name in enumerate(mtu_names):
        k = int(np.argmax(fp[:, j]))
        peak_force = float(total[:, j].max() / f_iso[j])
        share = float(fp[:, j].sum() / total[:, j].sum()) if peak_force >= SHARE_MIN_FORCE else float("nan")
        rows.append({"mtu": name,
                     "fibre_length_p01": float(np.percentile(lm[:, j], 1)),
                     "fibre_length_p99": float(np.percentile(lm[:, j], 99)),
                     "fibre_length_min": float(lm[:, j].min()), "fibre_length_max": float(lm[:, j].max()),
                     "passive_peak_share": float(fp[k, j] / f_iso[j]), "passive_peak_n": float(fp[k, j]),
                     "activation_at_passive_peak": float(act[k, j]), "passive_share": share,
                     "peak_force_share": peak_force, "tendon_strain_max": float(strain[:, j].max())})
    return rows


def _next_five(group, key, fmt) -> str:
    """``"; a ..., b ..."``: the five after the worst of ``group`` (sorted worst first by ``key``)."""
    rest = sorted(group, key=key)[1:6]
    return ("; " + ", ".join(fmt(r) for r in rest)) if rest else ""


def warnings_for(rows: list[dict], at_bound: list[dict], n_parameters: int) -> list[str]:
    """Warnings (count, worst value, the next five) for MTU rows and parameters at a bound (see module doc)."""
    out = []
    lo, hi = FIBRE_WARN_BAND
    short = [r for r in rows if r["fibre_length_p01"] < lo]
    long_ = [r for r in rows if r["fibre_length_p99"] > hi]
    span = lambda r: f"{r['mtu']} {r['fibre_length_p01']:.2f}-{r['fibre_length_p99']:.2f}"  # noqa: E731
    for group, word, key in ((short, "below", lambda r: r["fibre_length_p01"]),
                             (long_, "above", lambda r: -r["fibre_length_p99"])):
        if group:
            w = min(group, key=key)
            out.append(f"fibre operating range: {len(group)} of {len(rows)} MTUs have fibres {word} "
                       f"{lo if word == 'below' else hi:g} l0 (1st-99th percentile over the trials; physiological "
                       f"about 0.5-1.5 l0): worst {span(w)} l0" + _next_five(group, key, span))
    passive = [r for r in rows if r["passive_peak_share"] > PASSIVE_PEAK_LIMIT]
    if passive:
        key = lambda r: -r["passive_peak_share"]  # noqa: E731
        w = min(passive, key=key)
        out.append(f"passive force: {len(passive)} of {len(rows)} MTUs reach more than {PASSIVE_PEAK_LIMIT:g} F_iso of "
                   f"passive elastic fibre force: worst {w['mtu']} {w['passive_peak_n']:.0f} N "
                   f"({w['passive_peak_share']:.2f} F_iso) at activation {w['activation_at_passive_peak']:.2f}, "
                   f"fibres up to {w['fibre_length_max']:.2f} l0"
                   + _next_five(passive, key, lambda r: f"{r['mtu']} {r['passive_peak_share']:.2f} F_iso"))
    shared = [r for r in rows if np.isfinite(r["passive_share"]) and r["passive_share"] > PASSIVE_SHARE_LIMIT]
    if shared:
        key = lambda r: -r["passive_share"]  # noqa: E731
        w = min(shared, key=key)
        out.append(f"passive share: {len(shared)} of {len(rows)} MTUs get more than {PASSIVE_SHARE_LIMIT:.0%} of their "
                   f"fibre-force impulse from passive elastic force: worst {w['mtu']} {w['passive_share']:.0%}"
                   + _next_five(shared, key, lambda r: f"{r['mtu']} {r['passive_share']:.0%}"))
    if at_bound:
        names = ", ".join(f"{p['parameter']} {p['value']:.4g}" for p in at_bound[:8])
        out.append(f"parameters at a bound: {len(at_bound)} of {n_parameters} ({names}"
                   f"{', ...' if len(at_bound) > 8 else ''}); the data pushed them to the edge of their range")
    return out


def plausibility(inputs: list, model: Model, dofs: list[str], step_tables: list[list[dict]], *,
                 tendon: str = "stiff", activation_model: str = "exponential", tolerance: float = 1e-6) -> dict:
    """The plausibility report of a calibrated model on its calibration trials.

    Parameters
    ----------
    inputs : list of TrialInputs
        The calibration trials loaded on ``model.subset(dofs)``.
    model : Model
        The calibrated model.
    dofs : list of str
        The calibrated DOFs (their MTUs are reported).
    step_tables : list of list of dict
        Each step's parameter table (:meth:`ParameterSpace.table`): the parameters at a bound.
    tendon, activation_model, tolerance
        As the calibration simulated.

    Returns
    -------
    dict
        ``mtus`` (rows of :func:`mtu_figures`), ``at_bound`` (parameter rows), ``n_parameters``,
        ``tendon_strain_at_fmax`` (of the tendon curve), ``limits`` and ``warnings`` (list of str).
    """
    sub = model.subset(dofs)
    curves = curve_set(model)
    outputs = [simulate(t, sub, tendon=tendon, activation_model=activation_model, tolerance=tolerance)
               for t in inputs]
    rows = mtu_figures(outputs, sub, list(inputs[0].mtu_names), curves)
    at_bound = [p for table in step_tables for p in table if p["at_bound"]]
    n_par = sum(len(t) for t in step_tables)
    warnings = warnings_for(rows, at_bound, n_par)
    eps = tendon_strain_at_fmax(curves)
    if tendon == "elastic" and not 0.02 <= eps <= 0.06:
        warnings.append(f"tendon curve: strain at F_iso is {eps:.1%} (human tendons: about 3-5 %)")
    return {"mtus": rows, "at_bound": at_bound, "n_parameters": n_par, "tendon_strain_at_fmax": eps,
            "limits": {"fibre_warn_band": list(FIBRE_WARN_BAND), "passive_peak_limit": PASSIVE_PEAK_LIMIT,
                       "passive_share_limit": PASSIVE_SHARE_LIMIT, "share_min_force": SHARE_MIN_FORCE},
            "warnings": warnings}


def summary_lines(report: dict) -> list[str]:
    """Stderr lines: the warnings, or that there are none, and the ranges of the MTUs."""
    rows = report["mtus"]
    lines = [(f"plausibility over the calibration trials ({len(rows)} MTUs; tendon strain at F_iso "
              f"{report['tendon_strain_at_fmax']:.1%}):")]
    for w in report["warnings"]:
        lines.append(f"  warning: {w}")
    if not report["warnings"]:
        lo = min(r["fibre_length_p01"] for r in rows)
        hi = max(r["fibre_length_p99"] for r in rows)
        pk = max(r["passive_peak_share"] for r in rows)
        lines.append(f"  no warnings: fibres within {lo:.2f}-{hi:.2f} l0, passive force at most {pk:.2f} F_iso, "
                     "no parameter at a bound")
    return lines
