"""Counting non-physical MTU states (pure functions on arrays).

What happens outside the curves' domains (decided per curve set; docs/input-checks.md):

* ``ceinms`` point lists (and user point lists): evaluated as CEINMS evaluates them -- the FMM
  spline's end pieces continued beyond the last knots, forces not clamped -- so that results
  match CEINMS 0.9; states outside the domain are counted, not changed.
* ``deGrooteFregly2016`` and ``thelen2003``: the analytic curves are defined on every length;
  they are not clamped either (OpenSim clamps the fibre length of DeGroote-Fregly muscles to
  [0.2, 1.8] optimal lengths in its own solver; nmsctl counts the frames outside instead).

The fibre-length domain of a point-list active force-length curve is the span of its support
(from the last knot with zero force before the first positive value to the first knot with
zero force after the last positive value): 0.4035-1.61875 for CEINMS' default curve.
"""
from __future__ import annotations

import numpy as np

from nmsctl.mtu.curves import CurveSet

__all__ = ["KINDS", "fibre_length_domain", "count_nonphysical", "nonphysical_extremes", "nonphysical_warnings"]

#: kind -> description used in the warning lines
KINDS = {
    "negative_force": "negative MTU force",
    "fibre_length_outside_domain": "normalised fibre length outside the curves' domain",
    "negative_mtu_stiffness": "negative MTU stiffness",
    "failed_equilibrium": "no tendon equilibrium (stiff-tendon fallback)",
    "non_finite": "non-finite force or fibre length",
}
#: Fibre-length bounds (in optimal fibre lengths) of the analytic sets: OpenSim 4.6's
#: DeGrooteFregly2016Muscle limits; Thelen's Gaussian has no edge, so CEINMS' bounds are used.
ANALYTIC_DOMAINS = {"deGrooteFregly2016": (0.2, 1.8), "thelen2003": (0.4, 1.6)}
#: Forces above -1 mN are rounding, not a pushing muscle.
FORCE_TOLERANCE_N = 1e-3


def fibre_length_domain(curves: CurveSet) -> tuple[float, float]:
    """(low, high) normalised fibre lengths inside which the curve set is meant to be used."""
    base = curves.name.split("+")[0]
    if base in ANALYTIC_DOMAINS and "overrides" not in curves.name:
        return ANALYTIC_DOMAINS[base]
    x, y = np.asarray(curves.active_force_length.x), np.asarray(curves.active_force_length.y)
    pos = np.flatnonzero(y > 0)
    if pos.size == 0:
        return ANALYTIC_DOMAINS["thelen2003"]
    first, last = int(pos[0]), int(pos[-1])
    lo = x[first - 1] if first > 0 else x[0]
    hi = x[last + 1] if last + 1 < x.size else x[-1]
    return float(lo), float(hi)


def _masks(arrays: dict, curves: CurveSet) -> dict[str, np.ndarray]:
    """Kind -> (n_frames, n_mtus) mask of the frames in that state."""
    lo, hi = fibre_length_domain(curves)
    force = np.asarray(arrays["force"], dtype=float)
    x = np.asarray(arrays["norm_fibre_length"], dtype=float)
    return {
        "negative_force": force < -FORCE_TOLERANCE_N,
        "fibre_length_outside_domain": (x < lo) | (x > hi),
        "negative_mtu_stiffness": np.asarray(arrays["mtu_stiffness"], dtype=float) < 0,
        "failed_equilibrium": ~np.asarray(arrays["converged"], dtype=bool),
        "non_finite": ~(np.isfinite(force) & np.isfinite(x)),
    }


