"""Cumulative spike trains per muscle from the decomposed grids (what ``cst.sto`` holds).

Grids of the same muscle are summed, a unit that several of them found (``duplicate_of``)
counted once: where only the marked copy's grid recorded, its discharges count
(:func:`~nmsctl.decomposition.duplicates.pool_units`). Grids cropped differently share one time
axis, from the earliest start to the latest end, zero where a grid has no data.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nmsctl.decomposition.duplicates import pool_units
from nmsctl.excitation import cumulative_spike_train

__all__ = ["CstTable", "muscle_csts"]


@dataclass
class CstTable:
    """Cumulative spike trains of some muscles on one time axis.

    Attributes
    ----------
    fs : float
        Sampling rate (Hz) of the EMG the grids came from.
    start_sample : int
        First file sample of the table.
    values : ndarray, shape (n_samples, n_muscles)
        Discharges per sample and muscle.
    muscles : list of str
    single_file : bool
        True when every grid shares one sampling rate, so all muscles are one table (``cst.sto``);
        False: one table per muscle (``cst_<muscle>.sto``).
    """

    fs: float
    start_sample: int
    values: np.ndarray
    muscles: list
    single_file: bool


def _table(grids) -> tuple[int, np.ndarray, list]:
    start = min(g.start_sample for g in grids)
    end = max(g.start_sample + g.n_samples for g in grids)
    muscles = list(dict.fromkeys(g.muscle for g in grids))
    cols = []
    for m in muscles:
        # a unit that two grids of the muscle both found counts once (see duplicate_of); outside
        # the span of the kept copy's grid, the other copy's discharges are the unit's only record
        gm = [g for g in grids if g.muscle == m]
        index = {g.name: i for i, g in enumerate(gm)}
        marks = [[None if not g.duplicate_of or g.duplicate_of[k] is None
                  else (index[g.duplicate_of[k][0]], g.duplicate_of[k][1]) for k in range(len(g.units))] for g in gm]
        pooled = pool_units([[u.discharges + g.start_sample for u in g.units] for g in gm], marks,
                            [(g.start_sample, g.start_sample + g.n_samples) for g in gm])
        cols.append(cumulative_spike_train([x - start for _, x in pooled], end - start)[:, 0])
    return start, np.column_stack(cols), muscles


def muscle_csts(grids) -> list[CstTable]:
    """The cumulative spike train of every muscle of ``grids`` (``GridDecomposition`` s).

    Returns
    -------
    list of CstTable
        One table of every muscle when the grids share one sampling rate, else one per muscle.

    Raises
    ------
    ValueError
        When the grids of one muscle differ in sampling rate.
    """
    grids = list(grids)
    if not grids:
        return []
    if len({g.fs for g in grids}) == 1:
        start, values, muscles = _table(grids)
        return [CstTable(grids[0].fs, start, values, muscles, True)]
    out = []
    for m in dict.fromkeys(g.muscle for g in grids):
        gs = [g for g in grids if g.muscle == m]
        if len({g.fs for g in gs}) > 1:
            raise ValueError(f"grids of muscle {m!r} have different sampling rates")
        start, values, muscles = _table(gs)
        out.append(CstTable(gs[0].fs, start, values, muscles, False))
    return out
