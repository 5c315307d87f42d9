"""Excitations: EMG linear envelopes, channel → MTU mapping, and cumulative spike trains.

Two sources drive the model:

* surface EMG, processed into a linear envelope by :func:`emg_envelope` (the MOtoNMS recipe:
  remove mean, zero-lag band-pass, full-wave rectify, zero-lag low-pass, normalise) and mapped
  onto MTUs with :func:`mapping_matrix` / :func:`map_excitations` (CEINMS' excitation
  generator: one channel, a mean or weighted sum of channels, or none);
* decomposed motor-unit discharges, summed per muscle into a cumulative spike train (CST) by
  :func:`cumulative_spike_train` and scaled to [0, 1] by :func:`cst_excitation`, so that the
  twitch filter of Eq. 1 (:mod:`nmsctl.activation`) acts as the twitch model of the spikes.

Shapes: ``(n_frames, n_channels)`` for EMG, ``(n_frames, n_mtus)`` for excitations,
``(n_frames, n_units)`` for binary spike trains. Sampling rates in Hz, times in seconds.
"""
from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence

import numpy as np

from nmsctl.activation import _check_range

__all__ = [
    "mapping_matrix",
    "map_excitations",
    "emg_envelope",
    "cumulative_spike_train",
    "cst_excitation",
    "spike_train_to_excitation",
]


def _closest(name: str, candidates: Sequence[str], n: int = 3) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=n, cutoff=0.5)
    if not close:
        # Fall back to a case-insensitive substring match before giving up.
        low = name.lower()
        close = [c for c in candidates if low in c.lower() or c.lower() in low][:n]
    return ", ".join(repr(c) for c in close) if close else "none"


def _check_unique(kind: str, names: Sequence[str]) -> None:
    seen = {}
    for i, nm in enumerate(names):
        if nm in seen:
            raise ValueError(
                f"{kind}[{i}] = {nm!r} duplicates {kind}[{seen[nm]}]; names must be unique"
            )
        seen[nm] = i


def _divisors(normalise_to, n: int, per: str) -> np.ndarray:
    """``normalise_to`` as ``n`` positive finite divisors (a scalar applies to all)."""
    d = np.asarray(normalise_to, dtype=float)
    if d.ndim == 0:
        d = np.full(n, float(d))
    if d.shape != (n,):
        raise ValueError(
            f"normalise_to has shape {np.shape(normalise_to)}; expected ({n},) (one per {per})"
        )
    return _check_range("normalise_to", d, 0.0, None)


def mapping_matrix(mtu_names, channel_names, mapping=None):
    """Weights that turn channel envelopes into MTU excitations.

    Parameters
    ----------
    mtu_names : sequence of str
        MTU names, in model order (rows of the result).
    channel_names : sequence of str
        EMG channel (or CST) names, in data order (columns of the result).
    mapping : dict of str to list, optional
        ``mtu -> [(channel, weight), ...]``; a bare ``channel`` string in the list means
        weight 1. A single entry assigns one channel; ``k`` entries of weight ``1/k`` are a mean;
        other weights are a weighted sum (repeated channels add up). An explicit empty list
        means "no excitation" (a row of zeros, e.g. an MTU to be synthesised in hybrid mode).
        MTUs absent from the dict take the channel of the same name with weight 1.

    Returns
    -------
    weights : ndarray, shape (n_mtus, n_channels)

    Raises
    ------
    ValueError
        On duplicate names; a mapping key that is not an MTU; a channel that does not exist;
        an MTU absent from ``mapping`` with no channel of its name (the message lists the
        closest channel names); a weight that is negative or not finite.
    """
    mtu_names = [str(n) for n in mtu_names]
    channel_names = [str(n) for n in channel_names]
    mapping = {} if mapping is None else mapping
    if not isinstance(mapping, Mapping):
        raise ValueError(
            f"mapping must be a dict mtu -> [(channel, weight), ...]; "
            f"got {type(mapping).__name__}"
        )
    _check_unique("mtu_names", mtu_names)
    _check_unique("channel_names", channel_names)
    col = {c: j for j, c in enumerate(channel_names)}
    row = {mtu: i for i, mtu in enumerate(mtu_names)}
    for key in mapping:
        if key not in row:
            raise ValueError(
                f"mapping names MTU {key!r}, which is not in mtu_names; closest MTU names: "
                f"{_closest(str(key), mtu_names)}"
            )
    weights = np.zeros((len(mtu_names), len(channel_names)))
    for i, mtu in enumerate(mtu_names):
        if mtu not in mapping:
            if mtu not in col:
                raise ValueError(
                    f"MTU {mtu!r} (mtu_names[{i}]) has no mapping and no channel of the same "
                    f"name; closest channel names: {_closest(mtu, channel_names)}"
                )
            weights[i, col[mtu]] = 1.0
            continue
        for k, entry in enumerate(mapping[mtu]):
            if isinstance(entry, str):
                channel, w = entry, 1.0
            else:
                try:
                    channel, w = entry
                except (TypeError, ValueError):
                    raise ValueError(
                        f"mapping[{mtu!r}][{k}] = {entry!r} is not (channel, weight)"
                    ) from None
            if channel not in col:
                raise ValueError(
                    f"mapping[{mtu!r}][{k}] names channel {channel!r}, which is not in "
                    f"channel_names; closest channel names: "
                    f"{_closest(str(channel), channel_names)}"
                )
            try:
                w = float(w)
            except (TypeError, ValueError):
                raise ValueError(
                    f"mapping[{mtu!r}][{k}] weight = {w!r} is not a number"
                ) from None
            if not np.isfinite(w) or w < 0:
                raise ValueError(
                    f"mapping[{mtu!r}][{k}] weight = {w!r} is outside the allowed range "
                    f"0 <= weight < inf"
                )
            weights[i, col[channel]] += w
    return weights


