"""``nmsctl analyze``: motor-unit properties, coherence and synergies of decoded units."""
from __future__ import annotations

from pathlib import Path

import click

from nmsctl.cli.common import SEED, FiniteFloat, error_boundary, info


def _range(text, what):
    from nmsctl.errors import SetupError

    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.replace(",", ":").split(":"))
    except ValueError:
        raise SetupError.at(None, None, what, f"'{text}' is not START:END in seconds (e.g. 8:24)") from None
    if not 0 <= a < b:
        raise SetupError.at(None, None, what, f"{a:g}:{b:g}: need 0 <= start < end")
    return a, b


def _unit_sets(decomposition, emg, reference):
    """(unit sets, EMG recordings by grid name or None, files read)."""
    from nmsctl.errors import SetupError
    from nmsctl.io.analysis_io import UnitSet, read_decomposition_dir
    from nmsctl.io.emg import read_emg

    inputs = []
    if reference:
        if emg is None:
            raise SetupError.at(None, None, "--reference", "needs --emg FILE (the file holding the reference decomposition)")
        rec = read_emg(emg)
        if not rec.reference:
            raise SetupError.at(Path(emg), None, None, "holds no reference decomposition; decompose it first "
                                                       "(nmsctl decompose --emg FILE -o DIR) and give DIR")
        from nmsctl.check import check_name

        muscle = check_name((rec.muscle or "reference").replace(" ", "_"), "muscle name", element="--emg")
        u = UnitSet(name=muscle, muscle=muscle, fs=rec.fs, n_samples=rec.n_samples, start_sample=0,
                    discharges=[r.astype("int64") for r in rec.reference],
                    sources=None if rec.reference_sources is None else rec.reference_sources.T,
                    grid_layout=None if rec.grid is None else rec.grid.layout,
                    ied_mm=None if rec.grid is None else rec.grid.ied_mm, source_file=str(emg))
        return [u], {u.name: rec}, [Path(emg)]
    if decomposition is None:
        raise click.UsageError("give the results directory of `nmsctl decompose` (or --emg FILE --reference)")
    sets = read_decomposition_dir(decomposition)
    d = Path(decomposition)
    inputs.append(d / "decomposition.h5" if d.is_dir() else d)
    recs = {}
    if emg is not None:
        if len(sets) > 1:
            raise SetupError.at(Path(emg), None, "--emg", f"names one file but the decomposition has {len(sets)} grids "
                                                          "(" + ", ".join(s.name for s in sets) + "); leave --emg out: "
                                                          "each grid's own file is read")
        rec = read_emg(emg)
        inputs.append(Path(emg))
        for s in sets:
            recs[s.name] = rec
    else:
        for s in sets:
            if s.source_file and Path(s.source_file).is_file():
                recs[s.name] = read_emg(s.source_file, grid=None)
                inputs.append(Path(s.source_file))
    return sets, recs, inputs


@click.group()
def analyze():
    """Analyses of decoded motor units (properties, coherence, synergies).

    \b
    nmsctl analyze units DECOMP_DIR -o OUT        rates, CoV, thresholds, MUAPs, conduction velocity
    nmsctl analyze units --emg rec.mat --reference -o OUT   the file's own reference decomposition
    nmsctl analyze coherence DECOMP_DIR -o OUT    pooled coherence within and between muscles
    nmsctl analyze synergies DECOMP_DIR -o OUT    NMF of smoothed CSTs, modules by VAF
    nmsctl analyze twitch DECOMP_DIR --properties UNITS/unit_properties.csv -o OUT
                                                  motor-unit-specific twitch activation (mu_twitch.sto)
    """


@analyze.command()
@click.argument("decomposition", type=click.Path(exists=True), required=False)
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--emg", type=click.Path(dir_okay=False, exists=True), default=None,
              help="EMG file (templates, force); default: the file named in the decomposition.")
@click.option("--reference", is_flag=True, help="Analyse the reference decomposition stored in --emg.")
@click.option("--mvc", type=FiniteFloat(min=0, min_open=True), default=None, help="Force that is 100 %% (default: the record's maximum).")
@click.option("--plateau", default=None, help="Steady state START:END (s); default: force >= 90 %% of its maximum.")
@click.option("--fibre-axis", type=click.Choice(["rows", "columns"]), default="rows",
              help="Fibres along the grid's rows index (default, the long side of a 13x5 grid) or its columns.")
