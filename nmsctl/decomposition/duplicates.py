"""Duplicate motor units: the same discharges found by two filters, usually at a constant lag."""
from __future__ import annotations

import numpy as np

from nmsctl.decomposition.agreement import rate_of_agreement

__all__ = ["is_duplicate", "remove_duplicates", "duplicates_between_grids", "duplicates_by_muscle", "pool_units"]


def is_duplicate(a, b, *, tolerance: int, max_lag: int, threshold: float = 0.3) -> bool:
    """True when trains ``a`` and ``b`` agree at ``threshold`` or more at some lag."""
    return rate_of_agreement(a, b, tolerance=tolerance, max_lag=max_lag).roa >= threshold


def remove_duplicates(trains, quality, *, tolerance: int, max_lag: int, threshold: float = 0.3):
    """Indices of the trains to keep: of every group of duplicates, the one of best quality.

    Parameters
    ----------
    trains : sequence of array_like of int
    quality : sequence of float
        Higher is better (e.g. SIL); ties keep the earlier train.
    tolerance, max_lag : int
        In samples, for :func:`~nmsctl.decomposition.agreement.rate_of_agreement`.
    threshold : float
        RoA at or above which two trains are the same unit (0.3 as in Negro et al. 2016).

    Returns
    -------
    list of int, sorted
    """
    order = sorted(range(len(trains)), key=lambda i: (-float(quality[i]), i))
    kept: list[int] = []
    for i in order:
        if not any(is_duplicate(trains[k], trains[i], tolerance=tolerance, max_lag=max_lag,
                                threshold=threshold) for k in kept):
            kept.append(i)
    return sorted(kept)


def _within(train, lo, hi):
    x = np.asarray(train)
    return x[(x >= lo) & (x < hi)]


def duplicates_between_grids(trains, quality, *, tolerance: int, max_lag: int, threshold: float = 0.3,
                             spans=None):
    """Units that two or more grids of one muscle both found: which unit each one repeats.

    A motor unit under two grids over the same muscle (or two overlapping grids) is decoded from
    both. Summed into the muscle's cumulative spike train it would count twice, so of every such
    group the unit of best quality is kept and the others are marked as its duplicates. Units of
    the same grid are never compared here: each grid's decomposition removed its own duplicates.

    Parameters
    ----------
    trains : sequence (grids) of sequence (units) of array_like of int
        Discharges on one time base (file samples) for every grid of the muscle.
    quality : sequence (grids) of sequence (units) of float
        Higher is better (e.g. SIL); non-finite values rank last; ties keep the earlier grid and unit.
    tolerance, max_lag : int
        In samples, for :func:`~nmsctl.decomposition.agreement.rate_of_agreement`.
    threshold : float
        RoA at or above which two trains are the same unit.
    spans : sequence (grids) of (int, int), optional
        Samples each grid recorded (start, end exclusive; e.g. different ``<timeRange>``). Two
        grids' units are compared over the span both recorded (never when they share none), so
        that a unit is not missed because one grid saw only part of the record. Default: all.

    Returns
    -------
    list (grids) of list (units) of tuple or None
        ``(grid, unit)`` of the kept unit a unit duplicates, None for a kept unit.
    """
    def rank(gk):
        q = float(quality[gk[0]][gk[1]])
        return (-q if q == q and abs(q) != float("inf") else float("inf"), gk)

    order = sorted(((g, k) for g, units in enumerate(trains) for k in range(len(units))), key=rank)
    marks = [[None] * len(units) for units in trains]
    kept: list[tuple[int, int]] = []
    for g, k in order:
        for g2, k2 in kept:
            if g2 == g:
                continue
            a, b = trains[g2][k2], trains[g][k]
            if spans is not None:
                lo, hi = max(spans[g][0], spans[g2][0]), min(spans[g][1], spans[g2][1])
                if hi <= lo:
                    continue
                a, b = _within(a, lo, hi), _within(b, lo, hi)
            if is_duplicate(a, b, tolerance=tolerance, max_lag=max_lag, threshold=threshold):
                marks[g][k] = (g2, k2)
                break
        else:
            kept.append((g, k))
    return marks