def map_excitations(envelopes, weights):
    """MTU excitations as weighted sums of channel envelopes.

    Parameters
    ----------
    envelopes : array_like, shape (n_frames, n_channels)
        Normalised envelopes (or CST excitations).
    weights : array_like, shape (n_mtus, n_channels)
        From :func:`mapping_matrix`.

    Returns
    -------
    excitation : ndarray, shape (n_frames, n_mtus)
        ``envelopes @ weights.T``. A NaN in a channel makes NaN only the MTUs that use that
        channel with a non-zero weight (unused or zero-weight channels may hold NaN).

    Raises
    ------
    ValueError
        If the shapes do not match.
    """
    env = np.asarray(envelopes, dtype=float)
    w = np.asarray(weights, dtype=float)
    if env.ndim != 2 or w.ndim != 2 or env.shape[1] != w.shape[1]:
        raise ValueError(
            f"envelopes (n_frames, n_channels) and weights (n_mtus, n_channels) must agree on "
            f"n_channels; got envelopes {env.shape} and weights {w.shape}"
        )
    nan = np.isnan(env)
    out = np.where(nan, 0.0, env) @ w.T
    if nan.any():
        out[(nan.astype(float) @ (w != 0).T.astype(float)) > 0] = np.nan
    return out


def remove_baseline(envelopes, percentile=5.0):
    """Subtract each channel's floor (its ``percentile``-th percentile over the record), clip at 0.

    Envelopes recorded with an offset or noise floor drive the muscles all the time: on
    gait-ceinms-rt's walks the soleus envelope never falls below a third of its stance peak, and
    that floor alone gives about -20 N·m of plantar-flexor moment in swing (README "Calibration
    that generalises").

    Parameters
    ----------
    envelopes : array_like, shape (n_samples, n_channels)
    percentile : float
        In [0, 50); NaN samples are ignored.

    Returns
    -------
    ndarray, same shape
    """
    x = np.asarray(envelopes, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"envelopes must have shape (n_samples, n_channels); got {x.shape}")
    if not 0 <= percentile < 50:
        raise ValueError(f"percentile={percentile!r} must be in [0, 50)")
    floor = np.nanpercentile(x, percentile, axis=0)
    return np.clip(x - floor[None, :], 0.0, None)


