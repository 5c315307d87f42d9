"""The units of each muscle over all its grids, each unit two grids found counted once.

The analyses (coherence, synergies, twitches) pool a muscle's grids with :func:`pool_by_muscle`,
with the decomposer's own duplicate test, as ``nmsctl decompose`` marks the copies.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nmsctl.decomposition.duplicates import duplicates_by_muscle, pool_units
from nmsctl.errors import DataFileError, Issue

__all__ = ["MusclePool", "pool_by_muscle"]


@dataclass(eq=False)
class MusclePool:
    """The units of one muscle over all its grids, each unit that two grids found counted once.

    Attributes
    ----------
    muscle : str
    fs : float
    start_sample, end_sample : int
        File samples that every grid of the muscle recorded (end exclusive; equal when the grids
        share no span).
    discharges : list of ndarray
        File samples per unit (a unit two grids found: the kept copy's, plus the other copy's
        outside the span of the kept copy's grid).
    origins : list of (str, int)
        Grid name and unit index of each unit.
    n_duplicates : int
        Units left out because another grid of the muscle found them too.
    """

    muscle: str
    fs: float
    start_sample: int
    end_sample: int
    discharges: list
    origins: list
    n_duplicates: int = 0


def pool_by_muscle(sets, path=None) -> list[MusclePool]:
    """:class:`UnitSet` s grouped by muscle (first-seen order), units found on two grids of a
    muscle counted once (:func:`~nmsctl.decomposition.duplicates.duplicates_by_muscle`, with the
    first grid's duplicate test, as ``nmsctl decompose`` marks them). ``path`` (the file the
    sets were read from) is named in errors.

    Raises
    ------
    DataFileError
        If the grids of one muscle have different sampling rates.
    """
    spans = [(s.start_sample, s.start_sample + s.n_samples) for s in sets]
    marks, unchecked = duplicates_by_muscle(
        [s.muscle for s in sets], [s.fs for s in sets], [s.discharges for s in sets],
        [s.sil if s.sil is not None else np.full(len(s.discharges), np.nan) for s in sets],
        [s.extra.get("parameters") or {} for s in sets], spans=spans)
    issues = [Issue(path, None, None, f"the grids of muscle '{m}' have different sampling rates; their units cannot be pooled")
              for m in unchecked]
    pools = []
    for muscle in dict.fromkeys(s.muscle for s in sets):
        idx = [g for g, s in enumerate(sets) if s.muscle == muscle]
        start = max(sets[g].start_sample for g in idx)
        # (empty when the grids recorded different parts of the trial: the analyses that need
        # the units recorded together skip or refuse it, twitches use each unit where it was seen)
        end = max(start, min(sets[g].start_sample + sets[g].n_samples for g in idx))
        # a kept unit's train gains its other copies' discharges where its own grid did not record
        local = {g: j for j, g in enumerate(idx)}
        pooled = pool_units([sets[g].discharges for g in idx],
                            [[None if mk is None else (local[mk[0]], mk[1]) for mk in marks[g]] for g in idx],
                            [spans[g] for g in idx])
        pools.append(MusclePool(muscle, sets[idx[0]].fs, start, end, [x for _, x in pooled],
                                [(sets[idx[j]].name, k) for (j, k), _ in pooled],
                                sum(m is not None for g in idx for m in marks[g])))
    if issues:
        raise DataFileError(issues)
    return pools
