"""Duplicate motor units: the same discharges found by two filters, usually at a constant lag."""
from __future__ import annotations


from nmsctl.decomposition.agreement import rate_of_agreement

__all__ = ["is_duplicate", "remove_duplicates"]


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