def emg_envelope(raw, fs, *, band=(30.0, 300.0), lowpass=6.0, order=2, zero_phase=True, rectification="full",
                 normalise_to=None):
    """Linear envelope of raw EMG (MOtoNMS recipe).

    Steps, per channel: remove the mean; zero-lag Butterworth band-pass ``band`` (forward–
    backward, second-order sections); full-wave rectify; zero-lag Butterworth low-pass at
    ``lowpass``; divide by the per-channel maximum of the envelope or by ``normalise_to``.
    ``zero_phase=False`` filters forward only (causal, as a real-time system must: the envelope
    lags by the filters' group delay); ``rectification="half"`` keeps the positive half-wave
    (``max(y, 0)``) instead of ``|y|``.

    Parameters
    ----------
    raw : array_like, shape (n_frames, n_channels) or (n_frames,)
        Raw EMG (any unit, typically V). Must be finite.
    fs : float
        Sampling rate in Hz (> 0).
    band : (float, float) or None, optional
        Band-pass cut-offs in Hz, ``0 < low < high < fs/2`` (default 30–300 Hz). ``None`` skips
        the band-pass (for data already filtered by the amplifier).
    lowpass : float, optional
        Envelope low-pass cut-off in Hz, ``0 < lowpass < fs/2`` (default 6 Hz).
    order : int, optional
        Butterworth order of the design (default 2). Forward–backward filtering doubles the
        effective order and squares the magnitude response (−6 dB at the cut-off).
    zero_phase : bool, optional
        Forward–backward filtering (default, no lag) or forward only.
    rectification : {"full", "half"}, optional
        ``|y|`` (default) or ``max(y, 0)`` of the band-passed signal ``y``.
    normalise_to : float or array_like of shape (n_channels,), optional
        Per-channel divisors (> 0), e.g. maxima of the envelopes over chosen (MVC) trials.
        ``None`` (default) divides by this record's own per-channel maximum; pass ``1.0`` to
        keep the envelope in the units of ``raw``.

    Returns
    -------
    envelope : ndarray, same shape as ``raw``
        The low-pass can ring slightly below zero near sharp changes; values are not clipped
        here (the twitch filter clips excitations to [0, 1]).

    Raises
    ------
    ValueError
        On non-finite samples, ``fs <= 0``, cut-offs outside ``(0, fs/2)`` or in the wrong
        order, a non-positive ``order``, an unknown ``rectification``, a record too short for
        the forward–backward filter,
        a flat channel (zero maximum) when ``normalise_to`` is None, or bad divisors.
    """
    x = np.asarray(raw, dtype=float)
    squeeze = x.ndim == 1
    if squeeze:
        x = x[:, None]
    if x.ndim != 2:
        raise ValueError(f"raw must have shape (n_frames, n_channels); got shape {x.shape}")
    _check_range("raw", x)
    fs = float(_check_range("fs", fs, 0.0, None))
    nyq = fs / 2.0
    if int(order) != order or order < 1:
        raise ValueError(f"order = {order!r} is outside the allowed range: an integer >= 1")
    order = int(order)
    lowpass = float(_check_range("lowpass", lowpass, 0.0, nyq))
    if band is not None:
        lo, hi = (float(v) for v in band)
        if not (0.0 < lo < hi < nyq):
            raise ValueError(
                f"band = ({lo:g}, {hi:g}) Hz is outside the allowed range "
                f"0 < low < high < fs/2 = {nyq:g} Hz (fs = {fs:g} Hz)"
            )

    if rectification not in ("full", "half"):
        raise ValueError(f"rectification = {rectification!r} must be 'full' or 'half'")
    # Imported here: scipy.signal costs ~0.5 s at start-up and most commands never filter.
    from scipy.signal import butter, sosfilt, sosfiltfilt

    def zero_lag(sos, y, what):
        if not zero_phase:
            return sosfilt(sos, y, axis=0)
        try:
            return sosfiltfilt(sos, y, axis=0)
        except ValueError as err:
            if "padlen" not in str(err):
                raise
            raise ValueError(
                f"raw has {y.shape[0]} samples, too few for the zero-lag {what} filter of "
                f"order {order} ({err})"
            ) from None

    y = x - x.mean(axis=0)
    if band is not None:
        sos = butter(order, [lo, hi], btype="bandpass", fs=fs, output="sos")
        y = zero_lag(sos, y, "band-pass")
    y = np.abs(y) if rectification == "full" else np.maximum(y, 0.0)
    env = zero_lag(butter(order, lowpass, btype="lowpass", fs=fs, output="sos"), y, "low-pass")

    if normalise_to is None:
        peak = env.max(axis=0) if env.shape[0] else np.ones(env.shape[1])
        flat = np.flatnonzero(~(peak > 0))
        if flat.size:
            raise ValueError(
                f"raw[:, {flat[0]}] is flat (envelope maximum {float(peak[flat[0]]):g}); give "
                f"normalise_to for it or drop the channel"
            )
    else:
        peak = _divisors(normalise_to, env.shape[1], "channel")
    env = env / peak
    return env[:, 0] if squeeze else env


