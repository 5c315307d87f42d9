"""Motor-unit properties from discharge times, a force channel and the HD-EMG.

Definitions (per unit; discharges sorted, intervals ``ISI_k = (t_{k+1} - t_k)``, instantaneous
rate ``IDR_k = 1 / ISI_k``):

* ``rate_all_hz``: mean IDR over all intervals (openhdemg's ``DR_all``); with ``max_isi_s``
  only intervals up to that length count (pauses left out).
* ``rate_rec_hz`` / ``rate_derec_hz``: mean IDR of the first / last ``n_rec - 1`` intervals,
  i.e. of the first / last ``n_rec`` discharges (openhdemg's ``DR_rec``/``DR_derec``, n = 4).
* ``rate_plateau_hz``, ``cov_isi_plateau_pct``: intervals whose two discharges both lie in the
  plateau (steady-state) window.
* ``rate_steady_hz``, ``cov_isi_steady_pct``: the same over the intervals of steady firing: the
  plateau's when a plateau is known, otherwise the intervals shorter than ``STEADY_MAX_ISI_S``
  (0.5 s; longer ones are pauses between bursts, as in ``nmsctl decompose``'s ``cov_isi``).
* ``cov_isi_all_pct``: 100 * sd(ISI) / mean(ISI), sample standard deviation (ddof = 1), as
  openhdemg's ``COVisi``.
* ``rt_abs`` / ``dert_abs``: the force channel at the first / last discharge (mean over
  ``n_firings`` discharges), in the channel's unit; ``rt_pct_max`` / ``dert_pct_max`` the same
  as a percentage of ``mvc`` (default: the channel's maximum in the record).
* MUAPs: spike-triggered averages of the (band-passed) EMG per channel; ``p2p_max_uv`` is the
  largest peak-to-peak amplitude, at ``peak_row``/``peak_column`` of the grid (0-based) and
  channel ``peak_channel``; ``centroid_row_mm``/``centroid_column_mm`` the centre of the
  channels above half that amplitude, weighted by their amplitude above it.
* Conduction velocity: multichannel maximum-likelihood delay (Farina & Merletti 2000,
  "Comparison of algorithms for estimation of EMG variables during voluntary isometric
  contractions", J Electromyogr Kinesiol 10:337) between consecutive double-differential
  MUAPs along the fibre direction, in the grid column with the largest double-differential
  amplitude, over the longest run of at least three channels that propagate (consecutive
  channels correlated >= ``min_corr`` with delays of one sign, 2-10 m/s); ``cv_m_s`` is
  IED / delay.

Times (``first_s``, ``last_s``, ``plateau_start_s``, ``plateau_end_s``) are on the file's time
base: ``(sample + start_sample) / fs``, with the discharges, force, EMG and sources counted from
the record's first sample and ``start_sample`` the file sample of that first sample (as
``discharges.csv`` and ``cst.sto`` of ``nmsctl decompose``).

``missing`` says, per unit, why a value is empty (e.g. ``rt_*, dert_*: no force channel``);
``flags`` names the criteria of :data:`FLAG_CRITERIA` a unit fails (see :func:`unit_flags`).

Everything is vectorised over time; the loops are over units and channels only.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.signal import butter, sosfiltfilt

__all__ = ["FLAG_CRITERIA", "STEADY_MAX_ISI_S", "unit_flags", "discharge_properties", "spike_triggered_average",
           "muap_properties", "double_differential",
           "conduction_velocity", "plateau_from_force", "unit_properties", "bandpass_emg", "source_lag",
           "centroid_silhouette", "mle_delay"]


def _as_units(discharges):
    return [np.sort(np.asarray(d, dtype=np.int64)) for d in discharges]


def plateau_from_force(force, fs: float, *, fraction: float = 0.9, smooth_s: float = 0.5):
    """The steady-state window of a contraction: the longest run where the (moving-average
    smoothed) force is at least ``fraction`` of its maximum.

    Parameters
    ----------
    force : array_like, shape (n_samples,)
    fs : float
    fraction : float
        Of the smoothed maximum, in (0, 1).
    smooth_s : float
        Moving-average length (s) before thresholding (so noise does not split the plateau).

    Returns
    -------
    (start, end) : tuple of int
        First and last sample (inclusive) of the plateau.
    """
    f = np.asarray(force, dtype=np.float64)
    n = max(1, int(round(smooth_s * fs)))
    s = np.convolve(f, np.ones(n) / n, mode="same") if n > 1 else f
    above = s >= fraction * np.max(s)
    # runs of True: edges of the boolean signal
    d = np.diff(np.concatenate([[0], above.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


#: Intervals of steady firing when no plateau is known: shorter than this (s); longer ones are
#: pauses between bursts (the same bound as ``nmsctl decompose``'s ``cov_isi``/``mean_rate_hz``).
STEADY_MAX_ISI_S = 0.5

#: Criteria of an implausible unit: flag name -> (column, test, threshold, why). A flag is raised
#: only where the value exists (a missing value flags nothing; ``missing`` says why it is missing).
FLAG_CRITERIA = {
    "few_discharges": ("n_discharges", "<", 30,
                       "fewer than 30 discharges: rates and variability of fewer than 30 intervals are "
                       "imprecise (standard error of the CoV ~ CoV / sqrt(2 (n - 1)) > 13 % of it)"),
    "irregular": ("cov_isi_steady_pct", ">", 50.0,
                  "CoV of the inter-discharge intervals of steady firing above 50 %: steady firing "
                  "varies by 10-30 % (up to ~40 % just above recruitment; Moritz et al. 2005); "
                  "more means missed or spurious discharges (Del Vecchio et al. 2020)"),
    "rate_low": ("rate_steady_hz", "<", 4.0,
                 "mean rate of steady firing below 4 Hz: human motor units do not discharge "
                 "repetitively that slowly (missed discharges)"),
    "rate_high": ("rate_steady_hz", ">", 50.0,
                  "mean rate of steady firing above 50 Hz: beyond the steady rates of voluntary "
                  "contractions (spurious discharges, or two units merged)"),
    "low_sil": ("sil_centroid", "<", 0.9,
                "SIL (Negro et al. 2016's definition, as openhdemg's compute_sil) below their acceptance "
                "threshold of 0.9"),
}


def unit_flags(values) -> list[str]:
    """Names of the :data:`FLAG_CRITERIA` each unit fails, ``";"``-joined (``""`` for none).

    Parameters
    ----------
    values : mapping of str to array_like
        Per-unit columns named as in :data:`FLAG_CRITERIA` (``n_discharges``,
        ``cov_isi_steady_pct``, ``rate_steady_hz``, ``sil_centroid``); an absent column or a NaN
        value raises no flag.

    Returns
    -------
    list of str
        One entry per unit.
    """
    n = len(next(iter(values.values()))) if values else 0
    out = [[] for _ in range(n)]
    for name, (column, op, limit, _) in FLAG_CRITERIA.items():
        if column not in values:
            continue
        v = np.asarray(values[column], dtype=np.float64)
        with np.errstate(invalid="ignore"):
            hit = v < limit if op == "<" else v > limit
        for k in np.flatnonzero(hit & np.isfinite(v)):
            out[k].append(name)
    return [";".join(f) for f in out]


def discharge_properties(discharges, fs: float, *, force=None, mvc=None, plateau=None, n_rec: int = 4,
                         n_firings: int = 1, max_isi_s: float | None = None, start_sample: int = 0):
    """Discharge-rate, variability and threshold properties per unit.

    Parameters
    ----------
    discharges : sequence of 1-D int arrays
        Discharge samples per unit, counted from the record's first sample (that of ``force``).
    fs : float
        Sampling rate (Hz).
    force : array_like, shape (n_samples,), optional
        Force or torque channel sampled with the discharges (thresholds are NaN without it).
    mvc : float, optional
        Value that is 100 % for the relative thresholds; default the maximum of ``force``.
    plateau : (int, int), optional
        First and last sample of the steady state, counted like ``discharges`` (plateau values
        are NaN without it).
    n_rec : int
        Discharges at recruitment / de-recruitment for the rates there (openhdemg: 4).
    n_firings : int
        Discharges averaged for the thresholds (openhdemg: 1).
    max_isi_s : float, optional
        Longer intervals are pauses, left out of ``rate_all_hz`` and ``cov_isi_all_pct``.
    start_sample : int
        File sample of the record's first sample: ``first_s``/``last_s`` are
        ``(sample + start_sample) / fs``, the file's time base.

    Returns
    -------
    dict of str to ndarray, each of shape (n_units,)
        The columns described in the module docstring, plus ``n_discharges``,
        ``first_s``, ``last_s``.
    """
    units = _as_units(discharges)
    n_u = len(units)
    keys = ["n_discharges", "first_s", "last_s", "rate_all_hz", "rate_rec_hz", "rate_derec_hz", "rate_plateau_hz",
            "cov_isi_all_pct", "cov_isi_plateau_pct", "rate_steady_hz", "cov_isi_steady_pct", "rt_abs", "dert_abs",
            "rt_pct_max", "dert_pct_max"]
    out = {k: np.full(n_u, np.nan) for k in keys}
    f = None if force is None else np.asarray(force, dtype=np.float64)
    if f is not None:
        ref = float(np.max(f)) if mvc is None else float(mvc)
    for i, d in enumerate(units):
        out["n_discharges"][i] = len(d)
        if not len(d):
            continue
        out["first_s"][i], out["last_s"][i] = (d[0] + start_sample) / fs, (d[-1] + start_sample) / fs
        isi = np.diff(d) / fs
        use = isi <= max_isi_s if max_isi_s is not None else np.ones(len(isi), bool)
        if use.sum() >= 1:
            out["rate_all_hz"][i] = np.mean(1.0 / isi[use])
        if use.sum() >= 2:
            out["cov_isi_all_pct"][i] = 100.0 * np.std(isi[use], ddof=1) / np.mean(isi[use])
        if len(isi) >= n_rec - 1 and n_rec >= 2:
            out["rate_rec_hz"][i] = np.mean(1.0 / isi[:n_rec - 1])
            out["rate_derec_hz"][i] = np.mean(1.0 / isi[-(n_rec - 1):])
        if plateau is not None:
            a, b = plateau
            steady = (d[:-1] >= a) & (d[1:] <= b)
            if steady.sum() >= 1:
                out["rate_plateau_hz"][i] = np.mean(1.0 / isi[steady])
            if steady.sum() >= 2:
                out["cov_isi_plateau_pct"][i] = 100.0 * np.std(isi[steady], ddof=1) / np.mean(isi[steady])
        else:
            steady = isi < STEADY_MAX_ISI_S
        if steady.sum() >= 1:
            out["rate_steady_hz"][i] = np.mean(1.0 / isi[steady])
        if steady.sum() >= 2:
            out["cov_isi_steady_pct"][i] = 100.0 * np.std(isi[steady], ddof=1) / np.mean(isi[steady])
        if f is not None:
            ok = d[(d >= 0) & (d < len(f))]
            if len(ok):
                out["rt_abs"][i] = float(np.mean(f[ok[:n_firings]]))
                out["dert_abs"][i] = float(np.mean(f[ok[-n_firings:]]))
                out["rt_pct_max"][i] = 100.0 * out["rt_abs"][i] / ref
                out["dert_pct_max"][i] = 100.0 * out["dert_abs"][i] / ref
    return out


def bandpass_emg(emg, fs: float, band=(20.0, 500.0), order: int = 2):
    """Zero-phase Butterworth band-pass of EMG (samples x channels), as before the templates."""
    x = np.asarray(emg, dtype=np.float64)
    hi = min(band[1], 0.45 * fs)
    sos = butter(order, [band[0], hi], btype="band", fs=fs, output="sos")
    return sosfiltfilt(sos, x, axis=0)


def spike_triggered_average(emg, discharges, fs: float, *, half_width_s: float = 0.025):
    """MUAP templates: the EMG averaged around each unit's discharges.

    Parameters
    ----------
    emg : array_like, shape (n_samples, n_channels)
        Usually band-passed (:func:`bandpass_emg`).
    discharges : sequence of 1-D int arrays
    fs : float
    half_width_s : float
        Template from ``-half_width_s`` to ``+half_width_s`` around the discharge.

    Returns
    -------
    templates : ndarray, shape (n_units, n_channels, 2 * half + 1)
        NaN for a unit without a discharge far enough from the record's ends.
    """
    x = np.asarray(emg)
    half = int(round(half_width_s * fs))
    lags = np.arange(-half, half + 1)
    units = _as_units(discharges)
    out = np.full((len(units), x.shape[1], len(lags)), np.nan)
    for k, d in enumerate(units):
        d = d[(d >= half) & (d < x.shape[0] - half)]
        if len(d):
            out[k] = x[d[:, None] + lags[None, :]].mean(axis=0).T  # (n_ch, L)
    return out


def muap_properties(templates, grid, *, channel_mask=None):
    """Peak-to-peak amplitude of MUAP templates and where on the grid it is largest.

    Parameters
    ----------
    templates : ndarray, shape (n_units, n_channels, n_t)
    grid : GridLayout or None
        Without a grid the location columns are NaN.
    channel_mask : array_like of bool, shape (n_channels,), optional
        Channels to use (e.g. without bad channels).

    Returns
    -------
    dict of str to ndarray, shape (n_units,)
        ``p2p_max_uv``, ``p2p_mean_uv``, ``peak_channel`` (0-based), ``peak_row``,
        ``peak_column``, ``centroid_row_mm``, ``centroid_column_mm``.
    """
    T = np.asarray(templates, dtype=np.float64)
    n_u, n_ch = T.shape[:2]
    p2p = np.nanmax(T, axis=2) - np.nanmin(T, axis=2) if T.shape[2] else np.zeros((n_u, n_ch))
    if channel_mask is not None:
        p2p = np.where(np.asarray(channel_mask, bool)[None, :], p2p, np.nan)
    out = {k: np.full(n_u, np.nan) for k in ("p2p_max_uv", "p2p_mean_uv", "peak_channel", "peak_row",
                                             "peak_column", "centroid_row_mm", "centroid_column_mm")}
    pos = grid.positions_mm(n_ch) if grid is not None else np.full((n_ch, 2), np.nan)
    where = {}
    if grid is not None:
        for r in range(grid.rows):
            for c in range(grid.columns):
                if 0 <= grid.layout[r, c] < n_ch:
                    where[int(grid.layout[r, c])] = (r, c)
    for k in range(n_u):
        p = p2p[k]
        if not np.isfinite(p).any():
            continue
        ch = int(np.nanargmax(p))
        out["p2p_max_uv"][k], out["p2p_mean_uv"][k], out["peak_channel"][k] = p[ch], np.nanmean(p), ch
        if ch in where:
            out["peak_row"][k], out["peak_column"][k] = where[ch]
        # centre of the channels above half the maximum (all channels would pull it to the
        # middle of the grid: a MUAP is seen, smaller, everywhere)
        w = np.where(np.isfinite(p) & np.isfinite(pos[:, 0]), np.clip(p - 0.5 * p[ch], 0.0, None), 0.0)
        if w.sum() > 0:
            out["centroid_row_mm"][k] = float(np.sum(w * np.nan_to_num(pos[:, 0])) / w.sum())
            out["centroid_column_mm"][k] = float(np.sum(w * np.nan_to_num(pos[:, 1])) / w.sum())
    return out


def double_differential(template, grid, *, fibre_axis: int = 0):
    """Double-differential signals along the fibre direction, per grid line.

    Parameters
    ----------
    template : ndarray, shape (n_channels, n_t)
        Monopolar MUAP of one unit.
    grid : GridLayout
    fibre_axis : int
        0: fibres along the grid's rows index (down each column of the layout, the long
        direction of a 13 x 5 grid); 1: along each row.

    Returns
    -------
    dd : ndarray, shape (n_lines, n_positions - 2, n_t)
        ``x[p + 2] - 2 x[p + 1] + x[p]``; NaN where an electrode is missing.
    """
    lay = grid.layout if fibre_axis == 0 else grid.layout.T
    n_ch, n_t = template.shape
    mono = np.full(lay.shape + (n_t,), np.nan)
    ok = (lay >= 0) & (lay < n_ch)
    mono[ok] = template[lay[ok]]
    mono = np.moveaxis(mono, 0, 1)  # (lines, positions, n_t)
    return mono[:, 2:] - 2 * mono[:, 1:-1] + mono[:, :-2]


def _xcorr_delay(a, b):
    """Delay of ``b`` after ``a`` in samples (parabolic sub-sample peak) and the normalised
    correlation at the peak.
    """
    a = a - a.mean()
    b = b - b.mean()
    den = np.sqrt(np.sum(a * a) * np.sum(b * b))
    if den <= 0:
        return np.nan, 0.0
    c = np.correlate(b, a, mode="full") / den
    k = int(np.argmax(c))
    lag = k - (len(a) - 1)
    frac = 0.0
    if 0 < k < len(c) - 1:
        y0, y1, y2 = c[k - 1], c[k], c[k + 1]
        denom = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / denom if denom != 0 else 0.0
    return lag + frac, float(c[k])


def mle_delay(signals, initial: float, *, search: float = 0.5):
    """Multichannel maximum-likelihood delay (samples) between consecutive channels.

    Minimises ``e(θ) = Σ_k Σ_f |X_k(f) e^{i2πf kθ} − mean_j X_j(f) e^{i2πf jθ}|²``: every
    channel advanced by its position times θ, against their mean (the signals are assumed to
    be one shape travelling at a constant delay per channel; Farina & Merletti 2000).

    Parameters
    ----------
    signals : ndarray, shape (n_channels, n_t)
    initial : float
        Starting delay (samples), e.g. from cross-correlation of neighbours.
    search : float
        Relative half-width of the bracket around ``initial``.
    """
    x = np.asarray(signals, dtype=np.float64)
    K, n = x.shape
    nfft = 2 * n  # zero padding: the circular shift does not wrap the MUAP around
    X = np.fft.rfft(x, nfft, axis=1)
    f = np.fft.rfftfreq(nfft)  # cycles per sample
    pos = np.arange(K)[:, None]

    def err(theta):
        Y = X * np.exp(2j * np.pi * f[None, :] * pos * theta)
        return float(np.sum(np.abs(Y - Y.mean(axis=0)) ** 2))

    lo, hi = sorted((initial * (1 - search), initial * (1 + search)))
    grid = np.linspace(lo, hi, 41)
    e = [err(t) for t in grid]
    j = int(np.argmin(e))
    a, b = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
    res = minimize_scalar(err, bounds=(a, b), method="bounded", options={"xatol": 1e-4})
    return float(res.x)


def conduction_velocity(template, grid, fs: float, *, fibre_axis: int = 0, min_channels: int = 3,
                        min_corr: float = 0.7, cv_range=(2.0, 10.0)):
    """Conduction velocity of one unit from its monopolar MUAP template.

    See the module docstring for the method. Needs the inter-electrode distance of ``grid``.

    Returns
    -------
    dict
        ``cv_m_s`` (NaN when no propagating run of ``min_channels`` double-differential
        channels exists), ``cv_line`` (grid column, or row with ``fibre_axis=1``),
        ``cv_first`` (first double-differential position of the run), ``cv_channels`` (its
        length), ``cv_corr`` (mean correlation of neighbours in the run), ``cv_direction``
        (+1 towards higher positions).
    """
    nan = {"cv_m_s": np.nan, "cv_line": np.nan, "cv_first": np.nan, "cv_channels": 0, "cv_corr": np.nan,
           "cv_direction": 0}
    if grid is None or not grid.ied_mm or not np.isfinite(template).any():
        return nan
    dd = double_differential(np.asarray(template, np.float64), grid, fibre_axis=fibre_axis)
    finite = np.isfinite(dd).all(axis=2)
    amp = np.where(finite, np.ptp(np.where(np.isfinite(dd), dd, 0.0), axis=2), 0.0)  # (lines, positions)
    ied_m = grid.ied_mm / 1000.0
    dmin, dmax = ied_m / cv_range[1] * fs, ied_m / cv_range[0] * fs  # plausible |delay| in samples
    best = None
    for line in np.argsort(-amp.max(axis=1)):  # strongest line first; next ones if no run found
        sig = dd[line]
        good = finite[line] & (amp[line] > 0.2 * amp[line].max())
        P = len(sig)
        delays = np.full(P - 1, np.nan)
        corrs = np.zeros(P - 1)
        for p in range(P - 1):
            if good[p] and good[p + 1]:
                delays[p], corrs[p] = _xcorr_delay(sig[p], sig[p + 1])
        ok = (corrs >= min_corr) & (np.abs(delays) >= dmin) & (np.abs(delays) <= dmax)
        # longest run of consecutive propagating pairs with one sign
        p = 0
        while p < P - 1:
            if not ok[p]:
                p += 1
                continue
            q = p
            while q + 1 < P - 1 and ok[q + 1] and np.sign(delays[q + 1]) == np.sign(delays[p]):
                q += 1
            n_ch = q - p + 2
            score = (n_ch, float(np.mean(amp[line, p:q + 2])))
            if n_ch >= min_channels and (best is None or score > best[0]):
                best = (score, int(line), p, q)
            p = q + 1
        if best is not None:
            break
    if best is None:
        return nan
    _, line, p, q = best
    sig = dd[line, p:q + 2]
    d0 = float(np.mean(delays_of(sig)))
    theta = mle_delay(sig, d0)
    return {"cv_m_s": float(ied_m * fs / abs(theta)), "cv_line": line, "cv_first": p, "cv_channels": q - p + 2,
            "cv_corr": float(np.mean([_xcorr_delay(sig[k], sig[k + 1])[1] for k in range(len(sig) - 1)])),
            "cv_direction": int(np.sign(theta))}


def delays_of(sig):
    """Cross-correlation delays (samples) between consecutive rows of ``sig``."""
    return [_xcorr_delay(sig[k], sig[k + 1])[0] for k in range(len(sig) - 1)]


def source_lag(source, discharges, max_lag: int) -> int:
    """Constant lag (samples, within ``±max_lag``) that puts ``discharges`` on the peaks of
    ``source``: the argmax of the mean of ``s|s|`` at the shifted discharges.

    Other tools mark a discharge a few samples away from the peak of the separated source
    (openhdemg's test file: 8 samples after); SIL and PNR are meant at the peaks.
    """
    s = np.asarray(source, dtype=np.float64)
    v = s * np.abs(s)
    d = np.asarray(discharges, dtype=np.int64)
    best, best_val = 0, -np.inf
    for lag in range(-max_lag, max_lag + 1):
        e = d + lag
        e = e[(e >= 0) & (e < len(s))]
        if len(e):
            m = float(np.mean(v[e]))
            if m > best_val:
                best, best_val = lag, m
    return best


def centroid_silhouette(source, discharges) -> float:
    """SIL as openhdemg's ``compute_sil`` defines it: the source values at the discharges
    against every other sample, ``(B - W) / max(W, B)`` with ``W`` the squared distances of
    the discharge values to their mean and ``B`` to the mean of the other samples.
    """
    s = np.asarray(source, dtype=np.float64)
    d = np.asarray(discharges, dtype=np.int64)
    mask = np.ones(len(s), bool)
    mask[d] = False
    p = s[d]
    w = float(np.sum((p - p.mean()) ** 2))
    b = float(np.sum((p - s[mask].mean()) ** 2))
    return (b - w) / max(w, b) if max(w, b) > 0 else np.nan


_MUAP_KEYS = ("p2p_max_uv", "p2p_mean_uv", "peak_channel", "peak_row", "peak_column", "centroid_row_mm",
              "centroid_column_mm")
_CV_KEYS = ("cv_m_s", "cv_line", "cv_channels", "cv_corr")
_SOURCE_KEYS = ("source_lag", "sil", "sil_centroid", "pnr_db")


def unit_properties(discharges, fs: float, *, emg=None, grid=None, force=None, mvc=None, plateau=None,
                    sources=None, fibre_axis: int = 0, max_isi_s: float | None = None, n_rec: int = 4,
                    template_half_width_s: float = 0.025, band=(20.0, 500.0), channel_mask=None,
                    min_distance_s: float = 0.02, start_sample: int = 0):
    """All properties of a set of units, one row per unit.

    Parameters
    ----------
    discharges : sequence of 1-D int arrays
        Samples counted from the record's first sample (that of ``emg``, ``force``, ``sources``).
    fs : float
    emg : array_like, shape (n_samples, n_channels), optional
        Raw EMG of the grid; MUAP and conduction-velocity columns are NaN without it.
    grid : GridLayout, optional
    force, mvc, plateau, max_isi_s, n_rec, start_sample
        See :func:`discharge_properties` (``plateau`` in samples counted like ``discharges``).
    sources : array_like, shape (n_units, n_samples), optional
        Separated sources (innervation pulse trains): SIL (``s|s|`` peaks, as the
        decomposition's), ``sil_centroid`` (openhdemg's definition) and PNR are computed on
        them, at the discharges moved by :func:`source_lag` (``source_lag`` column).
    fibre_axis : int
        See :func:`double_differential`.
    template_half_width_s, band
        Spike-triggered templates of the band-passed EMG.
    channel_mask : array_like of bool, optional
        Channels usable for the MUAP amplitude (False for bad channels).
    min_distance_s : float
        Peak distance for the SIL (as in the decomposition).

    Returns
    -------
    pandas.DataFrame
        One row per unit (index ``unit``), every column of the module docstring whatever the
        inputs (NaN where a value cannot be computed, with the reason in ``missing``), the
        plateau in file time (``plateau_start_s``, ``plateau_end_s``), ``flags``
        (:func:`unit_flags`). The MUAP templates are in ``.attrs["templates"]``.
    """
    import pandas as pd

    props = discharge_properties(discharges, fs, force=force, mvc=mvc, plateau=plateau, n_rec=n_rec,
                                 max_isi_s=max_isi_s, start_sample=start_sample)
    n_u = len(discharges)
    props.update({k: np.full(n_u, np.nan) for k in _MUAP_KEYS + _CV_KEYS + _SOURCE_KEYS})
    templates = None
    if emg is not None:
        x = bandpass_emg(emg, fs, band)
        if channel_mask is not None:
            x[:, ~np.asarray(channel_mask, bool)] = np.nan
        templates = spike_triggered_average(x, discharges, fs, half_width_s=template_half_width_s)
        props.update(muap_properties(templates, grid, channel_mask=channel_mask))
        cvs = [conduction_velocity(templates[k], grid, fs, fibre_axis=fibre_axis) for k in range(n_u)]
        for key in _CV_KEYS:
            props[key] = np.array([c[key] for c in cvs], dtype=np.float64)
    if sources is not None:
        from nmsctl.decomposition.spikes import pulse_to_noise_ratio, spike_silhouette

        md = max(1, int(round(min_distance_s * fs)))
        S = np.asarray(sources, dtype=np.float64)
        cols = {"source_lag": [], "sil": [], "sil_centroid": [], "pnr_db": []}
        for k, d in enumerate(_as_units(discharges)):
            lag = source_lag(S[k], d, int(round(0.01 * fs))) if len(d) else 0
            d = d + lag
            d = d[(d >= 0) & (d < S.shape[1])]
            cols["source_lag"].append(lag if len(d) else np.nan)
            cols["sil"].append(spike_silhouette(S[k], d, md) if len(d) else np.nan)
            cols["sil_centroid"].append(centroid_silhouette(S[k], d) if len(d) else np.nan)
            cols["pnr_db"].append(pulse_to_noise_ratio(S[k], d) if len(d) else np.nan)
        props.update({k: np.asarray(v, dtype=np.float64) for k, v in cols.items()})
    pl = (np.nan, np.nan) if plateau is None else ((plateau[0] + start_sample) / fs, (plateau[1] + start_sample) / fs)
    props["plateau_start_s"], props["plateau_end_s"] = np.full(n_u, pl[0]), np.full(n_u, pl[1])
    df = pd.DataFrame(props)
    df.index.name = "unit"
    df["n_discharges"] = df["n_discharges"].astype(int)
    df["missing"] = _missing_reasons(df, force=force is not None, plateau=plateau is not None, emg=emg is not None,
                                     grid=grid, sources=sources is not None, max_isi_s=max_isi_s, n_rec=n_rec,
                                     half_width_s=template_half_width_s)
    df["flags"] = unit_flags({c: df[c].to_numpy() for c, _, _, _ in FLAG_CRITERIA.values()})
    df.attrs["templates"] = templates
    return df


def _missing_reasons(df, *, force, plateau, emg, grid, sources, max_isi_s, n_rec, half_width_s) -> list[str]:
    """Per unit, ``"columns: reason"`` for every group of empty values, ``"; "``-joined."""
    groups = []  # (columns, label, reason when the input is absent or a per-unit reason function)
    nd = df["n_discharges"].to_numpy()
    groups.append((["rate_all_hz"], "rate_all_hz",
                   lambda k: "no interval up to max_isi_s" if max_isi_s is not None and nd[k] >= 2
                   else "fewer than 2 discharges"))
    groups.append((["cov_isi_all_pct"], "cov_isi_all_pct",
                   lambda k: "fewer than 2 intervals up to max_isi_s" if max_isi_s is not None and nd[k] >= 3
                   else "fewer than 3 discharges"))
    groups.append((["rate_rec_hz", "rate_derec_hz"], "rate_rec_hz, rate_derec_hz",
                   lambda k: f"fewer than {n_rec} discharges"))
    steady = "in the plateau" if plateau else f"in intervals shorter than {STEADY_MAX_ISI_S:g} s"
    groups.append((["rate_steady_hz"], "rate_steady_hz", lambda k: f"no interval {steady}"))
    groups.append((["cov_isi_steady_pct"], "cov_isi_steady_pct", lambda k: f"fewer than 2 intervals {steady}"))
    if plateau:
        groups.append((["rate_plateau_hz"], "rate_plateau_hz", lambda k: "no interval in the plateau"))
        groups.append((["cov_isi_plateau_pct"], "cov_isi_plateau_pct",
                       lambda k: "fewer than 2 intervals in the plateau"))
    else:
        groups.append((["rate_plateau_hz", "cov_isi_plateau_pct", "plateau_start_s", "plateau_end_s"],
                       "rate_plateau_hz, cov_isi_plateau_pct, plateau_*", "no force channel and no plateau given"))
    groups.append((["rt_abs", "dert_abs", "rt_pct_max", "dert_pct_max"], "rt_*, dert_*",
                   "no force channel" if not force else (lambda k: "no discharge inside the force record")))
    groups.append((["p2p_max_uv", "p2p_mean_uv", "peak_channel", "centroid_row_mm", "centroid_column_mm"],
                   "p2p_*, peak_channel, centroid_*", "no EMG" if not emg else
                   (lambda k: f"no discharge {half_width_s * 1000:g} ms inside the record's ends")))
    groups.append((["peak_row", "peak_column"], "peak_row, peak_column", "no EMG" if not emg else
                   "no grid layout" if grid is None else (lambda k: "peak channel not on the grid layout")))
    no_cv = ("no EMG" if not emg else "no grid layout" if grid is None else
             "no inter-electrode distance" if not getattr(grid, "ied_mm", None) else
             (lambda k: "no propagating run of 3 double-differential channels (2-10 m/s)"))
    groups.append((list(_CV_KEYS), "cv_*", no_cv))
    groups.append((list(_SOURCE_KEYS), "source_lag, sil, sil_centroid, pnr_db",
                   "no sources" if not sources else (lambda k: "no discharge inside the sources")))
    out = []
    for k in range(len(df)):
        parts = []
        for cols, label, why in groups:
            empty = [c for c in cols if not np.isfinite(df[c].iat[k])]
            if empty:
                text = why(k) if callable(why) else why
                parts.append(f"{label if len(empty) == len(cols) else ', '.join(empty)}: {text}")
        out.append("; ".join(parts))
    return out