@click.option("--max-isi", type=FiniteFloat(min=0, min_open=True), default=None, help="Leave intervals longer than this (s) out of the rates.")
@click.pass_context
@error_boundary
def units(ctx, decomposition, output, emg, reference, mvc, plateau, fibre_axis, max_isi):
    """Per-unit properties: unit_properties.csv and muap_templates.h5."""
    import h5py
    import numpy as np
    import pandas as pd

    from nmsctl.analysis.units import plateau_from_force, unit_properties
    from nmsctl.io.analysis_io import write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.io.emg import GridLayout
    from nmsctl.provenance import provenance

    pl_s = _range(plateau, "--plateau")
    sets, recs, inputs = _unit_sets(decomposition, emg, reference)
    prov = provenance(None, inputs, {"command_kind": "analyze units"})
    frames, templates = [], {}
    for s in sets:
        rec = recs.get(s.name)
        a = s.start_sample
        force = None if rec is None or rec.force is None else rec.force[a:a + s.n_samples]
        grid = GridLayout(np.asarray(s.grid_layout), s.ied_mm) if s.grid_layout is not None else (
            rec.grid if rec is not None else None)
        if pl_s is not None:
            pl = (int(pl_s[0] * s.fs) - a, int(pl_s[1] * s.fs) - a)
        elif force is not None:
            pl = plateau_from_force(force, s.fs)
        else:
            pl = None
        df = unit_properties(s.local(), s.fs, emg=None if rec is None else rec.emg[a:a + s.n_samples], grid=grid,
                             force=force, mvc=mvc, plateau=pl, sources=s.sources,
                             fibre_axis=0 if fibre_axis == "rows" else 1, max_isi_s=max_isi)
        templates[s.name] = df.attrs.pop("templates")
        df.insert(0, "unit", np.arange(len(df)))
        df.insert(0, "grid", s.name)  # (units are numbered per grid)
        df.insert(0, "muscle", s.muscle)
        if pl is not None:
            df["plateau_start_s"], df["plateau_end_s"] = (pl[0] + a) / s.fs, (pl[1] + a) / s.fs
        frames.append(df)
        info(ctx, f"{s.name}: {len(df)} units" + ("" if rec is not None else " (no EMG: no MUAP/conduction velocity)"))
    table = pd.concat(frames, ignore_index=True)
    with results_transaction(output, command="analyze units", inputs=inputs) as stage:
        write_csv(stage / "unit_properties.csv", table, prov)
        with h5py.File(stage / "muap_templates.h5", "w") as f:
            for k, v in prov.items():
                f.attrs[f"provenance:{k}"] = str(v)
            for name, t in templates.items():
                if t is not None:
                    ds = f.create_dataset(name, data=t.astype(np.float32), compression="gzip", shuffle=True)
                    ds.attrs["description"] = "spike-triggered average of the band-passed EMG (units x channels x samples)"
                    ds.attrs["unit"] = "uV"
    info(ctx, f"wrote {output}")