def cumulative_spike_train(spikes, n_samples=None, *, unit_to_muscle=None, n_muscles=None):
    """Cumulative spike train (CST) per muscle: the sum of its motor units' binary spike trains.

    Parameters
    ----------
    spikes : array_like of shape (n_samples, n_units), or sequence of 1-D integer arrays
        Either binary spike trains (non-zero = discharge) or, per unit, the sample indices of
        its discharges (then ``n_samples`` is required). A unit discharging twice in one sample
        (duplicated index) counts twice.
    n_samples : int, optional
        Record length in samples, required for discharge-index input.
    unit_to_muscle : array_like of int, shape (n_units,), optional
        Muscle index (0-based) of every unit. ``None``: all units belong to one muscle.
    n_muscles : int, optional
        Number of muscles (columns of the result); default ``max(unit_to_muscle) + 1``. A muscle
        with no units gets a zero CST.

    Returns
    -------
    cst : ndarray, shape (n_samples, n_muscles)
        Number of discharges per sample and muscle (float).

    Raises
    ------
    ValueError
        On discharge indices outside ``[0, n_samples)``, a missing ``n_samples``, or unit
        labels outside ``[0, n_muscles)`` or of the wrong length.
    """
    if isinstance(spikes, np.ndarray) and spikes.ndim == 2:
        trains = (spikes != 0).astype(float)
        n_units = trains.shape[1]
    else:
        units = list(spikes)
        if n_samples is None:
            raise ValueError("n_samples is required when spikes are given as discharge indices")
        n_samples = int(n_samples)
        n_units = len(units)
        trains = np.zeros((n_samples, n_units))
        for u, idx in enumerate(units):
            idx = np.asarray(idx)
            if idx.size and not np.issubdtype(idx.dtype, np.integer):
                if not np.all(idx == np.round(idx)):
                    raise ValueError(f"spikes[{u}] holds non-integer sample indices")
                idx = idx.astype(np.int64)
            bad = np.flatnonzero((idx < 0) | (idx >= n_samples))
            if bad.size:
                raise ValueError(
                    f"spikes[{u}][{bad[0]}] = {int(idx[bad[0]])} is outside the allowed range "
                    f"0 <= sample < n_samples = {n_samples}"
                )
            np.add.at(trains[:, u], idx.astype(np.int64), 1.0)
    if unit_to_muscle is None:
        labels = np.zeros(n_units, dtype=np.int64)
    else:
        labels = np.asarray(unit_to_muscle)
        if labels.shape != (n_units,):
            raise ValueError(
                f"unit_to_muscle has shape {labels.shape}; expected ({n_units},) (one per unit)"
            )
        labels = labels.astype(np.int64)
    if n_muscles is None:
        n_muscles = int(labels.max()) + 1 if labels.size else 1
    _check_range("unit_to_muscle", labels, 0, n_muscles - 1, lo_closed=True, hi_closed=True)
    onehot = np.zeros((n_units, n_muscles))
    onehot[np.arange(n_units), labels] = 1.0
    return trains @ onehot


def _smooth(cst: np.ndarray, fs: float, window_s: float) -> np.ndarray:
    """Zero-phase moving average with a Hann window of ``window_s`` seconds (unit area)."""
    # Odd length so the kernel is centred on a sample (an even one would shift by half a sample).
    n_win = 2 * int(round(window_s * fs / 2.0)) + 1
    if n_win == 1:
        return cst
    w = np.hanning(n_win + 2)[1:-1]  # drop the zero end points so every tap counts
    w /= w.sum()
    # Symmetric kernel + 'same' alignment = no phase shift (odd lengths exactly centred).
    # 'same' keeps the input length even when the window is longer than the record.
    from scipy.signal import convolve  # lazy: start-up time (see emg_envelope)

    return convolve(cst, w[:, None], mode="same")


def cst_excitation(cst, fs, *, smoothing_s=None, normalise_to=None):
    """Excitation in [0, 1] from a cumulative spike train.

    The CST (optionally smoothed) is divided by its per-muscle maximum, or by
    ``normalise_to``, and clipped to [0, 1]. Unsmoothed, the result is a train of scaled
    impulses and the twitch filter of Eq. 1 (unit DC gain) turns it into the twitch response,
    i.e. a low-pass estimate of the discharge rate relative to the normaliser.

    Parameters
    ----------
    cst : array_like, shape (n_frames, n_muscles)
        Cumulative spike train (discharges per sample), e.g. from :func:`cumulative_spike_train`.
    fs : float
        Sampling rate in Hz (> 0); used for ``smoothing_s``.
    smoothing_s : float, optional
        Length in seconds of a zero-phase Hann moving average applied before scaling. ``None``
        (default): no smoothing.
    normalise_to : float or array_like of shape (n_muscles,), optional
        Per-muscle divisors (> 0), e.g. the maximum of the (smoothed) CST in a maximal
        contraction. ``None`` (default): this record's own per-muscle maximum (a muscle with
        no discharges stays zero).

    Returns
    -------
    excitation : ndarray, shape (n_frames, n_muscles)
        Values in [0, 1].

    Raises
    ------
    ValueError
        On a non-2-D or non-finite ``cst``, ``fs <= 0``, ``smoothing_s < 0``, or bad divisors.
    """
    x = np.asarray(cst, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"cst must have shape (n_frames, n_muscles); got shape {x.shape}")
    _check_range("cst", x)
    fs = float(_check_range("fs", fs, 0.0, None))
    if smoothing_s is not None:
        smoothing_s = float(_check_range("smoothing_s", smoothing_s, 0.0, None, lo_closed=True))
        x = _smooth(x, fs, smoothing_s)
    if normalise_to is None:
        peak = x.max(axis=0) if x.shape[0] else np.ones(x.shape[1])
        peak = np.where(peak > 0, peak, 1.0)  # silent muscle: zero excitation, not 0/0
    else:
        peak = _divisors(normalise_to, x.shape[1], "muscle")
    return np.clip(x / peak, 0.0, 1.0)