def duplicates_by_muscle(muscles, fs, trains, quality, parameters=None, spans=None):
    """:func:`duplicates_between_grids` for every muscle that two or more grids cover.

    Parameters
    ----------
    muscles : sequence of str
        Muscle of each grid.
    fs : sequence of float
        Sampling rate of each grid [Hz].
    trains, quality : sequence (grids) of sequence (units)
        As in :func:`duplicates_between_grids` (file samples; e.g. SIL).
    parameters : sequence of dict or None, optional
        Each grid's decomposition parameters: the muscle's first grid gives the duplicate test
        (``duplicate_tolerance_s``, ``duplicate_max_lag_s``, ``duplicate_roa``; the decomposer's
        defaults where missing).
    spans : sequence of (int, int), optional
        Samples each grid recorded (start, end exclusive), as in :func:`duplicates_between_grids`.

    Returns
    -------
    marks : list (grids) of list (units) of tuple or None
        ``(grid, unit)`` (indices into the inputs) of the unit that a unit repeats, else None.
    unchecked : list of str
        Muscles whose grids have different sampling rates, which are not compared.
    """
    from nmsctl.decomposition.agreement import tolerance_samples
    from nmsctl.specs import DECOMPOSER_DEFAULTS

    marks = [[None] * len(t) for t in trains]
    unchecked = []
    for muscle in dict.fromkeys(muscles):
        idx = [g for g, m in enumerate(muscles) if m == muscle]
        if len(idx) < 2:
            continue
        if len({float(fs[g]) for g in idx}) > 1:
            unchecked.append(muscle)
            continue
        p = {**DECOMPOSER_DEFAULTS, **((parameters or [None] * len(muscles))[idx[0]] or {})}
        rate = float(fs[idx[0]])
        local = duplicates_between_grids([trains[g] for g in idx], [quality[g] for g in idx],
                                         tolerance=max(1, tolerance_samples(float(p["duplicate_tolerance_s"]), rate)),
                                         max_lag=int(round(float(p["duplicate_max_lag_s"]) * rate)),
                                         threshold=float(p["duplicate_roa"]),
                                         spans=None if spans is None else [spans[g] for g in idx])
        for j, g in enumerate(idx):
            marks[g] = [None if mk is None else (idx[mk[0]], mk[1]) for mk in local[j]]
    return marks, unchecked


def pool_units(trains, marks, spans):
    """The units of grids pooled, each unit that two grids found once.

    A kept unit's train gains the discharges of the units marked as its duplicates that fall
    outside the span its own grid recorded (there only the other grid saw the unit), so a unit is
    neither counted twice where both grids recorded nor lost where only one did.

    Parameters
    ----------
    trains : sequence (grids) of sequence (units) of array_like of int
        Discharges on one time base.
    marks : list (grids) of list (units) of tuple or None
        As returned by :func:`duplicates_between_grids` (or :func:`duplicates_by_muscle`).
    spans : sequence (grids) of (int, int)
        Samples each grid recorded (start, end exclusive).

    Returns
    -------
    list of ((int, int), ndarray)
        ``(grid, unit)`` and the sorted discharges of every kept unit, in grid then unit order.
    """
    extra: dict = {}
    for g, units in enumerate(trains):
        for k, x in enumerate(units):
            mk = marks[g][k] if marks and marks[g] else None
            if mk is not None:
                lo, hi = spans[mk[0]]
                x = np.asarray(x)
                extra.setdefault(tuple(mk), []).append(x[(x < lo) | (x >= hi)])
    out = []
    for g, units in enumerate(trains):
        for k, x in enumerate(units):
            if marks and marks[g] and marks[g][k] is not None:
                continue
            x = np.asarray(x)
            if (g, k) in extra:
                x = np.unique(np.concatenate([x, *extra[(g, k)]]))
            out.append(((g, k), x))
    return out
