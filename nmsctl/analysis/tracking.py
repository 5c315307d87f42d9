"""Following motor units across recordings by the shape of their MUAPs over the grid.

Two decompositions of the same muscle (sessions, trials, or overlapping grids) find some of the
same motor units, but their discharges cannot be compared (different recordings). What stays is
the unit's action potential over the grid. The similarity of two units is the largest
normalised cross-correlation of their grid MUAPs over a time lag and a spatial shift of the
grid (a grid placed up to ``max_shift`` electrodes elsewhere, the idea of openhdemg's
``tracking``, which correlates spike-triggered averages in two dimensions):

    sim(a, b) = max over (dr, dc, tau) of
        sum_{overlap, t} a[r, c, t] b[r + dr, c + dc, t + tau]
        / sqrt(sum_{overlap, t} a[r, c, t]^2 * sum_{overlap, t} b[r + dr, c + dc, t]^2)

where the sums run over the electrodes present in both grids after the shift (``overlap``)
and over the whole template window; the energies do not depend on the lag, so a lag that
pushes part of a MUAP out of the window lowers the similarity (never inflates it). Templates
are compared after a single differential along the fibres (the default, as openhdemg's
``derivation="sd"``), which removes what all electrodes share and sharpens the spatial
pattern. A grid is placed once per session, so by default one displacement is searched for all
units of two recordings (the shift whose one-to-one assignment has the largest total
similarity), not one per pair: in a grid one electrode away, a unit's MUAP looks like the one
its neighbour had, and a per-pair shift matches the two. Units are then paired one to one (the
assignment of largest total similarity among pairs at or above the threshold).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["grid_templates", "muap_similarity", "similarity_matrix", "match_by_similarity", "TrackedPair",
           "track_units", "DERIVATIONS"]

DERIVATIONS = ("monopolar", "sd", "dd")


def grid_templates(templates, layout, *, derivation: str = "sd", fibre_axis: str = "rows") -> np.ndarray:
    """MUAP templates arranged on the grid, optionally differentiated along the fibres.

    Parameters
    ----------
    templates : array_like, shape (n_units, n_channels, n_samples)
        Spike-triggered MUAPs per channel (NaN for channels left out).
    layout : array_like of int, shape (rows, columns)
        Channel index at every electrode position, -1 where there is none.
    derivation : {"monopolar", "sd", "dd"}
        Monopolar, single or double differential between neighbouring electrodes along
        ``fibre_axis``.
    fibre_axis : {"rows", "columns"}
        The grid axis the fibres run along (the row index of a 13 x 5 grid by default).

    Returns
    -------
    ndarray, float64, shape (n_units, rows', columns', n_samples)
        NaN where an electrode (or a differential's partner) is missing.
    """
    if derivation not in DERIVATIONS:
        raise ValueError(f"derivation must be one of {', '.join(DERIVATIONS)}, not {derivation!r}")
    if fibre_axis not in ("rows", "columns"):
        raise ValueError(f"fibre_axis must be 'rows' or 'columns', not {fibre_axis!r}")
    t = np.asarray(templates, dtype=np.float64)
    lay = np.asarray(layout, dtype=np.int64)
    n_units, n_ch, n_t = t.shape
    g = np.full((n_units, lay.shape[0], lay.shape[1], n_t), np.nan)
    ok = (lay >= 0) & (lay < n_ch)
    rr, cc = np.nonzero(ok)
    g[:, rr, cc, :] = t[:, lay[rr, cc], :]
    axis = 1 if fibre_axis == "rows" else 2
    for _ in range({"monopolar": 0, "sd": 1, "dd": 2}[derivation]):
        g = np.diff(g, axis=axis)
    return g


def _shifted_overlap(a, b, dr, dc):
    """Views of ``a`` and ``b`` (rows, columns, time) over electrodes (r, c) of a and
    (r + dr, c + dc) of b, both inside their grids.
    """
    R, C = a.shape[:2]
    ra0, ra1 = max(0, -dr), min(R, b.shape[0] - dr)
    ca0, ca1 = max(0, -dc), min(C, b.shape[1] - dc)
    if ra1 <= ra0 or ca1 <= ca0:
        return None, None
    return a[ra0:ra1, ca0:ca1], b[ra0 + dr:ra1 + dr, ca0 + dc:ca1 + dc]


def _shift_similarities(a, b, max_shift, max_lag):
    """{(dr, dc): (similarity, lag)} of two grid MUAPs for every shift (see the module docstring)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape[2] != b.shape[2]:
        raise ValueError(f"templates of {a.shape[2]} and {b.shape[2]} samples: compare templates of equal length")
    # the similarity does not depend on either template's scale: bring both to a peak of 1 first,
    # so that the energies cannot overflow (templates of 1e200 V) or underflow
    peaks = [np.nanmax(np.abs(x)) if np.isfinite(x).any() else 0.0 for x in (a, b)]
    if not all(np.isfinite(pk) and pk > 0 for pk in peaks):
        span = range(-max_shift, max_shift + 1)
        return {(dr, dc): (0.0, 0) for dr in span for dc in span}
    a, b = a / peaks[0], b / peaks[1]
    n_t = a.shape[2]
    max_lag = int(min(max_lag, n_t - 1))
    nfft = 1 << int(np.ceil(np.log2(2 * n_t - 1)))
    lags = np.arange(-max_lag, max_lag + 1)
    out = {}
    for dr in range(-max_shift, max_shift + 1):
        for dc in range(-max_shift, max_shift + 1):
            out[dr, dc] = (0.0, 0)
            oa, ob = _shifted_overlap(a, b, dr, dc)
            if oa is None:
                continue
            both = np.isfinite(oa).all(axis=2) & np.isfinite(ob).all(axis=2)
            if not both.any():
                continue
            xa = oa[both]  # (n_electrodes, n_t)
            xb = ob[both]
            xa = xa - xa.mean(axis=1, keepdims=True)
            xb = xb - xb.mean(axis=1, keepdims=True)
            den = np.sqrt(np.sum(xa * xa) * np.sum(xb * xb))
            if den <= 0:
                continue
            # sum over electrodes of the cross-correlation at every lag
            fa = np.fft.rfft(xa, nfft, axis=1)
            fb = np.fft.rfft(xb, nfft, axis=1)
            cc = np.fft.irfft(np.sum(np.conj(fa) * fb, axis=0), nfft)
            vals = cc[lags % nfft] / den
            k = int(np.argmax(vals))
            out[dr, dc] = (float(vals[k]), int(lags[k]))
    return out


def muap_similarity(a, b, *, max_shift: int = 1, max_lag: int = 20):
    """Similarity of two grid MUAPs (see the module docstring).

    Parameters
    ----------
    a, b : ndarray, shape (rows, columns, n_samples)
        Grid MUAPs (:func:`grid_templates` of one unit each); NaN where no electrode. The grids
        may differ in size; sample counts must agree.
    max_shift : int
        Largest spatial shift searched, in electrodes, along each grid axis.
    max_lag : int
        Largest time lag searched, in samples.

    Returns
    -------
    similarity : float
        In [-1, 1]; 0 when no shift leaves a common electrode.
    lag : int
        Samples by which ``b`` is later than ``a`` at the maximum.
    shift : (int, int)
        (rows, columns) by which the grid of ``b`` is displaced relative to that of ``a``:
        electrode (r, c) of ``a`` lines up with (r + dr, c + dc) of ``b``.
    """
    best = (0.0, 0, (0, 0))
    for shift, (v, lag) in _shift_similarities(a, b, max_shift, max_lag).items():
        if v > best[0]:
            best = (v, lag, shift)
    return best


def similarity_matrix(A, B, *, max_shift: int = 1, max_lag: int = 20, common_shift: bool = True):
    """:func:`muap_similarity` of every unit of ``A`` with every unit of ``B``.

    With ``common_shift`` (default) the two grids are taken to be displaced by one shift for
    all units (a grid placed once per session): the shift kept is the one whose one-to-one
    assignment has the largest total similarity, and every pair's similarity is taken at that
    shift. Without it each pair gets its own best shift (as openhdemg's ``tracking``), which
    lets a unit match a neighbour whose MUAP is the same shape one electrode away.

    Returns
    -------
    sim : ndarray, shape (len(A), len(B))
    lag : ndarray of int, same shape
    shift : ndarray of int, shape (len(A), len(B), 2)
    """
    from scipy.optimize import linear_sum_assignment

    shifts = [(dr, dc) for dr in range(-max_shift, max_shift + 1) for dc in range(-max_shift, max_shift + 1)]
    S = np.zeros((len(shifts), len(A), len(B)))
    L = np.zeros((len(shifts), len(A), len(B)), dtype=np.int64)
    for i, a in enumerate(A):
        for j, b in enumerate(B):
            per = _shift_similarities(a, b, max_shift, max_lag)
            for k, sh in enumerate(shifts):
                S[k, i, j], L[k, i, j] = per[sh]
    if S.shape[1] == 0 or S.shape[2] == 0:
        return S[0] if len(S) else np.zeros((len(A), len(B))), L[0], np.zeros((len(A), len(B), 2), dtype=np.int64)
    if common_shift:
        totals = []
        for k in range(len(shifts)):
            r, c = linear_sum_assignment(-S[k])
            totals.append(float(S[k][r, c].sum()))
        # ties (e.g. no overlap at all) keep the smallest displacement
        k = max(range(len(shifts)), key=lambda q: (round(totals[q], 12), -abs(shifts[q][0]) - abs(shifts[q][1])))
        sim, lag = S[k], L[k]
        shift = np.broadcast_to(np.array(shifts[k], dtype=np.int64), (len(A), len(B), 2)).copy()
        return sim, lag, shift
    k = np.argmax(S, axis=0)
    ii, jj = np.indices(k.shape)
    shift = np.array(shifts, dtype=np.int64)[k]
    return S[k, ii, jj], L[k, ii, jj], shift


def match_by_similarity(sim, threshold: float):
    """One-to-one pairs of largest total similarity among the entries at or above ``threshold``.

    Returns
    -------
    list of (int, int)
        (row, column) pairs, sorted by row.
    """
    from scipy.optimize import linear_sum_assignment

    sim = np.asarray(sim, dtype=np.float64)
    if sim.size == 0:
        return []
    ok = sim >= threshold
    # pairs below the threshold are forbidden: a large cost keeps them out of the assignment
    cost = np.where(ok, -sim, 1e6)
    rows, cols = linear_sum_assignment(cost)
    return sorted((int(r), int(c)) for r, c in zip(rows, cols) if ok[r, c])


@dataclass(frozen=True)
class TrackedPair:
    """A unit of recording ``a`` matched with one of recording ``b``."""

    a: int
    unit_a: int
    b: int
    unit_b: int
    similarity: float
    lag_samples: int
    shift_rows: int
    shift_columns: int


def track_units(grid_sets, *, threshold: float = 0.8, max_shift: int = 1, max_lag: int = 20,
                common_shift: bool = True):
    """Match the units of every pair of recordings.

    Parameters
    ----------
    grid_sets : sequence of ndarray, each (n_units, rows, columns, n_samples)
        :func:`grid_templates` of each recording.
    threshold, max_shift, max_lag, common_shift
        See :func:`match_by_similarity` and :func:`similarity_matrix`.

    Returns
    -------
    pairs : list of TrackedPair
        For every pair of recordings (a < b), its matched units.
    matrices : dict of (int, int) -> ndarray
        The full similarity matrix of every pair of recordings.
    """
    pairs, mats = [], {}
    for ia in range(len(grid_sets)):
        for ib in range(ia + 1, len(grid_sets)):
            sim, lag, shift = similarity_matrix(grid_sets[ia], grid_sets[ib], max_shift=max_shift, max_lag=max_lag,
                                                common_shift=common_shift)
            mats[ia, ib] = sim
            for i, j in match_by_similarity(sim, threshold):
                pairs.append(TrackedPair(ia, i, ib, j, float(sim[i, j]), int(lag[i, j]), int(shift[i, j, 0]),
                                         int(shift[i, j, 1])))
    return pairs, mats