@analyze.command()
@click.argument("decomposition", type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--window", type=FiniteFloat(min=0.05, max=60.0), default=1.0, show_default=True, help="Welch segment (s).")
@click.option("--iterations", type=click.IntRange(min=1, max=100000), default=100, show_default=True, help="Random splits averaged.")
@click.option("--group-size", type=click.IntRange(min=1), default=None, help="Units per group (default: as many as possible).")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--alpha", type=FiniteFloat(min=0, max=1, min_open=True, max_open=True), default=0.95, show_default=True, help="Confidence of the confidence level.")
@click.pass_context
@error_boundary
def coherence(ctx, decomposition, output, window, iterations, group_size, seed, alpha):
    """Pooled coherence within each muscle and between muscle pairs: coherence.csv, coherence_bands.csv."""
    import itertools

    import pandas as pd

    from nmsctl.analysis.coherence import pooled_coherence
    from nmsctl.errors import DataFileError, Issue
    from nmsctl.io.analysis_io import pool_by_muscle, read_decomposition_dir, write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.provenance import provenance

    d = Path(decomposition)
    inputs = [d / "decomposition.h5" if d.is_dir() else d]
    # per muscle: its grids' units pooled, a unit two grids found counted once
    pools = pool_by_muscle(read_decomposition_dir(decomposition), inputs[0])
    prov = provenance(None, inputs, {"command_kind": "analyze coherence", "seed": seed})
    pairs = [(s, None) for s in pools] + list(itertools.combinations(pools, 2))
    spectra, bands = [], []
    for a, b in pairs:
        label = a.muscle if b is None else f"{a.muscle}:{b.muscle}"
        if b is None and len(a.discharges) < 2 or b is not None and min(len(a.discharges), len(b.discharges)) < 1:
            info(ctx, f"{label}: too few units, skipped")
            continue
        # between muscles: one time base (file samples) over the common span
        start = a.start_sample if b is None else max(a.start_sample, b.start_sample)
        end = a.end_sample if b is None else min(a.end_sample, b.end_sample)
        if b is not None and a.fs != b.fs:
            raise DataFileError([Issue(inputs[0], None, None, f"{label}: the muscles' grids have different sampling "
                                                              "rates; analyse them separately")])
        if end <= start:
            info(ctx, f"{label}: no common recorded span, skipped")
            continue
        ua = [x[(x >= start) & (x < end)] - start for x in a.discharges]
        ub = None if b is None else [x[(x >= start) & (x < end)] - start for x in b.discharges]
        n_units = len(ua) // 2 if ub is None else min(len(ua), len(ub))
        if group_size is not None and group_size > n_units:
            raise click.BadParameter(f"{group_size} units per group, but {label} allows at most {n_units} "
                                     "(two disjoint groups within a muscle)", param_hint="--group-size")
        if window * a.fs > end - start:
            raise click.BadParameter(f"{window:g} s is longer than the record of {label} "
                                     f"({(end - start) / a.fs:g} s)", param_hint="--window")
        r = pooled_coherence(ua, end - start, a.fs, ub, group_size=group_size, n_iter=iterations, window_s=window,
                             alpha=alpha, seed=seed)
        spectra.append(pd.DataFrame({"pair": label, "frequency_hz": r.freqs, "coherence": r.coherence,
                                     "coherence_sd": r.coherence_sd, "z": r.z, "z_corrected": r.z_corrected,
                                     "confidence_level": r.confidence_level}))
        for name, v in r.bands.items():
            bands.append({"pair": label, "band": name, **v, "confidence_level": r.confidence_level,
                          "n_segments": r.n_segments, "group_size": r.group_size, "n_iter": r.n_iter,
                          "z_bias": r.z_bias})
        info(ctx, f"{label}: groups of {r.group_size}, {r.n_segments} segments, CL {r.confidence_level:.3f}, "
                  + ", ".join(f"{k} {v['area_above_cl']:.3f}" for k, v in r.bands.items()))
    if not spectra:
        raise DataFileError([Issue(inputs[0], None, None, "no muscle has 2 units (or two muscles 1 each); nothing to do")])
    with results_transaction(output, command="analyze coherence", inputs=inputs) as stage:
        write_csv(stage / "coherence.csv", pd.concat(spectra, ignore_index=True), prov)
        write_csv(stage / "coherence_bands.csv", pd.DataFrame(bands), prov)
    info(ctx, f"wrote {output}")


@analyze.command()
@click.argument("decomposition", type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--smoothing", type=FiniteFloat(min=0, max=10, min_open=True), default=0.4, show_default=True, help="Hann window of the CSTs (s).")
@click.option("--vaf", "vaf_threshold", type=FiniteFloat(min=0, max=1, min_open=True), default=0.9, show_default=True, help="VAF threshold.")
@click.option("--muscle-vaf", type=FiniteFloat(min=0, max=1), default=0.75, show_default=True, help="Per-muscle VAF threshold.")
@click.option("--rate", type=FiniteFloat(min=1, max=100000), default=100.0, show_default=True, help="Resample the smoothed CSTs to this rate (Hz).")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.pass_context
@error_boundary
def synergies(ctx, decomposition, output, smoothing, vaf_threshold, muscle_vaf, rate, seed):
    """NMF of the muscles' smoothed CSTs: synergy_weights.csv, synergy_activations.sto, synergy_vaf.csv."""
    import numpy as np
    import pandas as pd

    from nmsctl.analysis.synergies import Synergies
    from nmsctl.errors import DataFileError, Issue
    from nmsctl.excitation import cst_excitation, cumulative_spike_train
    from nmsctl.io.analysis_io import pool_by_muscle, read_decomposition_dir, write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.io.sto import write_sto
    from nmsctl.provenance import provenance

    d = Path(decomposition)
    inputs = [d / "decomposition.h5" if d.is_dir() else d]
    # one CST per muscle: its grids' units pooled, a unit two grids found counted once
    sets = pool_by_muscle(read_decomposition_dir(decomposition), inputs[0])
    start = max(s.start_sample for s in sets)
    end = min(s.end_sample for s in sets)
    fs = sets[0].fs
    problems = [Issue(inputs[0], None, None, f"muscle '{s.muscle}' is sampled at {s.fs:g} Hz, '{sets[0].muscle}' at "
                      f"{fs:g} Hz; synergies need one time base: decompose them alike") for s in sets if s.fs != fs]
    if end - start < 2 and not problems:
        problems.append(Issue(inputs[0], None, None, "the muscles' records share no common span; synergies need "
                                                     "the muscles recorded together"))
    if problems:
        raise DataFileError(problems)
    cols = []
    for s in sets:
        cst = cumulative_spike_train([x[(x >= start) & (x < end)] - start for x in s.discharges], end - start)
        cols.append(cst_excitation(cst, fs, smoothing_s=smoothing)[:, 0])
    step = max(1, int(round(fs / rate)))
    X = np.array(cols)[:, ::step]
    model = Synergies(vaf_threshold=vaf_threshold, muscle_vaf_threshold=muscle_vaf, seed=seed).fit(X)
    prov = provenance(None, inputs, {"command_kind": "analyze synergies", "seed": seed})
    muscles = [s.muscle for s in sets]
    t = (start + np.arange(0, end - start, step)) / fs
    with results_transaction(output, command="analyze synergies", inputs=inputs) as stage:
        w = pd.DataFrame(model.weights_, columns=[f"module{j + 1}" for j in range(model.n_modules_)])
        w.insert(0, "muscle", muscles)
        write_csv(stage / "synergy_weights.csv", w, prov)
        write_sto(stage / "synergy_activations.sto", t, model.activations_.T,
                  [f"module{j + 1}" for j in range(model.n_modules_)], name="synergy_activations", provenance=prov)
        v = pd.DataFrame({"n_modules": np.arange(1, len(model.vaf_curve_) + 1), "vaf": model.vaf_curve_,
                          "min_muscle_vaf": np.nanmin(model.muscle_vaf_curve_, axis=1)})
        write_csv(stage / "synergy_vaf.csv", v, prov)
    info(ctx, f"{model.n_modules_} modules (VAF {model.vaf_:.3f}"
              + ("" if model.threshold_reached_ else f", threshold {vaf_threshold} not reached") + f"); wrote {output}")


@analyze.command()
@click.argument("decomposition", type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--properties", type=click.Path(dir_okay=False, exists=True), required=True,
              help="unit_properties.csv of `nmsctl analyze units` (recruitment thresholds rt_pct_max).")
@click.option("--exponent", type=FiniteFloat(min=0, min_open=True), default=1.0, show_default=True,
              help="Twitch force = threshold ** exponent (1: force thresholds, Milner-Brown et al. 1973).")
@click.option("--no-saturation", is_flag=True, help="No Fuglevand rate saturation of the twitches.")
@click.pass_context
@error_boundary
def twitch(ctx, decomposition, output, properties, exponent, no_saturation):
    """Motor-unit-specific twitch activation per muscle: mu_twitch.sto, twitch_parameters.csv.

    mu_twitch.sto drives `nmsctl run` as <excitations type="muTwitch">.
    """
    import numpy as np
    import pandas as pd

    from nmsctl.errors import DataFileError, Issue
    from nmsctl.excitation import motor_unit_twitch_excitation
    from nmsctl.io.analysis_io import pool_by_muscle, read_decomposition_dir, read_unit_properties, write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.io.sto import write_sto
    from nmsctl.provenance import provenance

    sets = read_decomposition_dir(decomposition)
    d = Path(decomposition)
    inputs = [d / "decomposition.h5" if d.is_dir() else d, Path(properties)]
    props = read_unit_properties(properties)  # (names as text: a grid '1' or a muscle 'NA')
    missing = [c for c in ("muscle", "unit", "rt_pct_max") if c not in props.columns]
    if missing:
        raise DataFileError([Issue(Path(properties), 1, None, f"no column(s) {', '.join(missing)}; give the "
                                                              "unit_properties.csv of `nmsctl analyze units`")])
    fs = sets[0].fs
    if any(abs(s.fs - fs) > 1e-9 for s in sets):
        raise DataFileError([Issue(inputs[0], None, None, "grids with different sampling rates; decompose them separately")])
    start = min(s.start_sample for s in sets)
    end = max(s.start_sample + s.n_samples for s in sets)
    # per muscle: its grids' units pooled, a unit two grids found counted once (its twitch too)
    pools = pool_by_muscle(sets, inputs[0])
    by_grid = "grid" in props.columns  # (unit numbers are per grid)
    if not by_grid:
        shared = [m for m in dict.fromkeys(s.muscle for s in sets) if sum(s.muscle == m for s in sets) > 1]
        if shared:
            raise DataFileError([Issue(Path(properties), 1, None, f"no column grid, but muscle '{shared[0]}' has "
                                       "several grids (units are numbered per grid); re-run `nmsctl analyze units`")])
    discharges, labels, rts, rows = [], [], [], []
    problems = []
    for m, pool in enumerate(pools):
        for (grid, k), x in zip(pool.origins, pool.discharges):
            p = props[(props.grid == grid) if by_grid else (props.muscle == pool.muscle)]
            p = p[p.unit == k]
            if len(p) != 1 or not np.isfinite(float(p["rt_pct_max"].iloc[0])):
                why = ("listed more than once" if len(p) > 1 else
                       "no recruitment threshold; run `nmsctl analyze units` with a force channel")
                problems.append(Issue(Path(properties), None, None, f"{pool.muscle} (grid {grid}) unit {k}: {why}"))
                continue
            discharges.append(x - start)
            labels.append(m)
            rts.append(float(p["rt_pct_max"].iloc[0]))
            rows.append((pool.muscle, grid, k))
    if problems:
        raise DataFileError(problems)
    exc, P, T = motor_unit_twitch_excitation(discharges, fs, end - start, rts, unit_to_muscle=labels,
                                             n_muscles=len(pools), exponent=exponent, saturation=not no_saturation)
    prov = provenance(None, inputs, {"command_kind": "analyze twitch", "exponent": exponent,
                                     "saturation": not no_saturation})
    table = pd.DataFrame({"muscle": [r[0] for r in rows], "grid": [r[1] for r in rows], "unit": [r[2] for r in rows],
                          "rt_pct_max": rts,
                          "peak_force_rel": P, "contraction_time_s": T})
    with results_transaction(output, command="analyze twitch", inputs=inputs) as stage:
        write_sto(stage / "mu_twitch.sto", (start + np.arange(end - start)) / fs, exc, [p.muscle for p in pools],
                  name="mu_twitch", provenance=prov,
                  comments="motor-unit-specific twitch activation per muscle (sum of per-unit twitches / its maximum)")
        write_csv(stage / "twitch_parameters.csv", table, prov)
    info(ctx, f"{len(discharges)} units, {len(pools)} muscle(s); wrote {output}")


# ------------------------------------------------------------------------------ track (issue 23)
@analyze.command("track")
@click.argument("decompositions", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--threshold", type=FiniteFloat(min=0.0, max=1.0), default=0.8, show_default=True,
              help="Smallest MUAP similarity (normalised 2-D cross-correlation) of a matched pair.")
@click.option("--max-shift", type=click.IntRange(min=0, max=4), default=1, show_default=True,
              help="Largest grid displacement searched, in electrodes along each axis.")
@click.option("--max-lag", type=FiniteFloat(min=0.0, max=0.05), default=0.01, show_default=True,
              help="Largest time lag searched between two MUAPs (s).")
@click.option("--derivation", type=click.Choice(["sd", "dd", "monopolar"]), default="sd", show_default=True,
              help="Compare single or double differentials along the fibres, or monopolar MUAPs.")
@click.option("--fibre-axis", type=click.Choice(["rows", "columns"]), default="rows", show_default=True,
              help="Grid axis the fibres run along.")
@click.option("--per-unit-shift", is_flag=True,
              help="Search the grid displacement per pair of units (as openhdemg) instead of one for all units "
                   "of two recordings.")
@click.pass_context
@error_boundary
def track(ctx, decompositions, output, threshold, max_shift, max_lag, derivation, fibre_axis, per_unit_shift):
    """Follow units across decompositions of the same muscle by their MUAP shapes over the grid.

    \b
    nmsctl analyze track SESSION1_DIR SESSION2_DIR [MORE...] -o OUT
    Writes tracking.csv (matched pairs and their similarity) and tracking_similarity.csv (every
    pair of units); one summary line per pair of recordings.
    """
    import pandas as pd

    from nmsctl.analysis.tracking import grid_templates, track_units
    from nmsctl.errors import SetupError
    from nmsctl.io.analysis_io import write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.io.tracking_io import read_template_sets
    from nmsctl.provenance import provenance

    sets = read_template_sets(decompositions)
    if len(sets) < 2:
        raise SetupError.at(None, None, "DECOMPOSITIONS", f"{len(sets)} grid in {', '.join(decompositions)}: give two "
                                                          "or more decompositions (or one with several grids)")
    grids = [grid_templates(s.templates, s.layout, derivation=derivation, fibre_axis=fibre_axis) for s in sets]
    lag = int(round(max_lag * sets[0].fs))
    pairs, mats = track_units(grids, threshold=threshold, max_shift=max_shift, max_lag=lag,
                              common_shift=not per_unit_shift)
    inputs = list(dict.fromkeys(s.path for s in sets))
    prov = provenance(None, inputs, {"command_kind": "analyze track", "threshold": threshold, "max_shift": max_shift,
                                     "max_lag_s": max_lag, "derivation": derivation, "fibre_axis": fibre_axis,
                                     "common_shift": not per_unit_shift})
    fs = sets[0].fs
    table = pd.DataFrame({
        "recording_a": [sets[p.a].label for p in pairs], "unit_a": [p.unit_a for p in pairs],
        "recording_b": [sets[p.b].label for p in pairs], "unit_b": [p.unit_b for p in pairs],
        "similarity": [round(p.similarity, 6) for p in pairs], "lag_ms": [1000.0 * p.lag_samples / fs for p in pairs],
        "shift_rows": [p.shift_rows for p in pairs], "shift_columns": [p.shift_columns for p in pairs]},
        columns=["recording_a", "unit_a", "recording_b", "unit_b", "similarity", "lag_ms", "shift_rows", "shift_columns"])
    rows = [(sets[a].label, i, sets[b].label, j, float(m[i, j]))
            for (a, b), m in mats.items() for i in range(m.shape[0]) for j in range(m.shape[1])]
    full = pd.DataFrame(rows, columns=["recording_a", "unit_a", "recording_b", "unit_b", "similarity"])
    with results_transaction(output, command="analyze track", inputs=inputs) as stage:
        write_csv(stage / "tracking.csv", table, prov)
        write_csv(stage / "tracking_similarity.csv", full, prov)
    for (a, b), m in mats.items():
        got = [p for p in pairs if p.a == a and p.b == b]
        med = f", similarity median {float(pd.Series([p.similarity for p in got]).median()):.3f}" if got else ""
        if got and not per_unit_shift:
            med += f", grid displaced by {got[0].shift_rows:+d} rows, {got[0].shift_columns:+d} columns"
        info(ctx, f"{sets[a].label} ({m.shape[0]} units) - {sets[b].label} ({m.shape[1]} units): "
                  f"{len(got)} matched at >= {threshold:g}{med}")
    info(ctx, f"wrote {output}")
