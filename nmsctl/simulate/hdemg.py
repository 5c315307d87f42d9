"""HD-EMG simulator with ground truth, for tests, benchmarks and examples.

* Motor-neuron pool after Fuglevand et al. (1993): recruitment thresholds spread
  exponentially over a range ``recruitment_range`` (RR); a unit fires at
  ``MFR + g_e (E - RTE_i)`` while the excitation ``E(t)`` exceeds its threshold ``RTE_i``,
  up to its peak rate ``PFR_i = PFR_1 - PFRD * RTE_i / RTE_n``; intervals vary with a Gaussian
  coefficient of variation (0.2 by default). The excitation follows a trapezoid (ramp up,
  plateau, ramp down) or any profile given.
* MUAPs: each unit is a bundle of parallel fibres under the grid, at a depth and lateral
  position drawn at random, with an innervation zone, two fibre ends and a conduction velocity.
  The surface potential of the two action potentials travelling from the innervation zone to
  the fibre ends is a tripole-like kernel seen through ``sqrt(depth^2 + lateral^2 + spread^2)``
  of tissue, so MUAPs are spatially localised, a few ms per phase, and wider and smaller for
  deep units; the extinction at the fibre ends adds a small non-propagating component.
  Amplitudes grow with the recruitment threshold (large units are recruited late).
* Additive white noise at a given SNR (signal power over the whole record and grid), optional
  power-line interference (50/60 Hz with a third harmonic, common to all channels with small
  variations) and an optional bad channel (an electrode that lost contact: large noise and
  line interference).

Discharge times are continuous; MUAPs are placed with sub-sample precision (8x oversampled
templates). The ground-truth sample of a discharge is its time rounded to the nearest sample.
Everything is drawn from one seeded generator: a seed gives the same data on every machine.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nmsctl.io.emg import GridLayout

__all__ = ["Simulation", "simulate_hdemg", "trapezoid", "motor_neuron_pool", "muap_templates", "write_simulation",
           "read_truth"]

_OVERSAMPLE = 8


@dataclass(eq=False)
class Simulation:
    """Simulated HD-EMG and its ground truth.

    Attributes
    ----------
    emg : ndarray, float32, shape (n_samples, n_channels)
        µV.
    fs : float
    grid : GridLayout
    discharges : list of ndarray of int64
        Ground-truth discharge samples per unit of the pool (empty for units never recruited).
    discharge_times : list of ndarray of float64
        The exact times in seconds.
    muaps : ndarray, float32, shape (n_units, n_channels, n_template)
        MUAP templates (µV) at zero sub-sample offset; sample ``onset`` is the discharge.
    onset : int
        Index of the discharge within a template.
    excitation : ndarray, shape (n_samples,)
        Excitation in [0, 1] (fraction of the excitation that recruits the whole pool).
    thresholds : ndarray, shape (n_units,)
        Recruitment thresholds on the same scale.
    depth_mm, lateral_mm, amplitude_uv, cv_m_s : ndarray, shape (n_units,)
        Unit geometry and properties.
    snr_db : float
    noise_rms_uv : float
    bad_channel : int or None
    powerline_hz : float or None
    seed : int
    params : dict
    """

    emg: np.ndarray
    fs: float
    grid: GridLayout
    discharges: list
    discharge_times: list
    muaps: np.ndarray
    onset: int
    excitation: np.ndarray
    thresholds: np.ndarray
    depth_mm: np.ndarray
    lateral_mm: np.ndarray
    amplitude_uv: np.ndarray
    cv_m_s: np.ndarray
    snr_db: float
    noise_rms_uv: float
    bad_channel: int | None
    powerline_hz: float | None
    seed: int
    params: dict = field(default_factory=dict)

    @property
    def active_units(self) -> list[int]:
        """Units with at least one discharge."""
        return [i for i, d in enumerate(self.discharges) if len(d)]

    @property
    def n_samples(self) -> int:
        """Samples per channel."""
        return int(self.emg.shape[0])


def trapezoid(duration_s: float, fs: float, level: float, ramp_s: float = 2.0,
              hold_start_s: float = 0.5) -> np.ndarray:
    """A trapezoidal excitation: rest, linear ramp to ``level``, plateau, ramp down, rest.

    Parameters
    ----------
    duration_s, fs : float
    level : float
        Plateau, as a fraction (0-1] of the excitation that recruits the whole pool.
    ramp_s : float
        Duration of each ramp.
    hold_start_s : float
        Rest at the start and at the end.
    """
    n = int(round(duration_s * fs))
    t = np.arange(n) / fs
    up0, up1 = hold_start_s, hold_start_s + ramp_s
    dn1 = duration_s - hold_start_s
    dn0 = dn1 - ramp_s
    if dn0 < up1:
        raise ValueError(f"duration {duration_s:g} s is too short for two {ramp_s:g} s ramps and rests")
    e = np.interp(t, [0, up0, up1, dn0, dn1, duration_s], [0, 0, level, level, 0, 0])
    return e


def motor_neuron_pool(excitation, fs: float, n_units: int, rng, *, recruitment_range: float = 30.0,
                      min_rate: float = 8.0, peak_rate_first: float = 35.0, peak_rate_drop: float = 10.0,
                      gain: float = 1.0, isi_cov: float = 0.2):
    """Discharge times of a Fuglevand et al. (1993) motor-neuron pool.

    Parameters
    ----------
    excitation : array_like, shape (n_samples,)
        In [0, 1]; 1 is the excitation at which the last unit reaches its peak rate.
    fs : float
    n_units : int
    rng : numpy.random.Generator
    recruitment_range : float
        Ratio of the largest to the smallest recruitment threshold (RR).
    min_rate, peak_rate_first, peak_rate_drop : float
        MFR, PFR of the first unit, and PFRD (Hz).
    gain : float
        Rate gain g_e (Hz per excitation unit, thresholds in units of the first threshold).
    isi_cov : float
        Coefficient of variation of the intervals.

    Returns
    -------
    times : list of ndarray
        Discharge times (s) per unit.
    thresholds : ndarray, shape (n_units,)
        Recruitment thresholds as a fraction of the full excitation.
    """
    e = np.asarray(excitation, dtype=np.float64)
    rte = np.exp(np.log(recruitment_range) * np.arange(n_units) / max(1, n_units - 1))  # 1 .. RR
    pfr = peak_rate_first - peak_rate_drop * rte / rte[-1]
    e_max = rte[-1] + (pfr[-1] - min_rate) / gain
    drive = e * e_max
    n = len(e)
    times = []
    for i in range(n_units):
        above = np.flatnonzero(drive >= rte[i])
        out = []
        if len(above):
            k = int(above[0])
            t = k / fs
            while k < n:
                if drive[k] < rte[i]:
                    nxt = above[np.searchsorted(above, k)] if np.searchsorted(above, k) < len(above) else None
                    if nxt is None:
                        break
                    k = int(nxt)
                    t = k / fs
                    continue
                out.append(t)
                rate = min(pfr[i], min_rate + gain * (drive[k] - rte[i]))
                isi = (1.0 / rate) * (1.0 + isi_cov * rng.standard_normal())
                isi = max(isi, 0.4 / rate)  # no absurdly short intervals (refractoriness)
                t += isi
                k = int(np.floor(t * fs))
        times.append(np.array(out, dtype=np.float64))
    return times, rte / e_max


def _kernel(dx, r):
    """Tripole-like surface potential of a travelling action potential, peak -1 at dx = 0."""
    q = dx * dx + r * r
    return (2 * dx * dx - r * r) / q ** 2.5 * r ** 3


def muap_templates(grid: GridLayout, n_channels: int, fs: float, rng, n_units: int, amplitude_uv,
                   *, depth_range_mm=(3.0, 12.0), cv_mean: float = 4.0, cv_sd: float = 0.3,
                   fibre_half_length_mm=(35.0, 60.0), spread_mm: float = 4.0,
                   window_s=(-0.005, 0.030), oversample: int = _OVERSAMPLE, grid_offset_mm=(0.0, 0.0),
                   lateral_spread: float = 1.0):
    """Multi-channel MUAP templates of ``n_units`` units under ``grid``.

    Fibres run along the grid rows (the row axis). Returns oversampled templates.

    ``grid_offset_mm`` = (along, across) moves the electrodes relative to the muscle (the units
    stay where they are): the same units seen by a grid placed differently, e.g. in another
    session. ``lateral_spread`` scales the range of the units' lateral positions (below 1 the
    units crowd under the middle of the grid, so their MUAPs look more alike).

    Returns
    -------
    templates : ndarray, shape (n_units, n_channels, n_template * oversample)
    onset : int
        Index (at the oversampled rate) of the discharge.
    props : dict of ndarray
        ``depth_mm``, ``lateral_mm``, ``iz_mm``, ``cv_m_s``.
    """
    pos = grid.positions_mm(n_channels)
    ied = grid.ied_mm or 8.0
    along = pos[:, 0] - np.nanmean(pos[:, 0])
    across = pos[:, 1] - np.nanmean(pos[:, 1])
    width = (np.nanmax(across) - np.nanmin(across)) if n_channels > 1 else ied
    length = (np.nanmax(along) - np.nanmin(along)) if n_channels > 1 else ied
    depth = rng.uniform(*depth_range_mm, n_units)
    half_width = lateral_spread * (width / 2 + ied)
    lateral = rng.uniform(-half_width, half_width, n_units)
    iz = rng.normal(0.0, 0.12 * length, n_units)
    cv = np.clip(rng.normal(cv_mean, cv_sd, n_units), 2.5, 6.0)
    half = rng.uniform(*fibre_half_length_mm, (n_units, 2))
    dt = 1.0 / (fs * oversample)
    pre = int(round(-window_s[0] * fs))  # template samples before the discharge
    n_t = int(round((window_s[1] - window_s[0]) * fs))
    t = (np.arange(n_t * oversample) - pre * oversample) * dt
    onset = pre * oversample
    out = np.zeros((n_units, n_channels, len(t)))
    amp = np.asarray(amplitude_uv, dtype=np.float64)
    ok = np.isfinite(along)
    moved = bool(grid_offset_mm[0] or grid_offset_mm[1])

    def potentials(i, along, across):
        v = cv[i] * 1000.0  # mm/s
        r = np.sqrt(depth[i] ** 2 + (across - lateral[i]) ** 2 + spread_mm ** 2)  # (n_ch,)
        phi = np.zeros((n_channels, len(t)))
        for sgn, L in ((+1, half[i, 0]), (-1, half[i, 1])):
            p = iz[i] + sgn * v * np.clip(t, 0.0, None)  # AP position along the fibre (mm)
            travelled = np.abs(p - iz[i])
            # smooth birth at the IZ and extinction at the fibre end (~1 mm transitions)
            alive = 1.0 / (1.0 + np.exp(-(t - 0.0005) / 0.0003)) / (1.0 + np.exp((travelled - L) / 1.0))
            dx = along[:, None] - p[None, :]
            phi += _kernel(dx, r[:, None]) * alive[None, :]
            # non-propagating component at the fibre end, decaying slowly with distance
            t_end = L / v
            d_end = np.sqrt((along - (iz[i] + sgn * L)) ** 2 + r ** 2)
            tau = (t - t_end) / 0.0015
            phi += 0.25 * (spread_mm / d_end)[:, None] * (tau * np.exp(-0.5 * tau * tau))[None, :]
        atten = (spread_mm / np.sqrt(depth[i] ** 2 + spread_mm ** 2)) * (spread_mm / r) ** 1.0
        phi *= atten[:, None]
        phi[~ok] = 0.0
        return phi

    for i in range(n_units):
        phi = potentials(i, along, across)
        # the amplitude is set on the grid in its reference place; a moved grid (the electrodes
        # move, the muscle stays) sees the same unit with the same scale
        peak = np.max(np.abs(phi))
        if moved:
            phi = potentials(i, along + float(grid_offset_mm[0]), across + float(grid_offset_mm[1]))
        out[i] = amp[i] * phi / peak if peak > 0 else 0.0
    return out, onset, {"depth_mm": depth, "lateral_mm": lateral, "iz_mm": iz, "cv_m_s": cv}


def simulate_hdemg(duration_s: float = 20.0, fs: float = 2048.0, *, grid: GridLayout | str = "GR08MM1305",
                   n_units: int = 40, excitation=None, level: float = 0.25, ramp_s: float = 2.0,
                   snr_db: float | None = 20.0, powerline_hz: float | None = None,
                   powerline_uv: float = 20.0, bad_channel: int | bool | None = None,
                   isi_cov: float = 0.2, amplitude_range_uv=(15.0, 250.0), seed: int = 0,
                   noise_band=None, units_seed: int | None = None, noise_seed: int | None = None,
                   grid_offset_mm=(0.0, 0.0), lateral_spread: float = 1.0,
                   depth_range_mm=(3.0, 12.0)) -> Simulation:
    """Simulate HD-EMG of one grid with ground truth.

    Parameters
    ----------
    duration_s, fs : float
        Record length (s) and sampling rate (Hz).
    grid : GridLayout or str
        Electrode grid, or a known grid code (default GR08MM1305: 13 x 5, 8 mm, 64 channels).
    n_units : int
        Units in the pool under the grid.
    excitation : array_like, optional
        Excitation profile in [0, 1], one value per sample; default a trapezoid to ``level``.
    level, ramp_s : float
        Plateau and ramp duration of the default trapezoid.
    snr_db : float or None
        Signal-to-noise ratio of the additive white noise; None for no noise.
    powerline_hz : float or None
        50 or 60 to add power-line interference of ``powerline_uv`` µV amplitude.
    bad_channel : int, True or None
        A channel made bad (True picks one at random).
    isi_cov : float
        Variability of the inter-discharge intervals.
    amplitude_range_uv : (float, float)
        Peak MUAP amplitude of the first and last unit of the pool (exponential in between,
        with 30 % random variation), before depth attenuation.
    seed : int
        Seed of the random generator.
    noise_band : (float, float) or None
        Band-limit the additive noise to this band (Hz; zero-phase 4th-order Butterworth),
        scaled to the same SNR; None (default) for white noise.
    units_seed : int or None
        Draw the units (amplitudes, MUAP geometry) from their own generator with this seed, so
        that recordings of other seeds share the same units (sessions of one muscle); None
        (default) draws them from the main generator.
    noise_seed : int or None
        Draw the noise from its own generator with this seed; None (default): the main one.
    grid_offset_mm : (float, float)
        Electrodes moved (along the fibres, across) relative to the muscle; see
        :func:`muap_templates`.
    lateral_spread : float
        Scale of the units' lateral spread (below 1: more similar MUAPs).
    depth_range_mm : (float, float)
        Depths of the units.

    Returns
    -------
    Simulation
    """
    if duration_s <= 0 or fs <= 0:
        raise ValueError("duration_s and fs must be positive")
    rng = np.random.default_rng(seed)
    if isinstance(grid, str):
        layout = GridLayout.from_code(grid)
        if layout is None:
            raise ValueError(f"unknown grid code {grid!r}; give a GridLayout")
        grid = layout
    n_ch = int(grid.layout.max()) + 1
    n = int(round(duration_s * fs))
    e = trapezoid(duration_s, fs, level, ramp_s) if excitation is None else np.asarray(excitation, dtype=np.float64)
    if len(e) != n:
        raise ValueError(f"excitation has {len(e)} samples, expected {n}")
    times, thresholds = motor_neuron_pool(e, fs, n_units, rng, isi_cov=isi_cov)
    urng = rng if units_seed is None else np.random.default_rng(units_seed)
    a0, a1 = amplitude_range_uv
    amp = a0 * np.exp(np.log(a1 / a0) * np.arange(n_units) / max(1, n_units - 1))
    amp *= np.exp(0.3 * urng.standard_normal(n_units))
    tmpl, onset_os, props = muap_templates(grid, n_ch, fs, urng, n_units, amp, grid_offset_mm=grid_offset_mm,
                                           lateral_spread=lateral_spread, depth_range_mm=depth_range_mm)
    os_ = _OVERSAMPLE
    L = tmpl.shape[2] // os_
    onset = onset_os // os_
    emg = np.zeros((n_ch, n + L), dtype=np.float64)
    discharges = []
    for i, ts in enumerate(times):
        samples = np.rint(ts * fs).astype(np.int64)
        keep = (samples >= 0) & (samples < n)
        ts, samples = ts[keep], samples[keep]
        times[i] = ts
        discharges.append(samples)
        if not len(ts):
            continue
        # sub-sample placement: template sample j at time (start + j) / fs with start the
        # sample before the discharge's onset; phase picks the oversampled offset
        pos = ts * fs - onset  # fractional sample of template index 0
        start = np.ceil(pos).astype(np.int64)
        phase = np.rint((start - pos) * os_).astype(np.int64)  # 0 .. os_
        start = np.where(phase == os_, start - 1, start)  # a whole sample earlier, phase 0
        phase = np.where(phase == os_, 0, phase)
        for s0, ph in zip(start, phase):
            idx = ph + os_ * np.arange(L)
            idx = idx[idx < tmpl.shape[2]]
            a = max(s0, 0)
            seg = tmpl[i][:, idx[a - s0:]]
            emg[:, a:a + seg.shape[1]] += seg
    emg = emg[:, :n]
    sig_power = float(np.mean(emg ** 2))
    noise_rms = 0.0
    if snr_db is not None and sig_power > 0:
        noise_rms = float(np.sqrt(sig_power / 10 ** (snr_db / 10)))
        nrng = rng if noise_seed is None else np.random.default_rng(noise_seed)
        noise = nrng.standard_normal(emg.shape)
        if noise_band is not None:
            from scipy.signal import butter, sosfiltfilt

            lo, hi = float(noise_band[0]), min(float(noise_band[1]), 0.95 * fs / 2)
            sos = butter(4, [lo, hi], btype="bandpass", fs=fs, output="sos")
            noise = sosfiltfilt(sos, noise, axis=1)
            noise /= np.sqrt(np.mean(noise ** 2))
        emg += noise_rms * noise
    t = np.arange(n) / fs
    if powerline_hz:
        phase0 = rng.uniform(0, 2 * np.pi)
        gains = 1.0 + 0.1 * rng.standard_normal(n_ch)
        line = np.sin(2 * np.pi * powerline_hz * t + phase0) + 0.3 * np.sin(2 * np.pi * 3 * powerline_hz * t + 2 * phase0)
        emg += powerline_uv * gains[:, None] * line[None, :]
    bad = None
    if bad_channel is not None and bad_channel is not False:
        bad = int(rng.integers(n_ch)) if bad_channel is True else int(bad_channel)
        if not 0 <= bad < n_ch:
            raise ValueError(f"bad_channel {bad} is out of range 0..{n_ch - 1}")
        level_rms = np.sqrt(sig_power) if sig_power > 0 else 10.0
        emg[bad] = 8 * level_rms * rng.standard_normal(n) + 5 * level_rms * np.sin(2 * np.pi * 50.0 * t)
    muaps = tmpl[:, :, ::os_].astype(np.float32)
    return Simulation(
        emg=np.ascontiguousarray(emg.T, dtype=np.float32), fs=float(fs), grid=grid,
        discharges=discharges, discharge_times=times, muaps=muaps, onset=onset,
        excitation=e, thresholds=thresholds, depth_mm=props["depth_mm"], lateral_mm=props["lateral_mm"],
        amplitude_uv=amp, cv_m_s=props["cv_m_s"], snr_db=float(snr_db) if snr_db is not None else float("inf"),
        noise_rms_uv=noise_rms, bad_channel=bad, powerline_hz=powerline_hz, seed=int(seed),
        params=dict(duration_s=duration_s, fs=fs, n_units=n_units, level=level, ramp_s=ramp_s,
                    snr_db=snr_db, powerline_hz=powerline_hz, powerline_uv=powerline_uv,
                    bad_channel=bad, isi_cov=isi_cov, amplitude_range_uv=list(amplitude_range_uv), seed=seed,
                    grid_code=grid.code, noise_band=None if noise_band is None else list(noise_band),
                    units_seed=units_seed, noise_seed=noise_seed, grid_offset_mm=list(grid_offset_mm),
                    lateral_spread=lateral_spread, depth_range_mm=list(depth_range_mm)),
    )


def write_simulation(sim: Simulation, path, *, muscle: str = "simulated", provenance=None,
                     truth_csv: bool = True, aux=None) -> list:
    """Write a simulation: the EMG in nmsctl's HDF5 layout plus the ground truth.

    ``path`` gets ``/emg`` (as :func:`nmsctl.io.emg.read_emg` reads it), ``/aux/excitation`` and
    a ``/truth`` group (``discharge_unit``, ``discharge_sample``, ``discharge_time_s``, ``muaps``,
    per-unit properties, ``active_units``). With ``truth_csv`` also ``<stem>_truth.csv`` in the
    first columns of ``discharges.csv`` (``muscle,unit,sample,time_s``; units numbered as in the pool).

    Returns
    -------
    list of Path
    """
    import csv
    import json
    from pathlib import Path

    from nmsctl.io.atomic import atomic_write
    from nmsctl.io.emg import write_emg_hdf5

    path = Path(path)

    def truth(f):
        g = f.create_group("truth")
        units = np.concatenate([np.full(len(d), i, np.int32) for i, d in enumerate(sim.discharges)]) if sim.discharges else np.zeros(0, np.int32)
        g.create_dataset("discharge_unit", data=units)
        g.create_dataset("discharge_sample", data=np.concatenate(sim.discharges).astype(np.int64) if sim.discharges else np.zeros(0, np.int64))
        g.create_dataset("discharge_time_s", data=np.concatenate(sim.discharge_times) if sim.discharge_times else np.zeros(0))
        ds = g.create_dataset("muaps", data=sim.muaps, compression="gzip", shuffle=True)
        ds.attrs["onset_sample"] = int(sim.onset)
        ds.attrs["description"] = "MUAP templates (units x channels x samples), uV; the discharge is at onset_sample"
        for name in ("thresholds", "depth_mm", "lateral_mm", "amplitude_uv", "cv_m_s"):
            g.create_dataset(name, data=np.asarray(getattr(sim, name), dtype=np.float64))
        g.create_dataset("active_units", data=np.asarray(sim.active_units, dtype=np.int64))
        g.attrs["snr_db"] = sim.snr_db
        g.attrs["noise_rms_uv"] = sim.noise_rms_uv
        g.attrs["bad_channel"] = -1 if sim.bad_channel is None else int(sim.bad_channel)
        g.attrs["powerline_hz"] = float(sim.powerline_hz or 0.0)
        g.attrs["seed"] = int(sim.seed)
        g.attrs["parameters"] = json.dumps(sim.params, default=str)

    names = [f"ch{i + 1}" for i in range(sim.emg.shape[1])]
    out = [write_emg_hdf5(path, sim.emg, sim.fs, channel_names=names, grid=sim.grid, muscle=muscle,
                          aux={"excitation": sim.excitation, **(aux or {})}, provenance=provenance, extra=truth)]
    if truth_csv:
        cpath = path.with_name(path.stem + "_truth.csv")
        with atomic_write(cpath, newline="") as fh:
            for k, v in (provenance or {}).items():
                fh.write(f"# {k}: {v}\n")
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(["muscle", "unit", "sample", "time_s"])
            for i, (d, t) in enumerate(zip(sim.discharges, sim.discharge_times)):
                for s_, t_ in zip(d, t):
                    w.writerow([muscle, i, int(s_), repr(round(float(t_), 9))])
        out.append(cpath)
    return out


def read_truth(path) -> list:
    """Ground-truth discharge samples per unit from a file written by :func:`write_simulation`."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["truth"]
        units = g["discharge_unit"][()]
        samples = g["discharge_sample"][()]
        n = len(g["thresholds"])
    return [np.sort(samples[units == i]) for i in range(n)]