def spike_train_to_excitation(spikes, fs, n_samples=None, *, unit_to_muscle=None,
                              n_muscles=None, smoothing_s=None, normalise_to=None):
    """Discharges → CST per muscle → excitation in [0, 1].

    Convenience for :func:`cumulative_spike_train` followed by :func:`cst_excitation`; see
    those for the parameters.

    Returns
    -------
    excitation : ndarray, shape (n_samples, n_muscles)
    """
    cst = cumulative_spike_train(spikes, n_samples, unit_to_muscle=unit_to_muscle,
                                 n_muscles=n_muscles)
    return cst_excitation(cst, fs, smoothing_s=smoothing_s, normalise_to=normalise_to)


def motor_unit_twitch_excitation(discharges, fs, n_samples, thresholds, *, unit_to_muscle=None, n_muscles=None,
                                 normalise_to=None, exponent=1.0, saturation=True):
    """Motor-unit-specific activation per muscle: one twitch filter per unit, summed, in [0, 1].

    Every unit's twitch force and contraction time follow its recruitment threshold
    (:func:`nmsctl.activation.motor_unit_twitch_parameters`); its discharges drive its own
    critically damped twitch filter with Fuglevand's rate saturation
    (:func:`nmsctl.activation.motor_unit_twitch_force`); the units of a muscle are summed and
    the sum divided by its maximum (or ``normalise_to``). Unlike a CST, this already is the
    twitch response: ``<excitations type="muTwitch">`` bypasses Eq. 1 (only the
    electromechanical delay and Eq. 2 follow).

    Parameters
    ----------
    discharges : sequence of 1-D int arrays
        Discharge samples per unit (``0 <= sample < n_samples``).
    fs : float
    n_samples : int
    thresholds : array_like, shape (n_units,)
        Recruitment thresholds (e.g. ``rt_pct_max`` of ``nmsctl analyze units``), per muscle
        on one scale.
    unit_to_muscle : array_like of int, optional
    n_muscles : int, optional
    normalise_to : array_like, shape (n_muscles,), optional
        Divisors (e.g. the maximum of a maximal contraction); default this record's maxima.
    exponent : float
        Of the threshold -> twitch-force relation (1 for force thresholds).
    saturation : bool

    Returns
    -------
    excitation : ndarray, shape (n_samples, n_muscles)
    peak_force, contraction_time_s : ndarray, shape (n_units,)
        The twitch parameters used (peak force relative to the smallest unit of its muscle).
    """
    from nmsctl.activation import motor_unit_twitch_force, motor_unit_twitch_parameters

    rt = np.asarray(thresholds, dtype=np.float64)
    labels = np.zeros(len(rt), np.int64) if unit_to_muscle is None else np.asarray(unit_to_muscle, np.int64)
    n_muscles = int(labels.max()) + 1 if n_muscles is None else int(n_muscles)
    P = np.ones(len(rt))
    T = np.full(len(rt), 0.09)
    for m in range(n_muscles):
        sel = np.flatnonzero(labels == m)
        if len(sel):
            P[sel], T[sel] = motor_unit_twitch_parameters(rt[sel], exponent=exponent)
    force = motor_unit_twitch_force(discharges, fs, n_samples, P, T, unit_to_muscle=labels, n_muscles=n_muscles,
                                    saturation=saturation)
    if normalise_to is None:
        peak = force.max(axis=0)
        peak = np.where(peak > 0, peak, 1.0)
    else:
        peak = _divisors(normalise_to, n_muscles, "muscle")
    return np.clip(force / peak, 0.0, 1.0), P, T
