"""``nmsctl simulate``: synthetic data with ground truth (``hdemg``: HD-EMG of a motor-neuron pool)."""
from __future__ import annotations

import math
from pathlib import Path

import click

from nmsctl.cli.common import SEED, FiniteFloat, error_boundary, info


@click.group()
def simulate():
    """Simulate data with ground truth."""


@simulate.command("hdemg")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), required=True,
              help="HDF5 file to write (/emg + /truth); the true discharges also go to <stem>_truth.csv.")
@click.option("--duration", type=FiniteFloat(min=1.0, max=3600.0), default=20.0, show_default=True, help="Seconds.")
@click.option("--fs", type=FiniteFloat(min=500.0, max=100000.0), default=2048.0, show_default=True, help="Sampling rate, Hz.")
@click.option("--grid", "grid_code", default="GR08MM1305", show_default=True, help="Electrode grid code.")
@click.option("--units", "n_units", type=click.IntRange(min=1, max=2000), default=40, show_default=True,
              help="Motor units in the pool under the grid.")
@click.option("--level", type=FiniteFloat(min=0.0, max=1.0, min_open=True), default=0.25, show_default=True,
              help="Plateau of the trapezoidal excitation (fraction of the excitation that recruits the whole pool).")
@click.option("--ramp", type=FiniteFloat(min=0.0), default=2.0, show_default=True, help="Ramp duration, s.")
@click.option("--snr", default="20", show_default=True, help="Signal-to-noise ratio in dB, or 'none'.")
@click.option("--powerline", type=click.Choice(["none", "50", "60"]), default="none", show_default=True,
              help="Add power-line interference.")
@click.option("--bad-channel", "bad_channel", default=None, help="Make one channel bad: its number (from 1) or 'random'.")
@click.option("--isi-cov", type=FiniteFloat(min=0.0, max=1.0), default=0.2, show_default=True,
              help="Coefficient of variation of the inter-discharge intervals.")
@click.option("--muscle", default="simulated", show_default=True, help="Muscle name stored in the file.")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Random seed (same seed, same data).")
@click.pass_context
@error_boundary
def hdemg(ctx, output, duration, fs, grid_code, n_units, level, ramp, snr, powerline, bad_channel, isi_cov, muscle, seed):
    """Simulate HD-EMG with ground-truth discharges (Fuglevand-type pool, MUAPs across the grid)."""
    from nmsctl.check import check_name
    from nmsctl.errors import InputError, Issue
    from nmsctl.io.emg import KNOWN_GRIDS, GridLayout
    from nmsctl.provenance import provenance
    from nmsctl.setup.xml import suggestion
    from nmsctl.simulate.hdemg import simulate_hdemg, write_simulation

    # the muscle name is stored in the file and later names folders and files (decompose, analyze)
    check_name(muscle, "muscle name", element="--muscle")
    grid = GridLayout.from_code(grid_code)
    if grid is None:
        raise InputError([Issue(None, None, "--grid", f"unknown grid code '{grid_code}'{suggestion(grid_code.upper(), list(KNOWN_GRIDS))} "
                                f"(known: {', '.join(KNOWN_GRIDS)})")])
    if snr.lower() == "none":
        snr_db = None
    else:
        try:
            snr_db = float(snr)
        except ValueError:
            raise InputError([Issue(None, None, "--snr", f"'{snr}' is not a number of dB or 'none'")]) from None
        if not math.isfinite(snr_db):  # NaN or inf would make the noise NaN or zero silently
            raise InputError([Issue(None, None, "--snr", f"'{snr}' is not a finite number of dB; give one, "
                                    "or 'none' for no noise")])
    n_ch = int(grid.layout.max()) + 1
    bad = None
    if bad_channel is not None:
        if bad_channel.lower() == "random":
            bad = True
        else:
            try:
                bad = int(bad_channel) - 1
            except ValueError:
                raise InputError([Issue(None, None, "--bad-channel", f"'{bad_channel}' is not a channel number or 'random'")]) from None
            if not 0 <= bad < n_ch:
                raise InputError([Issue(None, None, "--bad-channel", f"channel {bad_channel} is out of range 1..{n_ch}")])
    out = Path(output).absolute()
    if out.parent.exists() and not out.parent.is_dir():
        raise InputError([Issue(None, None, "-o", f"{out.parent} is a file, not a folder; choose another path")])
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError([Issue(None, None, "-o", f"cannot create folder {out.parent} ({e.strerror}); "
                                "choose a writable place")]) from None
    try:
        sim = simulate_hdemg(duration, fs, grid=grid, n_units=n_units, level=level, ramp_s=ramp, snr_db=snr_db,
                             powerline_hz=None if powerline == "none" else float(powerline), bad_channel=bad,
                             isi_cov=isi_cov, seed=seed)
    except ValueError as exc:  # e.g. too short for the ramps
        raise InputError([Issue(None, None, None, str(exc))]) from None
    prov = provenance(None, [], {"simulator": "nmsctl.simulate.hdemg", **{k: str(v) for k, v in sim.params.items()}})
    from nmsctl.io.commit import files_transaction

    with files_transaction(out) as stage:  # the EMG file and its _truth.csv appear together
        files = [out.parent / f.name for f in write_simulation(sim, stage / out.name, muscle=muscle, provenance=prov)]
    info(ctx, f"wrote {', '.join(str(f) for f in files)}: {sim.emg.shape[1]} channels, {duration:g} s at {fs:g} Hz, "
              f"{len(sim.active_units)} active units of {n_units}, SNR {snr}"
              + (f", bad channel {sim.bad_channel + 1}" if sim.bad_channel is not None else ""))


@simulate.command("ankle")
@click.option("-o", "--output", "output", type=click.Path(file_okay=False), required=True,
              help="Folder for ta.h5, sol.h5, gm.h5, truth_activation.sto, isometric_ik.mot, truth.json.")
@click.option("--duration", type=FiniteFloat(min=6.0, max=600.0), default=12.0, show_default=True, help="Seconds.")
@click.option("--units", "n_units", type=click.IntRange(min=5, max=500), default=40, show_default=True,
              help="Motor units per muscle.")
@click.option("--snr", type=FiniteFloat(), default=20.0, show_default=True, help="Signal-to-noise ratio in dB.")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.pass_context
@error_boundary
def ankle(ctx, output, duration, n_units, snr, seed):
    """The chapter's example: HD-EMG of tibialis anterior, soleus and medial gastrocnemius with ground truth."""
    from nmsctl.provenance import provenance
    from nmsctl.simulate.ankle import simulate_ankle

    prov = provenance(None, [], {"simulator": "nmsctl.simulate.ankle", "duration_s": duration, "n_units": n_units,
                                 "snr_db": snr, "seed": seed})
    from nmsctl.io.commit import results_transaction

    # the folder is a results directory like any other: built completely beside it, then swapped in
    with results_transaction(output, command="simulate ankle", where="-o") as stage:
        files = simulate_ankle(stage, duration_s=duration, n_units=n_units, snr_db=snr, seed=seed, provenance=prov)
    info(ctx, f"wrote {len(files)} files to {output}")
