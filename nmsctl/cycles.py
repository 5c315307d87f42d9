"""Gait cycles from a joint angle, and time-normalisation over cycles (pure functions).

A cycle is detected from the knee (or any flexing joint) angle: its largest excursion from the
median is swing flexion; the end of the knee extension that follows each swing peak (the first
frame within 10 % of the post-swing minimum: terminal swing, about foot strike) starts a cycle. The period is estimated first from the autocorrelation,
so peaks closer than 70 % of it are not taken as new cycles.
"""
from __future__ import annotations

import numpy as np

__all__ = ["estimate_period", "detect_cycles", "cycles_from_events", "find_cycles", "frame_cycles",
           "normalise_cycles"]


def estimate_period(time, x, min_period=0.5, max_period=3.0):
    """Dominant period (s) of a quasi-periodic signal from its autocorrelation, or NaN.

    Parameters
    ----------
    time, x : ndarray, shape (n,)
        Uniformly sampled signal.
    min_period, max_period : float
        Search range (s).
    """
    time, x = np.asarray(time, float), np.asarray(x, float)
    ok = np.isfinite(x)
    if ok.sum() < 8:
        return float("nan")
    dt = float(np.median(np.diff(time)))
    y = np.where(ok, x - np.nanmean(x), 0.0)
    n = y.size
    f = np.fft.rfft(y, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    if ac[0] <= 0:
        return float("nan")
    ac = ac / ac[0]
    lo, hi = int(np.ceil(min_period / dt)), min(int(max_period / dt), n // 2)
    if hi <= lo + 2:
        return float("nan")
    k = lo + int(np.argmax(ac[lo:hi]))
    return k * dt if ac[k] > 0.2 else float("nan")


def detect_cycles(time, angle, *, min_period=0.5, max_period=3.0):
    """Cycle start/end times from a flexing joint's angle.

    Parameters
    ----------
    time, angle : ndarray, shape (n,)
        Angle in any unit and either sign convention (flexion positive or negative).

    Returns
    -------
    ndarray, shape (n_cycles, 2)
        Start and end time of each complete cycle (empty when no periodicity is found).
    """
    from scipy.signal import find_peaks

    time, angle = np.asarray(time, float), np.asarray(angle, float)
    period = estimate_period(time, angle, min_period, max_period)
    if not np.isfinite(period):
        return np.zeros((0, 2))
    dt = float(np.median(np.diff(time)))
    med = np.nanmedian(angle)
    # swing flexion is the largest excursion from the median, whichever the sign convention
    s = 1.0 if np.nanmax(angle) - med >= med - np.nanmin(angle) else -1.0
    y = s * (np.nan_to_num(angle, nan=med) - med)
    peaks, _ = find_peaks(y, distance=max(1, int(0.7 * period / dt)), prominence=0.3 * np.ptp(y))
    starts = []
    w = int(0.45 * period / dt)
    for p in peaks:
        seg = y[p:p + w]
        if seg.size == w:
            # end of the extension after swing: the first frame within 10 % of the way from the
            # post-swing minimum (the minimum itself is flat and noise would move it)
            mn = seg.min()
            starts.append(p + int(np.argmax(seg <= mn + 0.1 * (seg[0] - mn))))
    starts = np.asarray(starts, dtype=int)
    if starts.size < 2:
        return np.zeros((0, 2))
    t0, t1 = time[starts[:-1]], time[starts[1:]]
    d = t1 - t0
    keep = (d > 0.7 * period) & (d < 1.3 * period)
    return np.column_stack([t0[keep], t1[keep]])


def cycles_from_events(events, time):
    """Cycles between consecutive event times (e.g. foot strikes) inside ``time``'s span."""
    ev = np.sort(np.asarray(events, float))
    ev = ev[(ev >= time[0]) & (ev <= time[-1])]
    return np.column_stack([ev[:-1], ev[1:]]) if ev.size >= 2 else np.zeros((0, 2))


def find_cycles(time, angles, dof_names, events=None):
    """A trial's complete cycles, the way ``nmsctl report`` finds them.

    ``events`` (cycle start times, s: a setup's ``<cycleStarts>`` or ``report --events``) win;
    otherwise cycles are detected (:func:`detect_cycles`) from the first knee DOF's angle, then
    from the other DOFs in order, the first DOF giving at least two cycles.

    Parameters
    ----------
    time : ndarray, shape (n,)
    angles : ndarray, shape (n, n_dofs), or None
        Joint angles (None: only ``events`` can give cycles).
    dof_names : list of str
    events : sequence of float, optional

    Returns
    -------
    cycles : ndarray, shape (c, 2)
        Start and end time of each complete cycle (empty when none).
    how : str
        How they were found (for reports and error messages).
    """
    t = np.asarray(time, float)
    if events is not None:
        c = cycles_from_events(events, t)
        inside = int(np.count_nonzero((np.asarray(events, float) >= t[0]) & (np.asarray(events, float) <= t[-1])))
        outside = len(events) - inside
        return c, (f"cycles between the {inside} given cycle start times inside the trial"
                   + (f" ({outside} outside it ignored)" if outside else ""))
    if angles is None:
        return np.zeros((0, 2)), "no joint angles in the results: no cycles"
    ang = np.asarray(angles, float)
    order = sorted(range(len(dof_names)), key=lambda k: ("knee" not in dof_names[k].lower(), k))
    for k in order:
        if np.all(np.isnan(ang[:, k])):
            continue
        c = detect_cycles(t, ang[:, k])
        if len(c) >= 2:
            return c, (f"cycles detected from {dof_names[k]}: each starts where the extension after swing flexion "
                       "ends (within 10 % of its minimum: terminal swing, about foot strike)")
    return np.zeros((0, 2)), "no periodic joint angle: no cycles"


def frame_cycles(time, cycles):
    """Index of the cycle each frame belongs to, -1 outside every cycle.

    A cycle holds the frames ``start <= t < end`` (consecutive cycles share a boundary time; the
    frame at it starts the next cycle). Frames before the first start, after the last end, or in
    a gap between non-consecutive cycles get -1.

    Parameters
    ----------
    time : ndarray, shape (n,)
    cycles : ndarray, shape (c, 2)

    Returns
    -------
    ndarray of int, shape (n,)
    """
    t = np.asarray(time, float)
    c = np.asarray(cycles, float).reshape(-1, 2)
    k = np.searchsorted(c[:, 0], t, side="right") - 1  # last cycle starting at or before t
    inside = (k >= 0) & (t < c[np.clip(k, 0, None), 1]) if len(c) else np.zeros(t.shape, bool)
    return np.where(inside, k, -1)


def normalise_cycles(time, values, cycles, n_points=101):
    """Resample every cycle onto 0-100 % of the cycle.

    Parameters
    ----------
    time : ndarray, shape (n,)
    values : ndarray, shape (n,) or (n, k)
    cycles : ndarray, shape (c, 2)
    n_points : int

    Returns
    -------
    ndarray, shape (c, n_points) or (c, n_points, k)
    """
    values = np.asarray(values, float)
    flat = values.reshape(values.shape[0], -1)
    out = np.empty((len(cycles), n_points, flat.shape[1]))
    u = np.linspace(0.0, 1.0, n_points)
    for i, (a, b) in enumerate(cycles):
        tq = a + u * (b - a)
        for j in range(flat.shape[1]):
            out[i, :, j] = np.interp(tq, time, flat[:, j])
    return out.reshape((len(cycles), n_points) + values.shape[1:])
