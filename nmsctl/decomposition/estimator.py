"""The :class:`Decomposer` estimator: HD-EMG -> motor-unit discharges.

Pipeline (Negro et al. 2016, with CKC-style refinement after Holobar & Zazula 2007):

1. channels with non-finite values, flat, noisy or power-line dominated channels are left out;
2. band-pass (default 20-500 Hz) and, when the power line stands out, a notch with harmonics;
3. extension (R so that channels x R ~ 1000) and whitening, both without building the
   extended matrix (:mod:`~nmsctl.decomposition.whitening`);
4. candidates start at the samples of highest residual activity (energy of the whitened
   signals outside what was already found) and run fixed-point iterations in batches
   (:mod:`~nmsctl.decomposition.ica`), orthogonal to the basis of earlier candidates;
5. CKC refinement while the regularity of the discharges improves
   (:mod:`~nmsctl.decomposition.refine`); peaks at least ``min_distance_s`` apart split into
   spikes and noise by exact 2-class k-means; SIL and PNR per source;
6. accepted sources (SIL >= ``sil_threshold``) are peeled off: their whitened contribution
   around every discharge is subtracted from the signals searched, so later candidates look
   for other units rather than delayed copies of this one (every candidate's vector also
   joins the orthogonalisation basis);
7. each unit's vector is re-estimated on the whole signal with the other units peeled off,
   its discharges classified on the peak heights of that source, SIL and PNR recomputed;
   duplicates (RoA >= 0.3 at some lag) are removed, keeping the higher SIL;
8. MUAP templates per channel are spike-triggered averages of the filtered EMG, and the
   filters on the extended EMG are kept for :meth:`Decomposer.transform`.

No random numbers are drawn: the same input, parameters and BLAS thread count give the same
units.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from nmsctl.check import check_emg_record, plain
from nmsctl.decomposition._threads import blas_threads, resolve_threads
from nmsctl.decomposition.agreement import tolerance_samples
from nmsctl.decomposition.duplicates import is_duplicate, remove_duplicates
from nmsctl.decomposition.ica import CONTRASTS, fixed_point, orthonormal_extend
from nmsctl.decomposition.preprocessing import (
    MAX_EDGE_SHARE,
    applied_band_high,
    bandpass,
    choose_extension_factor,
    detect_bad_channels,
    detect_powerline,
    notch,
)
from nmsctl.decomposition.refine import reestimate, refine, spike_triggered_vector
from nmsctl.decomposition.spikes import classify_spikes, isi_cov, pulse_to_noise_ratio
from nmsctl.decomposition.whitening import extended_covariance, whiten, whitening_matrix
from nmsctl.errors import InputError, Issue
from nmsctl.specs import DECOMPOSER_DEFAULTS as DEFAULTS

__all__ = ["Decomposer", "MotorUnit", "DEFAULTS"]

log = logging.getLogger("nmsctl.decompose")


@dataclass(eq=False)
class MotorUnit:
    """One decomposed motor unit.

    Attributes
    ----------
    discharges : ndarray of int64
        Sample indices of the discharges (0 = first sample of the EMG given to ``fit``).
    sil : float
        Silhouette of the spike class of the source.
    pnr : float
        Pulse-to-noise ratio of the source, dB.
    cov_isi : float
        Coefficient of variation of the inter-discharge intervals (< 0.5 s).
    mean_rate_hz : float
        Mean discharge rate over the intervals shorter than 0.5 s.
    vector : ndarray, shape (K,)
        Separation vector in whitened coordinates.
    """

    discharges: np.ndarray
    sil: float
    pnr: float
    cov_isi: float
    mean_rate_hz: float
    vector: np.ndarray = field(repr=False)


def _mean_rate(spikes, fs, max_isi_s=0.5):
    d = np.diff(np.asarray(spikes, dtype=np.float64)) / fs
    d = d[d < max_isi_s]
    return float(1.0 / np.mean(d)) if len(d) else 0.0


def _energy(Z, B=None) -> np.ndarray:
    """Squared norm of every column of ``Z`` outside the span of orthonormal ``B`` (float64)."""
    K, N = Z.shape
    out = np.empty(N)
    for a in range(0, N, 1 << 15):
        zb = Z[:, a:a + (1 << 15)]
        # float32 sums of a few hundred squares are accurate to ~1e-6: enough to rank samples
        e = np.einsum("ij,ij->j", zb, zb).astype(np.float64)
        if B is not None and B.shape[1]:
            p = B.T @ zb
            e -= np.einsum("ij,ij->j", p, p)
        out[a:a + zb.shape[1]] = np.maximum(e, 0.0)
    return out


def _unit_pattern(Z, spikes, span: int):
    """A unit's mean whitened pattern around its discharges, at the lags where it stands out.

    Returns the lags (contiguous, around the strongest) and the mean vectors (K x n_lags).
    A lag is kept while the squared norm of its mean exceeds 4x what the mean of as many
    white columns would have (K / n).
    """
    K, N = Z.shape
    spikes = np.asarray(spikes, dtype=np.int64)
    spikes = spikes[(spikes >= span) & (spikes < N - span)]
    width = 2 * span + 1
    acc = np.zeros((K, width), dtype=np.float64)
    # one contiguous K x width slice per discharge (column gathers would be cache-hostile)
    for t in spikes:
        acc += Z[:, t - span:t + span + 1]
    V = acc / max(1, len(spikes))
    power = np.einsum("ij,ij->j", V, V)
    floor = 4.0 * K / max(1, len(spikes))
    peak = int(np.argmax(power))
    lo = hi = peak
    while lo > 0 and power[lo - 1] > floor:
        lo -= 1
    while hi < width - 1 and power[hi + 1] > floor:
        hi += 1
    return np.arange(lo - span, hi - span + 1), V[:, lo:hi + 1].astype(Z.dtype)


def _pattern_columns(spikes, lags, N):
    cols = (np.asarray(spikes, dtype=np.int64)[:, None] + np.asarray(lags)[None, :]).ravel()
    return cols[(cols >= 0) & (cols < N)]


def _subtract_pattern(Z, spikes, lags, V, sign: float) -> None:
    """``Z[:, t_k + d] += sign * V[:, d]`` for every discharge t_k and lag d (in place)."""
    N = Z.shape[1]
    lo, hi = int(lags[0]), int(lags[-1])
    Vs = (sign * V).astype(Z.dtype)
    for t in np.asarray(spikes, dtype=np.int64):
        a, b = t + lo, t + hi + 1
        ca, cb = max(a, 0), min(b, N)
        if ca < cb:
            Z[:, ca:cb] += Vs[:, ca - a:cb - a]


class Decomposer:
    """Convolutive blind source separation of HD-EMG into motor-unit discharge trains.

    scikit-learn style: parameters in the constructor, :meth:`fit` learns, learned state ends
    with ``_``. All parameters are keyword-only; see :data:`DEFAULTS`.

    Parameters
    ----------
    band_low, band_high : float
        Band-pass in Hz (default 20-500).
    powerline : "auto", "none" or float
        Notch frequency (with harmonics up to ``band_high``); "auto" detects 50/60 Hz.
    bad_channels : "auto" or "none"
        Detect and leave out flat, noisy and power-line dominated channels.
    extension_factor : int or None
        R; None chooses ``round(extension_target / n_channels)``.
    extension_target : int
        Target channels x R when ``extension_factor`` is None (default 1000).
    whitening_threshold : "auto" or float
        Eigenvalues at or below are dropped; "auto" = mean of the smaller half.
    contrast : str
        Fixed-point contrast: "skew" (default), "logcosh", "kurtosis", "exp".
    max_sources : int
        At most this many candidates are tried.
    batch_size : int
        Candidates iterated together.
    max_iter : int
        Fixed-point iterations per candidate.
    tol : float
        Fixed-point convergence tolerance.
    fixed_point_stride : int
        Run the fixed-point iterations on every n-th whitened sample only (the refinement
        always uses all samples); 2 halves the dominant cost.
    refine_iter : int
        At most this many CKC refinement steps per candidate.
    min_distance_s : float
        Minimum distance between detected discharges (s).
    sil_threshold : float
        Acceptance threshold on SIL (default 0.9).
    sil_threshold_regular, max_cov_regular : float
        A unit below ``sil_threshold`` is still accepted when its SIL is at least
        ``sil_threshold_regular`` and its discharges are regular: coefficient of variation of
        the inter-discharge intervals (< 0.5 s) at most ``max_cov_regular`` (default 0.4). The
        default ``sil_threshold_regular`` = 0.9 = ``sil_threshold`` leaves this off: 0.85 found
        more units on nmsctl's simulator but fewer, and more false ones, on another (see
        docs/decompose.md).
    search_sil_threshold : float
        During the search a candidate with this SIL or more (default 0.9; never above
        ``sil_threshold``) is kept and peeled off, so that later candidates look for other
        units; which of them are units is decided by the acceptance above, after the final
        re-estimation.
    min_discharges : int
        Sources with fewer discharges are rejected.
    duplicate_roa : float
        Two units agreeing at this RoA or more are duplicates (default 0.3).
    duplicate_tolerance_s, duplicate_max_lag_s : float
        Matching tolerance and lag range of the duplicate test.
    deflation : "peel", "delays" or "vector"
        What an accepted unit removes from the search: "peel" (default) subtracts its whitened
        contribution around every discharge from the signals searched (added back at the end);
        "delays" deflates its separation vectors at every lag within ``deflation_lags``;
        "vector" only the vector found (the classic scheme).
    deflation_lags : int or None
        Half-width of the lag range for "delays"; None = the extension factor.
    patience : int
        Stop after this many batches without a new unit.
    final_iter : int
        Re-estimation steps on the whole signal per unit.
    final_peel : bool
        Re-estimate each unit with the other units' contributions subtracted (default True).
    template_window_s : float
        Half-width of the spike-triggered MUAP templates (s).
    dtype : "float32" or "float64"
        Precision of the whitened signals.
    n_threads : "auto", int or None
        BLAS threads during :meth:`fit`. "auto" (default): the cores not already busy (cores
        minus the 1-minute load average, at least 1): on a machine busy with other work,
        multi-threaded BLAS can be several times slower than one thread. None leaves the BLAS
        library's own setting.

    Attributes
    ----------
    units_ : list of MotorUnit
        Ordered by the first discharge.
    sources_ : ndarray, float32, shape (n_units, n_samples)
        Each source scaled so that its mean height at the discharges is 1.
    filters_ : ndarray, shape (n_kept_channels * R, n_units)
        Separation filters on the extended filtered EMG (see :meth:`transform`).
    templates_ : ndarray, float32, shape (n_units, n_channels, n_template)
        MUAP templates per channel (NaN for excluded channels).
    channels_ : ndarray of int
        Channels used.
    excluded_channels_ : dict of int to str
        Channels left out, with the reason.
    extension_factor_, n_components_, powerline_, n_candidates_, fs_, n_samples_, timings_
    """

    def __init__(
        self,
        *,
        band_low: float = DEFAULTS["band_low"],
        band_high: float = DEFAULTS["band_high"],
        powerline: str | float = DEFAULTS["powerline"],
        bad_channels: str = DEFAULTS["bad_channels"],
        extension_factor: int | None = DEFAULTS["extension_factor"],
        extension_target: int = DEFAULTS["extension_target"],
        whitening_threshold: str | float = DEFAULTS["whitening_threshold"],
        contrast: str = DEFAULTS["contrast"],
        max_sources: int = DEFAULTS["max_sources"],
        batch_size: int = DEFAULTS["batch_size"],
        max_iter: int = DEFAULTS["max_iter"],
        tol: float = DEFAULTS["tol"],
        fixed_point_stride: int = DEFAULTS["fixed_point_stride"],
        refine_iter: int = DEFAULTS["refine_iter"],
        min_distance_s: float = DEFAULTS["min_distance_s"],
        sil_threshold: float = DEFAULTS["sil_threshold"],
        sil_threshold_regular: float = DEFAULTS["sil_threshold_regular"],
        max_cov_regular: float = DEFAULTS["max_cov_regular"],
        search_sil_threshold: float = DEFAULTS["search_sil_threshold"],
        min_discharges: int = DEFAULTS["min_discharges"],
        duplicate_roa: float = DEFAULTS["duplicate_roa"],
        duplicate_tolerance_s: float = DEFAULTS["duplicate_tolerance_s"],
        duplicate_max_lag_s: float = DEFAULTS["duplicate_max_lag_s"],
        deflation: str = DEFAULTS["deflation"],
        deflation_lags: int | None = DEFAULTS["deflation_lags"],
        patience: int = DEFAULTS["patience"],
        final_iter: int = DEFAULTS["final_iter"],
        final_peel: bool = DEFAULTS["final_peel"],
        template_window_s: float = DEFAULTS["template_window_s"],
        dtype: str = DEFAULTS["dtype"],
        n_threads: str | int | None = DEFAULTS["n_threads"],
    ):
        # Explicit keywords (introspectable, as scikit-learn's estimators); the values live in
        # nmsctl.specs.DECOMPOSER_DEFAULTS, shared with the decomposition setup reader.
        params = locals()
        for name in DEFAULTS:
            setattr(self, name, params[name])

    def get_params(self, deep: bool = True) -> dict:
        """The parameters as a dict (scikit-learn convention; ``deep`` is accepted for
        ``sklearn.base.clone``: no parameter is itself an estimator).
        """
        return {k: getattr(self, k) for k in DEFAULTS}

    def set_params(self, **params) -> Decomposer:
        """Set parameters by name (scikit-learn style); unknown names raise ``TypeError``."""
        unknown = sorted(set(params) - set(DEFAULTS))
        if unknown:
            raise TypeError(f"unknown Decomposer parameter(s): {', '.join(unknown)}")
        for k, v in params.items():
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        changed = {k: v for k, v in self.get_params().items() if v != DEFAULTS[k]}
        return "Decomposer(" + ", ".join(f"{k}={v!r}" for k, v in changed.items()) + ")"

    def accepts(self, sil: float, cov_isi: float) -> bool:
        """The acceptance rule: ``sil >= sil_threshold``, or ``sil >= sil_threshold_regular``
        with ``cov_isi <= max_cov_regular`` (see the parameters).
        """
        return bool(sil >= self.sil_threshold or (sil >= self.sil_threshold_regular and cov_isi <= self.max_cov_regular))

    # ----------------------------------------------------------------------------------------
    def _check_params(self, fs):
        issues = []

        def bad(name, msg):
            issues.append(Issue(None, None, name, msg))

        if not (0 <= self.band_low < self.band_high):
            bad("band", f"band {self.band_low:g}-{self.band_high:g} Hz: need 0 <= low < high")
        elif self.band_low >= applied_band_high(self.band_high, fs):
            bad("band", f"band_low {self.band_low:g} Hz is not below {applied_band_high(self.band_high, fs):g} Hz, "
                f"the highest band edge the filter applies at {fs:g} Hz ({MAX_EDGE_SHARE:g} of the Nyquist "
                f"frequency {fs / 2:g} Hz, or band_high); lower bandLow")
        if self.contrast not in CONTRASTS:
            bad("contrast", f"unknown contrast '{self.contrast}' (choose one of {', '.join(CONTRASTS)})")
        if self.deflation not in ("peel", "delays", "vector"):
            bad("deflation", f"'{self.deflation}' is not 'peel', 'delays' or 'vector'")
        if self.extension_factor is not None and int(self.extension_factor) < 1:
            bad("extensionFactor", f"{self.extension_factor} must be >= 1")
        if not 0 < self.sil_threshold < 1:
            bad("silThreshold", f"{self.sil_threshold:g} must be in (0, 1)")
        if not 0 < self.sil_threshold_regular < 1:
            bad("silThresholdRegular", f"{self.sil_threshold_regular:g} must be in (0, 1)")
        if not self.max_cov_regular >= 0:
            bad("maxCovRegular", f"{self.max_cov_regular:g} must be >= 0")
        if not 0 < self.search_sil_threshold < 1:
            bad("searchSilThreshold", f"{self.search_sil_threshold:g} must be in (0, 1)")
        if not 0 < self.duplicate_roa <= 1:
            bad("duplicateRoa", f"{self.duplicate_roa:g} must be in (0, 1]")
        for name in ("max_sources", "batch_size", "max_iter", "min_discharges"):
            if int(getattr(self, name)) < 1:
                bad(name, f"{getattr(self, name)} must be >= 1")
        if self.min_distance_s <= 0:
            bad("minDistance", f"{self.min_distance_s:g} s must be > 0")
        if self.dtype not in ("float32", "float64"):
            bad("dtype", f"'{self.dtype}' is not float32 or float64")
        if issues:
            raise InputError(issues)

    def check_input(self, n_samples: int, n_channels: int, fs: float, *, source=None):
        """The checks :meth:`fit` makes before any work, without the EMG itself.

        ``nmsctl decompose --check`` calls this on each loaded grid, so it refuses what the run
        refuses, with the same message.

        Parameters
        ----------
        n_samples, n_channels : int
            Shape of the EMG that would be given to :meth:`fit`.
        fs : float
            Sampling rate in Hz.
        source : str or Path, optional
            Where the EMG came from, for messages.

        Raises
        ------
        InputError
            A sampling rate, record length or shape :func:`~nmsctl.check.check_emg_record`
            refuses, or parameters that do not fit ``fs``.
        """
        check_emg_record(n_samples, n_channels, fs, source=source)
        self._check_params(fs)

    def select_channels(self, emg, fs, *, exclude=(), channel_names=None, source=None):
        """The channels :meth:`fit` would decompose, with the same checks and messages.

        Parameters
        ----------
        emg : ndarray, shape (n_samples, n_channels)
        fs : float
            Sampling rate in Hz.
        exclude : sequence of int, optional
            Channel indices left out by the user.
        channel_names : sequence of str, optional
        source : str or Path, optional
            Where the EMG came from, for messages.

        Returns
        -------
        keep : ndarray of int
            Indices of the channels used.
        excluded : dict
            Index -> why it is left out.

        Raises
        ------
        InputError
            An index out of range, non-finite values in more than half of the channels, or fewer
            than 2 usable channels.
        """
        return self._select_channels(np.asarray(emg, dtype=float), float(fs), exclude, channel_names, source)

    def _select_channels(self, emg, fs, exclude, names, source):
        n_samples, n_ch = emg.shape
        excluded: dict[int, str] = {}
        for i in exclude or ():
            if not 0 <= int(i) < n_ch:
                raise InputError([Issue(source, None, "badChannels",
                                        f"channel index {i} is out of range (the EMG has {n_ch} channels, 0..{n_ch - 1})")])
            excluded[int(i)] = "excluded by the user"
        finite = np.isfinite(emg)
        nonfinite = np.flatnonzero(~finite.all(axis=0))
        for i in nonfinite:
            if i not in excluded:
                k = int((~finite[:, i]).sum())
                first = int(np.flatnonzero(~finite[:, i])[0])
                excluded[int(i)] = f"{k} non-finite (NaN/inf) samples, first at sample {first}"
        if len(nonfinite) > n_ch // 2:
            rows = np.flatnonzero(~finite.all(axis=1))
            raise InputError([Issue(source, None, None,
                                    f"non-finite (NaN/inf) values in {len(nonfinite)} of {n_ch} channels "
                                    f"(samples {rows[0]}..{rows[-1]}, {len(rows)} samples in all); "
                                    "cut them out with a time range or fill the gap before decomposing")])
        if self.bad_channels not in ("none", None, False):
            keep = [i for i in range(n_ch) if i not in excluded]
            if len(keep) >= 3:
                found = detect_bad_channels(emg[:, keep].T, fs)
                for j, why in found.items():
                    excluded[keep[j]] = why
        keep = np.array([i for i in range(n_ch) if i not in excluded], dtype=np.int64)
        for i, why in sorted(excluded.items()):
            label = f"channel {i + 1}" + (f" ({names[i]})" if names is not None and i < len(names) else "")
            log.warning("%s: %s left out: %s", source or "EMG", label, why)
        if len(keep) < 2:
            raise InputError([Issue(source, None, None,
                                    f"only {len(keep)} usable channel(s) of {n_ch}; "
                                    "check the file and the excluded channels")])
        return keep, excluded

    # ----------------------------------------------------------------------------------------
    def fit(self, emg, fs, *, exclude=(), channel_names=None, source=None, progress=None):
        """Decompose ``emg``.

        Parameters
        ----------
        emg : array_like, shape (n_samples, n_channels)
            Monopolar (or differential) HD-EMG of one grid, in any unit.
        fs : float
            Sampling rate in Hz.
        exclude : iterable of int, optional
            Channel indices to leave out (bad electrodes).
        channel_names : sequence of str, optional
            For messages.
        source : str or Path, optional
            Where the EMG came from, for messages.
        progress : callable, optional
            ``progress(n_tried, n_units)`` after every batch.

        Returns
        -------
        self

        Raises
        ------
        InputError
            Bad parameters, too few usable channels, too short a record, or non-finite
            values in most channels.
        """
        self.n_threads_ = resolve_threads(self.n_threads)
        with blas_threads(self.n_threads_):
            return self._fit(emg, fs, exclude=exclude, channel_names=channel_names, source=source,
                             progress=progress)

    def _fit(self, emg, fs, *, exclude=(), channel_names=None, source=None, progress=None):
        t_start = time.perf_counter()
        timings = {}
        emg = np.asarray(emg)
        if emg.ndim != 2:
            raise InputError([Issue(source, None, None, f"EMG must be 2-D (samples x channels), got shape {emg.shape}")])
        if not np.issubdtype(emg.dtype, np.number):
            raise InputError([Issue(source, None, None, f"EMG must be numeric, got dtype {emg.dtype}")])
        try:
            fs = float(fs)
        except (TypeError, ValueError):
            raise InputError([Issue(source, None, "fs", f"sampling rate {plain(fs)} is not a number")]) from None
        n_samples, n_ch = emg.shape
        self.check_input(n_samples, n_ch, fs, source=source)
        keep, excluded = self._select_channels(emg, fs, exclude, channel_names, source)
        dtype = np.float32 if self.dtype == "float32" else np.float64
        timings["channels"] = time.perf_counter() - t_start

        t = time.perf_counter()
        x = np.ascontiguousarray(emg[:, keep].T, dtype=np.float64)
        x -= x.mean(axis=1, keepdims=True)
        line = None
        if isinstance(self.powerline, (int, float)) and not isinstance(self.powerline, bool):
            line = float(self.powerline)
        elif self.powerline == "auto":
            line = detect_powerline(x, fs)
        high = applied_band_high(self.band_high, fs)
        if self.band_high > high:
            # the filter clips the band below Nyquist: say so, the band asked for is not the band applied
            log.warning("%s: band_high %g Hz is above %g Hz, %g of the Nyquist frequency %g Hz of this "
                        "recording, the highest edge the filter applies: the band ends at %g Hz (set "
                        "bandHigh <= %g to silence this)", source or "EMG", self.band_high, high,
                        MAX_EDGE_SHARE, fs / 2, high, high)
        x = bandpass(x, fs, self.band_low, self.band_high)
        if line:
            x = notch(x, fs, line, max_freq=self.band_high)
            log.info("power-line interference at %g Hz removed (notch and harmonics)", line)
        timings["filter"] = time.perf_counter() - t

        R = int(self.extension_factor) if self.extension_factor else choose_extension_factor(len(keep), self.extension_target)
        t = time.perf_counter()
        C = extended_covariance(x, R)
        P, eig, thr = whitening_matrix(C, self.whitening_threshold)
        del C
        Z = whiten(x, P, R, dtype=dtype)
        timings["whiten"] = time.perf_counter() - t
        K, N = Z.shape
        log.info("%d channels x R=%d -> %d whitened components", len(keep), R, K)

        t = time.perf_counter()
        found, n_tried = self._search(Z, fs, R, progress)
        timings["search"] = time.perf_counter() - t

        t = time.perf_counter()
        units, sources = self._final(Z, fs, R, found)
        timings["final"] = time.perf_counter() - t

        t = time.perf_counter()
        self.templates_ = self._templates(x, keep, n_ch, units, fs)
        timings["templates"] = time.perf_counter() - t

        self.units_ = units
        self.sources_ = sources
        self.filters_ = (P @ np.array([u.vector for u in units], dtype=np.float64).T) if units else np.zeros((P.shape[0], 0))
        self.channels_ = keep
        self.excluded_channels_ = dict(sorted(excluded.items()))
        self.extension_factor_ = R
        self.n_components_ = K
        self.whitening_threshold_ = thr
        self.powerline_ = line
        self.n_candidates_ = n_tried
        self.fs_ = fs
        self.n_samples_ = N
        self.n_channels_ = n_ch
        timings["total"] = time.perf_counter() - t_start
        self.timings_ = timings
        log.info("%d units from %d candidates in %.1f s", len(units), n_tried, timings["total"])
        return self

    # ----------------------------------------------------------------------------------------
    def _search(self, Z, fs, R, progress):
        """Batches of candidates until ``max_sources`` or ``patience`` batches without a new unit.

        With ``deflation="peel"`` the whitened contribution of every accepted unit is
        subtracted from ``Z`` during the search (and added back at the end).
        """
        K, N = Z.shape
        dist = max(1, int(round(self.min_distance_s * fs)))
        tol = max(1, tolerance_samples(self.duplicate_tolerance_s, fs))
        max_lag = int(round(self.duplicate_max_lag_s * fs))
        dlags = int(self.deflation_lags) if self.deflation_lags is not None else R
        peel_span = R + int(round(self.template_window_s * fs))
        act = _energy(Z)  # residual activity of each sample: energy outside the span of B
        B = np.zeros((K, 0), dtype=Z.dtype)
        found: list = []  # accepted, non-duplicate candidates (Refined)
        peeled: list = []  # (spikes, lags, V) to add back
        n_tried, stale = 0, 0
        suppress = max(R, dist // 2)
        try:
            while n_tried < self.max_sources:
                nb = int(min(self.batch_size, self.max_sources - n_tried))
                a = act.copy()
                picks = []
                for _ in range(nb):
                    i = int(np.argmax(a))
                    if not np.isfinite(a[i]) or a[i] <= 0:
                        break
                    picks.append(i)
                    a[max(0, i - suppress):i + suppress + 1] = -np.inf
                if not picks:
                    break
                act[picks] = 0.0  # never start twice from the same sample
                stride = max(1, int(self.fixed_point_stride))
                Zfp = np.ascontiguousarray(Z[:, ::stride]) if stride > 1 else Z
                W, _, _ = fixed_point(Zfp, Z[:, picks], B, self.contrast, int(self.max_iter), float(self.tol))
                cands = refine(Z, W, fs, dist, int(self.refine_iter))
                n_tried += len(picks)
                new_vectors = []
                touched = []
                n_new = 0
                for c in cands:
                    new_vectors.append(c.w)
                    if c.sil < min(self.search_sil_threshold, self.sil_threshold) or len(c.spikes) < self.min_discharges:
                        continue
                    dup = [k for k, f in enumerate(found)
                           if is_duplicate(f.spikes, c.spikes, tolerance=tol, max_lag=max_lag, threshold=self.duplicate_roa)]
                    if dup:
                        k = dup[0]
                        if c.sil > found[k].sil and self.deflation != "peel":
                            found[k] = c
                        continue
                    found.append(c)
                    n_new += 1
                    if self.deflation == "delays":
                        for lag in range(-dlags, dlags + 1):
                            if lag:
                                new_vectors.append(spike_triggered_vector(Z, c.spikes, lag))
                    elif self.deflation == "peel":
                        lags, V = _unit_pattern(Z, c.spikes, peel_span)
                        _subtract_pattern(Z, c.spikes, lags, V, -1.0)
                        peeled.append((c.spikes, lags, V))
                        touched.append(_pattern_columns(c.spikes, lags, N))
                B_old = B.shape[1]
                B = orthonormal_extend(B, np.array(new_vectors).T)
                if touched:
                    cols = np.unique(np.concatenate(touched))
                    act[cols] = _energy(Z[:, cols], B)
                    act[picks] = 0.0
                Bn = B[:, B_old:]
                if Bn.shape[1]:
                    for a0 in range(0, N, 1 << 15):
                        proj = Bn.T @ Z[:, a0:a0 + (1 << 15)]
                        act[a0:a0 + proj.shape[1]] -= np.einsum("ij,ij->j", proj, proj)
                    np.maximum(act, 0.0, out=act)
                log.info("candidates %d: %d units (%d new in this batch), basis %d/%d",
                         n_tried, len(found), n_new, B.shape[1], K)
                if progress is not None:
                    progress(n_tried, len(found))
                stale = 0 if n_new else stale + 1
                if stale >= self.patience or B.shape[1] >= K - 1:
                    break
        finally:
            for spikes, lags, V in reversed(peeled):
                _subtract_pattern(Z, spikes, lags, V, +1.0)
        return found, n_tried

    def _final(self, Z, fs, R, found):
        """Re-estimate every unit on the whole signal, with the other units peeled off.

        Each unit's vector is re-estimated by spike-triggered averaging on the whitened signals
        from which the other accepted units' contributions have been subtracted (so their
        discharges do not mask or mimic this unit's), and its discharges are classified on the
        peak heights of the source itself (the split of ``s * |s|`` used during the search sits
        higher and drops the smaller discharges). SIL (the usual 2-means SIL of ``s * |s|``),
        PNR and the stored source are those of this peeled source; the filter applied to the
        original signals (:meth:`transform`) gives the same discharges plus the residue of the
        other units.
        """
        dist = max(1, int(round(self.min_distance_s * fs)))
        tol = max(1, tolerance_samples(self.duplicate_tolerance_s, fs))
        max_lag = int(round(self.duplicate_max_lag_s * fs))
        span = R + int(round(self.template_window_s * fs))
        trains = [np.asarray(c.spikes, dtype=np.int64) for c in found]
        pats = [_unit_pattern(Z, t, span) for t in trains] if self.final_peel else []
        units, srcs = [], []
        try:
            for (lags, V), t in zip(pats, trains):
                _subtract_pattern(Z, t, lags, V, -1.0)
            for k, t in enumerate(trains):
                if self.final_peel:
                    _subtract_pattern(Z, t, pats[k][0], pats[k][1], +1.0)
                w, s, cls = reestimate(Z, t, dist, int(self.final_iter), emphasise=False)
                # SIL as usual (2-means of the peaks of s|s|) for acceptance and reporting
                sil = classify_spikes(s, dist).sil
                if self.final_peel:
                    _subtract_pattern(Z, t, pats[k][0], pats[k][1], -1.0)
                sp = cls.spikes.astype(np.int64)
                cov = float(isi_cov(sp, fs))
                if len(sp) < self.min_discharges or not self.accepts(sil, cov):
                    continue
                units.append(MotorUnit(sp, float(sil), float(pulse_to_noise_ratio(s, sp)), cov, _mean_rate(sp, fs), w))
                scale = float(np.mean(s[sp]))
                srcs.append((s / (scale if scale > 0 else 1.0)).astype(np.float32))
        finally:
            for (lags, V), t in zip(pats, trains):
                _subtract_pattern(Z, t, lags, V, +1.0)
        keep = remove_duplicates([u.discharges for u in units], [u.sil for u in units],
                                 tolerance=tol, max_lag=max_lag, threshold=self.duplicate_roa)
        order = sorted(keep, key=lambda i: (int(units[i].discharges[0]), i))
        units = [units[i] for i in order]
        sources = np.array([srcs[i] for i in order]) if order else np.zeros((0, Z.shape[1]), np.float32)
        return units, sources

    def _templates(self, x, keep, n_ch, units, fs):
        half = int(round(self.template_window_s * fs))
        L = 2 * half + 1
        out = np.full((len(units), n_ch, L), np.nan, dtype=np.float32)
        N = x.shape[1]
        for k, u in enumerate(units):
            t = u.discharges[(u.discharges >= half) & (u.discharges < N - half)]
            if len(t) == 0:
                continue
            idx = t[:, None] + np.arange(-half, half + 1)[None, :]
            out[k, keep] = x[:, idx].mean(axis=1)
        return out

    # ----------------------------------------------------------------------------------------
    def transform(self, emg) -> np.ndarray:
        """Sources of the learned units on (new) EMG of the same grid and sampling rate.

        The EMG is filtered like in :meth:`fit` and the learned filters are applied; the result
        is scaled like :attr:`sources_` only for the data ``fit`` saw.

        Parameters
        ----------
        emg : array_like, shape (n_samples, n_channels)

        Returns
        -------
        ndarray, shape (n_samples, n_units)
        """
        if not hasattr(self, "units_"):
            raise RuntimeError("call fit() first")
        emg = np.asarray(emg, dtype=np.float64)
        x = emg[:, self.channels_].T.copy()
        x -= x.mean(axis=1, keepdims=True)
        x = bandpass(x, self.fs_, self.band_low, self.band_high)
        if self.powerline_:
            x = notch(x, self.fs_, self.powerline_, max_freq=self.band_high)
        return whiten(x, self.filters_, self.extension_factor_, dtype=np.float64).T

    @property
    def discharges_(self) -> list:
        """Discharge sample indices per unit."""
        return [u.discharges for u in self.units_]