def nonphysical_extremes(arrays: dict, mtu_names, curves: CurveSet, time) -> dict[str, tuple]:
    """The worst frame of each non-physical state: ``{kind: (value, mtu, time)}``.

    ``negative_force``: the most negative force (N); ``fibre_length_outside_domain``: the l/l0
    farthest outside the domain; ``negative_mtu_stiffness``: the most negative MTU stiffness
    (N/m); ``failed_equilibrium``: the first failed frame of the MTU with most failures (value
    None); ``non_finite``: the first non-finite force or fibre length. Kinds without frames are
    left out.

    Parameters
    ----------
    arrays : dict of ndarray
        As :func:`count_nonphysical`.
    mtu_names : list of str
    curves : CurveSet
    time : ndarray, shape (n_frames,)
    """
    lo, hi = fibre_length_domain(curves)
    time = np.asarray(time, dtype=float)
    force = np.asarray(arrays["force"], dtype=float)
    x = np.asarray(arrays["norm_fibre_length"], dtype=float)
    stiffness = np.asarray(arrays["mtu_stiffness"], dtype=float)
    out = {}
    for kind, mask in _masks(arrays, curves).items():
        if not mask.any():
            continue
        if kind == "negative_force":
            score, values = np.where(mask, -force, -np.inf), force
        elif kind == "fibre_length_outside_domain":
            finite = np.where(np.isfinite(x), x, 1.0)
            score, values = np.where(mask & np.isfinite(x), np.maximum(lo - finite, finite - hi), -np.inf), x
            if not np.isfinite(score).any():
                continue  # only non-finite lengths: reported as non_finite
        elif kind == "negative_mtu_stiffness":
            score, values = np.where(mask, -stiffness, -np.inf), stiffness
        elif kind == "failed_equilibrium":
            j = int(np.argmax(mask.sum(axis=0)))
            i = int(np.argmax(mask[:, j]))
            out[kind] = (None, str(mtu_names[j]), float(time[i]))
            continue
        else:  # non_finite: the first
            i, j = np.unravel_index(int(np.argmax(mask)), mask.shape)
            v = force[i, j] if not np.isfinite(force[i, j]) else x[i, j]
            out[kind] = (float(v), str(mtu_names[j]), float(time[i]))
            continue
        i, j = np.unravel_index(int(np.argmax(score)), score.shape)
        out[kind] = (float(values[i, j]), str(mtu_names[j]), float(time[i]))
    return out


#: how each kind's extreme is said in its warning line
_EXTREME_TEXT = {"negative_force": ("most negative", "{:.4g} N"),
                 "fibre_length_outside_domain": ("farthest outside", "l/l0 = {:.4g}"),
                 "negative_mtu_stiffness": ("most negative", "{:.4g} N/m"),
                 "non_finite": ("first", "{:g}")}


def count_nonphysical(arrays: dict, mtu_names, curves: CurveSet) -> dict[str, dict[str, int]]:
    """Frames per MTU in each non-physical state.

    Parameters
    ----------
    arrays : dict of ndarray
        Outputs of :func:`nmsctl.pipeline.simulate` (``force``, ``norm_fibre_length``,
        ``mtu_stiffness``, ``converged``; shape (n_frames, n_mtus)).
    mtu_names : list of str
    curves : CurveSet

    Returns
    -------
    dict
        ``{kind: {mtu: n_frames}}`` for every kind of :data:`KINDS`; MTUs without such frames
        are left out.
    """
    out = {}
    for kind, mask in _masks(arrays, curves).items():
        counts = mask.sum(axis=0)
        out[kind] = {str(m): int(c) for m, c in zip(mtu_names, counts) if c}
    return out


def nonphysical_warnings(trial: str, counts: dict, n_frames: int, curves: CurveSet, *, worst: int = 3,
                         skip=("failed_equilibrium",), extremes: dict | None = None) -> list[str]:
    """One line per kind with frames: total MTU-frames, how many MTUs, the worst ``worst`` MTUs,
    and, given ``extremes`` (:func:`nonphysical_extremes`), the worst value with its MTU and time.
    """
    lo, hi = fibre_length_domain(curves)
    lines = []
    for kind, per_mtu in counts.items():
        if not per_mtu or kind in skip:
            continue
        ranked = sorted(per_mtu.items(), key=lambda kv: (-kv[1], kv[0]))
        shown = ", ".join(f"{m} {c}/{n_frames}" for m, c in ranked[:worst])
        more = f", +{len(ranked) - worst} more" if len(ranked) > worst else ""
        what = KINDS[kind] + (f" [{lo:g}, {hi:g}]" if kind == "fibre_length_outside_domain" else "")
        extreme = ""
        if extremes and kind in extremes and kind in _EXTREME_TEXT:
            value, mtu, t = extremes[kind]
            word, fmt = _EXTREME_TEXT[kind]
            extreme = f"; {word} {fmt.format(value)} ({mtu} at {t:g} s)"
        lines.append(f"{trial}: {what} on {sum(per_mtu.values())} MTU-frames in {len(per_mtu)} MTUs "
                     f"(worst: {shown}{more}){extreme}")
    return lines
