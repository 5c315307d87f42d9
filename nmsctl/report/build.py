"""Assemble the trial and cohort pages and the metric tables from run results."""
from __future__ import annotations

import csv
import math
from collections import Counter
from pathlib import Path

import numpy as np

from nmsctl.cycles import find_cycles, normalise_cycles
from nmsctl.report import figures as F
from nmsctl.report.html import (
    esc,
    figure,
    fmt,
    num_cell,
    page,
    provenance_table,
    window_figures,
)
from nmsctl.report.names import dof_label, sign_note

METRIC_KEYS = ("r2", "rmse", "nrmse", "pearson_r", "n_frames")
CSV_FIELDS = ["run", "trial", "dof", "r2", "rmse_nm", "nrmse", "pearson_r", "n_frames"]
MAX_WINDOWS = 6


def metric_rows(run) -> list[dict]:
    """One row per trial and DOF from ``metrics.json`` (numbers only, NaN where undefined)."""
    rows = []
    for tname, t in run.metrics.get("trials", {}).items():
        for dof, m in (t.get("dofs") or {}).items():
            rows.append({"run": run.name, "trial": tname, "dof": dof,
                         "r2": _f(m.get("r2")), "rmse_nm": _f(m.get("rmse")), "nrmse": _f(m.get("nrmse")),
                         "pearson_r": _f(m.get("pearson_r")), "n_frames": int(m.get("n_frames", 0))})
    return rows


def _f(v):
    return float("nan") if v is None else float(v)


def cohort_stats(rows) -> list[dict]:
    """Per DOF: count, mean and sample sd of R², RMSE, NRMSE and r over runs and trials."""
    out = []
    for dof in sorted({r["dof"] for r in rows}, key=lambda d: [r["dof"] for r in rows].index(d)):
        sel = [r for r in rows if r["dof"] == dof]
        rec = {"dof": dof, "n": len(sel)}
        for k in ("r2", "rmse_nm", "nrmse", "pearson_r"):
            v = np.array([r[k] for r in sel], float)
            v = v[np.isfinite(v)]
            rec[f"{k}_mean"] = float(v.mean()) if v.size else float("nan")
            rec[f"{k}_sd"] = float(v.std(ddof=1)) if v.size > 1 else float("nan")
        out.append(rec)
    return out


CALIBRATION_CSV_FIELDS = ["calibration", "dof", "heldout_r2", "heldout_rmse_nm", "heldout_n_trials", "heldout_kind",
                          "fit_r2", "fit_rmse_nm", "fit_n_trials", "objective", "evaluations", "seconds",
                          "n_parameters", "at_bound", "not_identifiable", "unstable_across_trials"]


def calibration_rows(cal: dict, name: str) -> list[dict]:
    """One row per calibrated DOF of a ``calibration.json``: held-out R²/RMSE (leave-one-trial-out
    means, else the validation trials' means; NaN without validation), the fit on the calibration
    trials (the last step fitting the DOF, mean over its trials), and per calibration the final
    objective, evaluations, seconds and the counts of parameters at a bound, not identifiable
    (Jacobian, any step) and not determined across trials (jackknife over the folds).
    """
    steps = cal.get("steps") or []
    val = cal.get("validation") or {}
    held, kind = {}, ""
    for key in ("leave_one_trial_out_mean", "validation_trials_mean"):
        if val.get(key):
            held, kind = val[key], key.replace("_mean", "")
            break
    last_step = {}  # DOF -> the last step that fitted it
    for st in steps:
        for dofs in (st.get("metrics_after") or {}).values():
            for dof in dofs:
                last_step[dof] = st
    labels = {}
    for st in steps:
        for p in st.get("parameters") or []:
            labels[p["parameter"]] = p
    unident = {q["parameter"] for st in steps for q in (st.get("identifiability") or {}).get("parameters") or []
               if q.get("identifiable") is False}
    stab = val.get("parameter_stability") or {}
    common = {"calibration": name, "objective": _f(steps[-1].get("objective")) if steps else float("nan"),
              "evaluations": int(sum(st.get("n_evaluations") or 0 for st in steps)),
              "seconds": _f(cal.get("seconds")), "n_parameters": len(labels),
              "at_bound": sum(bool(p.get("at_bound")) for p in labels.values()), "not_identifiable": len(unident),
              "unstable_across_trials": len(stab.get("unstable") or []) if stab else float("nan")}
    rows = []
    for dof in dict.fromkeys(list(last_step) + list(held)):
        per = [m[dof] for m in ((last_step.get(dof) or {}).get("metrics_after") or {}).values() if dof in m]
        h = held.get(dof) or {}
        rows.append(dict(common, dof=dof, heldout_r2=_f(h.get("r2")), heldout_rmse_nm=_f(h.get("rmse")),
                         heldout_n_trials=int(h.get("n_trials") or 0), heldout_kind=kind if h else "",
                         fit_r2=_mean([m.get("r2") for m in per]), fit_rmse_nm=_mean([m.get("rmse") for m in per]),
                         fit_n_trials=len(per)))
    return rows


def _mean(values) -> float:
    v = np.array([_f(x) for x in values], float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def calibrations_section(rows) -> tuple[str, str, str]:
    """The cohort page's calibrations: per calibration and DOF held out and fit, and per DOF the
    mean ± sd of the held-out R² over the calibrations.
    """
    tr = "".join(
        f'<tr><td class="l">{esc(r["calibration"])}</td><td class="l">{esc(dof_label(r["dof"]))}</td>'
        + num_cell(r["heldout_r2"], f'cal/{r["calibration"]}/{r["dof"]}/heldout_r2')
        + num_cell(r["heldout_rmse_nm"], f'cal/{r["calibration"]}/{r["dof"]}/heldout_rmse', 2)
        + f'<td class="l">{esc(r["heldout_kind"].replace("_", " "))}</td>'
        + num_cell(r["fit_r2"], f'cal/{r["calibration"]}/{r["dof"]}/fit_r2')
        + f'<td>{r["at_bound"]} / {r["n_parameters"]}</td><td>{r["not_identifiable"]}</td>'
        f'<td>{fmt(r["unstable_across_trials"])}</td><td>{fmt(r["seconds"], 1)}</td></tr>' for r in rows)
    table = ('<table class="calibrations"><tr><th class="l">calibration</th><th class="l">DOF</th><th>held-out R²</th>'
             '<th>held-out RMSE (N·m)</th><th class="l">held out by</th><th>fit R²</th><th>at a bound</th>'
             f'<th>not identifiable</th><th>not determined across trials</th><th>s</th></tr>{tr}</table>')
    summ = []
    for dof in dict.fromkeys(r["dof"] for r in rows):
        v = np.array([r["heldout_r2"] for r in rows if r["dof"] == dof], float)
        v = v[np.isfinite(v)]
        summ.append(f'<tr><td class="l">{esc(dof_label(dof))}</td><td>{v.size}</td>'
                    f'<td>{fmt(float(v.mean()) if v.size else None)} ± {fmt(float(v.std(ddof=1)) if v.size > 1 else None)}</td></tr>')
    head = ('<p class="note">one row per calibration and DOF (calibrations.csv); held out: the leave-one-trial-out '
            'mean, else the validation trials\' mean</p><table><tr><th class="l">DOF</th><th>calibrations with a '
            f'held-out score</th><th>held-out R² mean ± sd</th></tr>{"".join(summ)}</table>')
    return ("calibrations", "calibrations", head + table)


def write_csv(path: Path, rows, fields) -> None:
    """Plain numeric CSV (``repr`` precision, empty cell for NaN) that pandas reads without options."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if isinstance(r[k], float) and not math.isfinite(r[k]) else r[k]) for k in fields})


# ---------------------------------------------------------------------------------------------
def trial_cycles(trial, events=None):
    """(cycles (c, 2), how they were found) for a trial; empty when none.

    ``events``: cycle start times (s) for this trial, or None to detect cycles from the angles
    (:func:`nmsctl.cycles.find_cycles`, which calibration's cycle bootstrap uses too).
    """
    cycles, how = find_cycles(trial["time"], trial.get("joint_angles"), trial["dofs"], events)
    if events is None and len(cycles) == 0 and trial.get("joint_angles") is not None:
        how += " (give --events to set them)"
    return cycles, how


def dof_groups(trial):
    """DOF groups with their spanning MTUs; DOFs spanned by the same MTUs are merged."""
    arms = trial.get("moment_arms")
    groups = []
    for k, dof in enumerate(trial["dofs"]):
        idx = (tuple(np.flatnonzero(np.any(arms[:, :, k] != 0, axis=0))) if arms is not None
               else tuple(range(len(trial["mtus"]))))
        for g in groups:
            if g[1] == idx:
                g[0].append(dof)
                break
        else:
            groups.append(([dof], idx))
    return groups


def _windows(t, length):
    t0, t1 = float(t[0]), float(t[-1])
    if t1 - t0 <= length * 1.05:
        return [(t0, t1)]
    # at most MAX_WINDOWS windows: longer ones on long trials, so the whole trial stays covered
    n = min(MAX_WINDOWS, int(np.ceil((t1 - t0) / length)))
    length = max(length, (t1 - t0) / n)
    return [(t0 + i * length, min(t1, t0 + (i + 1) * length)) for i in range(n)]


def trial_sections(run, tname, trial, *, events=None, window_s=6.0, calibration=None):
    """Sections (anchor, heading, html) of one trial."""
    t = trial["time"]
    dofs = trial["dofs"]
    tm = run.metrics.get("trials", {}).get(tname, {})
    mdofs = tm.get("dofs") or {}
    rec = trial.get("recorded_moments")
    pred = trial["joint_moments"]
    cycles, cyc_note = trial_cycles(trial, events)
    use_c = len(cycles) >= 2
    pct = np.linspace(0, 100, 101)
    a = f"{run.name}-{tname}"
    secs = []
    # --- metrics + moments
    rows = []
    for dof in dofs:
        m = mdofs.get(dof)
        if m is None:
            continue
        key = f"{run.name}/{tname}/{dof}"
        rows.append(f'<tr><td class="l">{esc(dof_label(dof))}</td>' + "".join(
            num_cell(m.get(k), f"{key}/{k}", 0 if k == "n_frames" else (2 if k == "rmse" else 3))
            for k in METRIC_KEYS) + "</tr>")
    table = ('<table class="metrics" data-run="{}" data-trial="{}"><tr><th class="l">DOF</th><th>R²</th>'
             '<th>RMSE (N·m)</th><th>NRMSE</th><th>Pearson r</th><th>frames</th></tr>{}</table>'.format(esc(run.name), esc(tname), "".join(rows))) if rows else '<p class="note">no inverse dynamics: no scores</p>'
    band = None
    if "joint_moments_lower" in trial and "joint_moments_upper" in trial:
        band = (trial["joint_moments_lower"], trial["joint_moments_upper"])
    pband = None
    if ("joint_moments_prediction_lower" in trial and "joint_moments_prediction_upper" in trial
            and np.isfinite(trial["joint_moments_prediction_lower"]).any()):  # NaN for every DOF: none drawn
        pband = (trial["joint_moments_prediction_lower"], trial["joint_moments_prediction_upper"])
    wins = _windows(t, window_s)
    uris = [F.to_data_uri(F.moments_time(t, pred, rec, dofs, mdofs, w, band=band, prediction_band=pband))
            for w in wins]
    signs = "; ".join(f"{dof_label(d)}: {sign_note(d)}" for d in dofs)
    inner = table + ('<p class="note">NRMSE = RMSE / range of the inverse-dynamics moment. Signs: a positive moment '
                     f"acts about the coordinate's positive direction (OpenSim) — {esc(signs)}.</p>")
    if band is not None:
        inner += ('<p class="note">Shaded: the calibration bootstrap band (pointwise quantiles over the '
                  "bootstrap calibrations). It is the spread caused by which data the calibration got and which "
                  "optimum it found, not a prediction interval for the recorded moment.</p>")
    if pband is not None:
        inner += ('<p class="note">Dashed: the prediction band — the bootstrap predictions plus the pooled '
                  "residuals of each bootstrap calibration on the trials or cycles it did not draw and on those it "
                  "fitted (Efron's .632 blend; the fitted ones only when nothing was left out), relative to the "
                  "predicted moment's size at each frame (|moment| + a floor): an estimate of where an unseen trial's recorded moment "
                  "lies, assuming the same relative error distribution at every frame (DOFs without residuals have "
                  "none).</p>")
    inner += window_figures(uris, wins, f"{a}-moments-time", "joint moments: nmsctl (red) vs inverse dynamics (black), time view")
    if use_c:
        pc = normalise_cycles(t, pred, cycles)
        rc = normalise_cycles(t, rec, cycles) if rec is not None else None
        bc = tuple(normalise_cycles(t, edge, cycles) for edge in band) if band is not None else None
        inner += figure(F.to_data_uri(F.moments_cycles(pct, pc, rc, dofs, len(cycles), cyc_note, band_c=bc)),
                        f"{a}-moments-cycles", f"joint moments over the gait cycle, mean ± sd of {len(cycles)} cycles")
    inner += f'<p class="note">{esc(cyc_note)}' + (f" ({len(cycles)} cycles, {np.mean(np.diff(cycles, axis=1)):.2f} s mean)" if use_c else "") + "</p>"
    secs.append((f"{a}-moments", f"{tname}: joint moments", inner))
    # --- activations / excitations by DOF group, forces, fibre lengths
    if use_c:
        xs, xlabel = pct, "gait cycle (%)"
        norm = lambda v: normalise_cycles(t, v, cycles)  # noqa: E731
    else:
        w = wins[0]
        sel = (t >= w[0]) & (t <= w[1])
        xs, xlabel = t[sel], "time (s)"
        norm = lambda v: v[sel]  # noqa: E731
    view = f"mean ± sd over {len(cycles)} cycles" if use_c else f"{wins[0][0]:.1f}–{wins[0][1]:.1f} s"
    mtus = trial["mtus"]
    inner = ""
    for gdofs, idx in dof_groups(trial):
        if not idx:
            continue
        names = [mtus[j] for j in idx]
        sub = list(idx)
        act = norm(trial["activation"][:, sub]) if "activation" in trial else None
        exc = norm(trial["excitation"][:, sub]) if "excitation" in trial else None
        if act is None:
            continue
        title = "MTUs spanning " + ", ".join(dof_label(d) for d in gdofs) + f" — {view}"
        fid = f"{a}-activations-{'-'.join(gdofs)}"
        inner += figure(F.to_data_uri(F.small_multiples(xs, act, names, xlabel=xlabel, ylabel="activation (0–1)",
                                                       title=title, overlay=exc, ylim=(0, 1), cycles=use_c,
                                                       overlay_label="excitation", series_label="activation")),
                        fid, "activation (blue) and excitation (grey) " + title)
    if inner:
        secs.append((f"{a}-activations", f"{tname}: activations and excitations by DOF", inner))
    # --- closed-loop modes: recorded vs adjusted (tracked) or synthesised (predicted) excitations
    role = trial.get("closed_loop_role")
    if role is not None and "closed_loop_excitation" in trial and np.any(np.asarray(role) > 0):
        free = [int(j) for j in np.flatnonzero(np.asarray(role) > 0)]
        names = [f"{mtus[j]} ({'adjusted' if role[j] == 1 else 'synthesised'})" for j in free]
        rec_e = norm(trial["excitation"][:, free]) if "excitation" in trial else None
        title = f"closed-loop excitations — {view}"
        inner = figure(F.to_data_uri(F.small_multiples(xs, norm(trial["closed_loop_excitation"][:, free]), names,
                                                      xlabel=xlabel, ylabel="excitation (0–1)", title=title,
                                                      overlay=rec_e, ylim=(0, 1), cycles=use_c,
                                                      overlay_label="recorded", series_label="closed loop")),
                       f"{a}-closed-loop", "recorded (grey) vs closed-loop (blue) excitations of the adjusted and "
                       "synthesised MTUs")
        secs.append((f"{a}-closed-loop", f"{tname}: closed-loop excitations", inner))
    inner = ""
    if "force" in trial:
        inner += figure(F.to_data_uri(F.small_multiples(xs, norm(trial["force"]), mtus, xlabel=xlabel,
                                                       ylabel="force (N)", title=f"MTU forces — {view}", cycles=use_c)),
                        f"{a}-forces", "MTU (tendon) forces")
    if "norm_fibre_length" in trial:
        inner += figure(F.to_data_uri(F.small_multiples(
            xs, norm(trial["norm_fibre_length"]), mtus, xlabel=xlabel, ylabel="l / l0", band=(0.5, 1.5), cycles=use_c,
            title=f"normalised fibre lengths — {view}; shaded: 0.5–1.5 l0, the domain of the active force–length curve")),
            f"{a}-fibre-lengths", "normalised fibre lengths with the active force–length domain shaded")
    if inner:
        secs.append((f"{a}-mtu", f"{tname}: muscle forces and fibre lengths", inner))
    # --- stiffness and co-activation
    inner = ""
    js, ci = trial.get("joint_stiffness"), trial.get("coactivation_index")
    if js is not None:
        inner += figure(F.to_data_uri(F.stiffness_coactivation(xs, norm(js), norm(ci) if ci is not None else None,
                                                              dofs, cycles=use_c, xlabel=xlabel)),
                        f"{a}-joint-stiffness", f"joint stiffness (Eq. 6) and co-activation index — {view}")
    if "mtu_stiffness" in trial:
        inner += figure(F.to_data_uri(F.small_multiples(xs, norm(trial["mtu_stiffness"]) / 1e3, mtus, xlabel=xlabel,
                                                       ylabel="K_MTU (kN/m)", title=f"MTU stiffness (Eq. 4) — {view}",
                                                       cycles=use_c)),
                        f"{a}-mtu-stiffness", "MTU stiffness, fibre and tendon in series")
    if inner:
        secs.append((f"{a}-stiffness", f"{tname}: stiffness and co-activation", inner))
    # --- how the excitations were made: file, envelope pipeline, normalisation divisors
    ex = tm.get("excitations")
    if isinstance(ex, dict) and ex:
        secs.append((f"{a}-excitations", f"{tname}: excitations", excitations_html(ex)))
    # --- warnings
    warns = Counter(tm.get("warnings") or trial.get("warnings") or [])
    nf = int(tm.get("n_failed_equilibria", trial.get("n_failed_equilibria", 0)) or 0)
    inner = "".join(f'<div class="warn">{esc(w)}{f" (× {c})" if c > 1 else ""}</div>' for w, c in warns.items())
    if nf and not any("equilibrium" in w for w in warns):
        inner += f'<div class="warn">tendon equilibrium had no root on {nf} MTU-frames (stiff tendon used there)</div>'
    secs.append((f"{a}-warnings", f"{tname}: warnings", inner or '<p class="note">none</p>'))
    return secs


def excitations_html(ex: dict) -> str:
    """The excitations' source, envelope pipeline, normalisation divisors and unmapped MTUs of a trial."""
    out = f'<p>{esc(str(ex.get("type", "?")))} excitations from <code>{esc(str(ex.get("file", "?")))}</code>'
    c3d = ex.get("c3d")
    if isinstance(c3d, dict):
        out += (f' (C3D, {esc(str(c3d.get("format", "")))}, analog rate {esc(fmt(c3d.get("analog_rate_hz")))} Hz, '
                f'first frame {esc(str(c3d.get("first_frame", "?")))} at {esc(fmt(c3d.get("first_sample_time_s")))} s; '
                'values in V)')
    out += "</p>"
    env = ex.get("envelope")
    if isinstance(env, dict):
        out += ('<p>envelope: ' + ", ".join(f"{esc(str(k))} {esc(str(v))}" for k, v in env.items()) + "</p>")
    norm = ex.get("normalisation")
    if isinstance(norm, dict):
        rows = "".join(f'<tr><td class="l">{esc(ch)}</td><td>{c["divisor"]:.4g}</td>'
                       f'<td class="l">{esc(c["unit"])}</td><td>{c["trial_peak_over_divisor"]:.3g}</td>'
                       f'<td class="l">{esc(c["source"])}</td></tr>'
                       for ch, c in (norm.get("channels") or {}).items())
        out += (f'<p>normalisation: method {esc(str(norm.get("method", "?")))}; each channel\'s envelope divided by '
                'its divisor</p><table class="metrics"><tr><th class="l">channel</th><th>divisor</th>'
                '<th class="l">unit</th><th>trial peak / divisor</th><th class="l">source</th></tr>' + rows
                + "</table>")
    un = ex.get("unmapped_mtus")
    if isinstance(un, dict) and un.get("mtus"):
        out += (f'<p>{len(un["mtus"])} MTUs without an EMG channel (policy {esc(str(un.get("policy")))}): '
                + esc(", ".join(un["mtus"])) + "</p>")
    return out


def calibration_section(cal) -> tuple[str, str, str]:
    """The calibration section of a page (objective history, parameters, identifiability, held-out scores): ``(id, title, html)``."""
    inner = f'<div class="warn">{esc(cal["_warning"])}</div>' if cal.get("_warning") else ""
    inner += f'<p class="note">from <code>{esc(cal.get("_path", ""))}</code>; optimiser {esc(str(cal.get("optimizer", "")))}, {fmt(cal.get("seconds"), 1)} s</p>'
    kappa = cal.get("force_velocity_scale", 1.0)
    total = cal.get("model_force_velocity_scale", kappa)  # with a model scaled already: the product
    if kappa is not None and kappa != 1.0:
        inner += (f'<p class="note">force–velocity curve pulled toward 1 before calibrating: 1 + {fmt(total, 3)} '
                  "(fv − 1) (<code>&lt;forceVelocityScale&gt;</code>" +
                  (f" {fmt(kappa, 3)} in the setup, on a model scaled already" if total != kappa else "") +
                  "); the calibrated model carries that curve</p>")
    for st in cal.get("steps", []):
        inner += (f"<h3>step {esc(str(st.get('name')))}: objective {fmt(st.get('objective_start'), 4)} → "
                  f"{fmt(st.get('objective'), 4)} in {st.get('n_evaluations')} evaluations</h3>")
        if st.get("history"):
            inner += figure(F.to_data_uri(F.objective_history(st["history"])), f"calibration-history-{st.get('name')}",
                            "objective history")
        rows = []
        for p in st.get("parameters", []):
            cls = ' class="bound"' if p.get("at_bound") else ""
            rows.append(f'<tr{cls}><td class="l">{esc(p["parameter"])}</td><td>{fmt(p.get("start"), 4)}</td>'
                        f'<td>{fmt(p.get("value"), 4)}</td><td>{fmt(p.get("lower"), 4)}</td><td>{fmt(p.get("upper"), 4)}</td>'
                        f'<td class="l">{"at a bound" if p.get("at_bound") else ""}</td></tr>')
        nb = sum(bool(p.get("at_bound")) for p in st.get("parameters", []))
        inner += (f'<p class="note">{nb} of {len(rows)} parameters at a bound (highlighted): widen the range or '
                  "question the model there.</p>" if nb else "")
        inner += ('<table><tr><th class="l">parameter</th><th>start</th><th>calibrated</th><th>lower</th><th>upper</th>'
                  f'<th class="l"></th></tr>{"".join(rows)}</table>')
        before, after = st.get("metrics_before") or {}, st.get("metrics_after") or {}
        r = []
        for tr, dd in after.items():
            for dof, m in dd.items():
                b = (before.get(tr) or {}).get(dof, {})
                r.append(f'<tr><td class="l">{esc(tr)}</td><td class="l">{esc(dof)}</td><td>{fmt(b.get("r2"))}</td>'
                         f'<td>{fmt(m.get("r2"))}</td><td>{fmt(b.get("rmse"), 2)}</td><td>{fmt(m.get("rmse"), 2)}</td></tr>')
        if r:
            inner += ('<h3>calibration trials, before → after</h3><table><tr><th class="l">trial</th><th class="l">DOF</th>'
                      f'<th>R² before</th><th>R² after</th><th>RMSE before</th><th>RMSE after</th></tr>{"".join(r)}</table>')
        ident = st.get("identifiability") or {}
        if ident.get("parameters"):
            bad = [q for q in ident["parameters"] if not q.get("identifiable", True)]
            rows = "".join(f'<tr><td class="l">{esc(q["parameter"])}</td><td>{fmt(q.get("sensitivity"), 4)}</td>'
                           f'<td class="l">{esc(str(q.get("most_correlated_with") or ""))}</td>'
                           f'<td>{fmt(q.get("correlation"), 2)}</td></tr>' for q in bad)
            inner += (f'<h3>identifiability: rank {ident.get("rank")} of {ident.get("n_parameters")}, condition '
                      f'number {fmt(ident.get("condition_number"), 3)}</h3><p class="note">{len(bad)} parameters the '
                      "data cannot separate (relative sensitivity below "
                      f'{fmt(ident.get("sensitivity_limit"), 4)} or |correlation| above '
                      f'{fmt(ident.get("correlation_limit"), 2)} with another parameter)</p>')
            if rows:
                inner += ('<table class="identifiability"><tr><th class="l">parameter</th><th>sensitivity</th>'
                          f'<th class="l">most correlated with</th><th>correlation</th></tr>{rows}</table>')
    inner += plausibility_table(cal.get("plausibility") or {})
    inner += validation_tables(cal.get("validation") or {})
    boot = cal.get("bootstrap")
    if boot:
        inner += (f'<h3>uncertainty</h3><p class="note">{len(boot.get("replicates", []))} bootstrap replicate '
                  f'calibrations ({esc(str(boot.get("method", "")))}), {fmt(100 * boot.get("level", 0.95), 0)} % bands '
                  "in the results of <code>nmsctl run --model</code> of this calibration</p>")
        inner += _bootstrap_units(boot)
    if not cal.get("validation") and not boot:
        inner += '<p class="note">no cross-validation or uncertainty in this calibration.json</p>'
    return ("calibration", "calibration", inner)


def _bootstrap_units(boot: dict) -> str:
    """What the bootstrap resampled: per trial its gait cycles (count, how they were found, frames
    inside and outside them), or the trials each replicate drew.
    """
    if boot.get("over") == "cycles" and boot.get("cycles"):
        rows = "".join(
            f'<tr><td class="l">{esc(t)}</td><td>{len(c.get("boundaries_s", []))}</td><td class="l">{esc(str(c.get("how", "")))}</td>'
            f'<td>{c.get("frames_in_cycles", "")}</td><td>{c.get("frames_outside_cycles_weight_1", "")}</td></tr>'
            for t, c in boot["cycles"].items())
        return ('<table class="bootstrap-units"><tr><th class="l">trial</th><th>cycles resampled</th>'
                '<th class="l">cycles from</th><th>frames in cycles</th><th>frames outside (weight 1)</th></tr>'
                f"{rows}</table>")
    drawn = [r.get("trials") for r in boot.get("replicates", []) if r.get("trials")]
    if drawn:
        names = sorted({t for d in drawn for t in d})
        counts = ", ".join(f"{esc(t)} {sum(d.count(t) for d in drawn)}" for t in names)
        return f'<p class="note">trials drawn over the {len(drawn)} replicates (with repetition): {counts}</p>'
    return ""


def plausibility_table(pl: dict) -> str:
    """The calibrated muscles' plausibility (``calibration.json``'s ``plausibility``): its warnings
    and, per MTU, the fibre operating range, the peak passive force and the passive share.
    """
    if not pl.get("mtus"):
        return ""
    warns = "".join(f"<li>{esc(w)}</li>" for w in pl.get("warnings", []))
    rows = "".join(f'<tr><td class="l">{esc(r["mtu"])}</td><td>{fmt(r.get("fibre_length_p01"), 2)}–'
                   f'{fmt(r.get("fibre_length_p99"), 2)}</td><td>{fmt(r.get("passive_peak_n"), 0)}</td>'
                   f'<td>{fmt(r.get("passive_peak_share"), 2)}</td><td>{fmt(r.get("activation_at_passive_peak"), 2)}</td>'
                   f'<td>{fmt(r.get("passive_share"), 2)}</td></tr>' for r in pl["mtus"])
    return (f'<h3>plausibility of the calibrated muscles</h3><p class="note">over the calibration trials; warnings '
            f'when fibres leave {fmt(pl["limits"]["fibre_warn_band"][0], 1)}–{fmt(pl["limits"]["fibre_warn_band"][1], 1)} '
            f'l0 (1st–99th percentile), passive force exceeds {fmt(pl["limits"]["passive_peak_limit"], 2)} F_iso or '
            f'{fmt(100 * pl["limits"]["passive_share_limit"], 0)} % of the force, or parameters end at a bound</p>'
            + (f'<ul class="plausibility-warnings">{warns}</ul>' if warns else '<p class="note">no warnings</p>')
            + '<table class="plausibility"><tr><th class="l">MTU</th><th>l/l0 (1–99 %)</th><th>peak passive (N)</th>'
              f'<th>× F_iso</th><th>activation there</th><th>passive share</th></tr>{rows}</table>')


def validation_tables(val: dict) -> str:
    """Held-out R² and RMSE per trial and DOF (named validation trials, leave-one-trial-out), and the
    coverage of the bootstrap band on held-out frames, from ``calibration.json``'s ``validation``.
    """
    out = ""
    titles = {"validation_trials": "held-out validation trials (the calibrated model)",
              "leave_one_trial_out": "leave-one-trial-out (each trial predicted by a calibration on the others)"}
    for key, title in titles.items():
        per = val.get(key)
        if not per:
            continue
        rows = "".join(f'<tr><td class="l">{esc(tr)}</td><td class="l">{esc(dof_label(dof))}</td>'
                       f'<td>{fmt(m.get("r2"))}</td><td>{fmt(m.get("rmse"), 2)}</td></tr>'
                       for tr, dofs in per.items() for dof, m in dofs.items())
        mean = val.get(f"{key}_mean") or {}
        rows += "".join(f'<tr class="mean"><td class="l">mean of {m.get("n_trials")}</td>'
                        f'<td class="l">{esc(dof_label(dof))}</td><td>{fmt(m.get("r2"))}</td>'
                        f'<td>{fmt(m.get("rmse"), 2)}</td></tr>' for dof, m in mean.items())
        out += (f'<h3>{esc(title)}</h3><table class="validation" data-kind="{key}"><tr><th class="l">trial</th>'
                f'<th class="l">DOF</th><th>R²</th><th>RMSE (N·m)</th></tr>{rows}</table>')
    stab = val.get("parameter_stability")
    if stab and stab.get("unstable"):
        rows = "".join(f'<tr><td class="l">{esc(p["parameter"])}</td><td>{fmt(p.get("value"), 4)}</td>'
                       f'<td>± {fmt(1.96 * p.get("jackknife_std_error", math.nan), 3)}</td><td>{fmt(p.get("fold_min"), 4)} … '
                       f'{fmt(p.get("fold_max"), 4)}</td><td>[{fmt(p.get("lower"), 4)}, {fmt(p.get("upper"), 4)}]</td></tr>'
                       for p in stab.get("parameters", []) if not p["stable"])
        n_par = len(stab.get("parameters", []))
        limit = stab.get("interval_limit")
        out += (f'<h3>not determined across trials: {len(stab["unstable"])} of {n_par} parameters'
                f'</h3><p class="note">95 % jackknife interval over the {stab.get("n_folds")} leave-one-trial-out folds '
                f'wider than {fmt(None if limit is None else 100 * limit, 0)} % of the bounds</p>'
                '<table data-kind="parameter_stability">'
                '<tr><th class="l">parameter</th><th>value</th><th>95 % jackknife</th><th>folds</th><th>bounds</th></tr>'
                f'{rows}</table>')
    cov = val.get("band_coverage")
    if cov:
        rows = "".join(f'<tr><td class="l">{esc(tr)}</td><td class="l">{esc(dof_label(dof))}</td>'
                       f'<td>{fmt(100 * c, 1)} %</td></tr>' for tr, dofs in cov.items() for dof, c in dofs.items())
        out += ('<h3>bootstrap band coverage on held-out frames</h3><table><tr><th class="l">trial</th>'
                f'<th class="l">DOF</th><th>recorded moment inside the band</th></tr>{rows}</table>')
    pcov = val.get("prediction_band_coverage")
    if pcov:
        rows = "".join(f'<tr><td class="l">{esc(tr)}</td><td class="l">{esc(dof_label(dof))}</td>'
                       f'<td>{fmt(100 * c, 1)} %</td></tr>' for tr, dofs in pcov.items() for dof, c in dofs.items())
        out += ('<h3>prediction band coverage on held-out frames</h3><table data-kind="prediction_band_coverage">'
                '<tr><th class="l">trial</th><th class="l">DOF</th><th>recorded moment inside the prediction band'
                f'</th></tr>{rows}</table>')
    return out


def decomposition_section(dec, run=None) -> tuple[str, str, str]:
    """The decomposition section (raster, rates, SIL, MUAP, CST against the model force): ``(id, title, html)``."""
    inner = f'<p class="note">from <code>{esc(dec["path"])}</code></p>'
    for gname, g in dec["grids"].items():
        nu = int(g["sil"].size) if "sil" in g else 0
        inner += f"<h3>grid {esc(gname)} ({esc(g['muscle'])}): {nu} motor units, {g['n_samples'] / g['fs']:.1f} s at {g['fs']:g} Hz</h3>"
        if nu == 0:
            continue
        # discharge samples count from the recording's first sample: times are recording times
        inner += figure(F.to_data_uri(F.discharge_raster(g)), f"decomposition-raster-{gname}",
                        "discharge raster and instantaneous discharge rates")
        inner += '<div class="pair">' + figure(F.to_data_uri(F.sil_histogram(g["sil"])), f"decomposition-sil-{gname}",
                                               "silhouette (SIL) of the units")
        if g.get("muap_templates") is not None and len(g["muap_templates"]):
            best = int(np.nanargmax(g["sil"]))
            inner += figure(F.to_data_uri(F.muap_grid(g["muap_templates"], g.get("grid_layout"), g.get("channels_used"), best)),
                            f"decomposition-muap-{gname}", f"MUAP template of unit {best} (highest SIL) on the grid")
        inner += "</div>"
        if run is not None:
            fs = g["fs"]
            tt = (np.arange(g["n_samples"]) + g["start_sample"]) / fs
            cst = np.zeros(g["n_samples"])
            idx = g["discharge_sample"] - g["start_sample"]
            np.add.at(cst, idx[(idx >= 0) & (idx < cst.size)], 1.0)
            k = max(1, int(0.2 * fs))
            cst = np.convolve(cst, np.hanning(k) / np.hanning(k).sum(), mode="same")
            for tname, tr in run.trials.items():
                j = _driven_mtu(g["muscle"], tt, cst, tr)
                if j is not None and "force" in tr:
                    inner += figure(F.to_data_uri(F.cst_vs_force(tt, cst, tr["time"], tr["force"][:, j], tr["mtus"][j])),
                                    f"decomposition-cst-force-{gname}-{tname}",
                                    f"cumulative spike train (200 ms Hann smoothing) vs the force of {tr['mtus'][j]}, trial {tname}")
        flags = _unit_flags(g, nu)
        rows = "".join(f"<tr><td>{u}</td><td>{fmt(float(g['sil'][u]))}</td><td>{fmt(float(g['pnr'][u]), 1)}</td>"
                       f"<td>{fmt(float(g['mean_rate_hz'][u]), 1)}</td><td>{int(g['n_discharges'][u])}</td>"
                       f'<td class="l">{esc(flags[u].replace(";", ", "))}</td></tr>'
                       for u in range(nu)) if all(k in g for k in ("pnr", "mean_rate_hz", "n_discharges")) else ""
        if rows:
            inner += ("<table><tr><th>unit</th><th>SIL</th><th>PNR (dB)</th><th>mean rate (Hz)</th><th>discharges</th>"
                      '<th class="l" title="criteria in docs/analyze.md, from the decomposition\'s own rate and CoV '
                      f'(intervals &lt; 0.5 s)">flags</th></tr>{rows}</table>')
    return ("decomposition", "motor-unit decomposition", inner)


def _unit_flags(g, nu) -> list[str]:
    """Implausible-unit flags of ``nmsctl analyze units`` from what decomposition.h5 holds."""
    from nmsctl.analysis.units import unit_flags

    values = {"n_discharges": g["n_discharges"]} if "n_discharges" in g else {}
    if "cov_isi" in g:  # a fraction, over the intervals < 0.5 s (the steady firing without a plateau)
        values["cov_isi_steady_pct"] = 100.0 * np.asarray(g["cov_isi"], dtype=np.float64)
    if "mean_rate_hz" in g:
        values["rate_steady_hz"] = g["mean_rate_hz"]
    return unit_flags(values) if values else [""] * nu


def _driven_mtu(muscle, t_cst, cst, trial):
    """The MTU this grid's CST drives: same name, else the MTU whose excitation follows the CST
    best (Pearson r > 0.8 over the trial), else None.
    """
    if muscle in trial["mtus"]:
        return trial["mtus"].index(muscle)
    exc = trial.get("excitation")
    if exc is None:
        return None
    c = np.interp(trial["time"], t_cst, cst)
    if np.std(c) == 0:
        return None
    r = [np.corrcoef(c, exc[:, j])[0, 1] if np.std(exc[:, j]) > 0 else -1.0 for j in range(exc.shape[1])]
    j = int(np.nanargmax(r))
    return j if r[j] > 0.8 else None


def run_page(run, *, events=None, window_s=6.0, calibration=None, decomposition=None, progress=None) -> str:
    """The self-contained HTML page of one run (its trials, and a calibration and decomposition when given)."""
    secs = []
    for tname, trial in run.trials.items():
        if progress:
            progress(f"{run.name}/{tname}")
        ev = events.get(tname) if isinstance(events, dict) else events
        secs += trial_sections(run, tname, trial, events=ev, window_s=window_s)
    if calibration is not None:
        secs.append(calibration_section(calibration))
    if decomposition is not None:
        secs.append(decomposition_section(decomposition, run))
    prov = run.provenance
    secs.append(("provenance", "provenance", provenance_table(prov)))
    sub = (f"{len(run.trials)} trial(s); results {run.path}; setup {prov.get('setup', '?')}; "
           f"tendon {run.metrics.get('tendon', '?')}, activation {run.metrics.get('activation', '?')}")
    return page(f"nmsctl report: {run.name}", sub, secs)


def cohort_page(runs, rows, stats, links, calibration_rows=None) -> str:
    """The cohort page: R² of every run, mean ± sd per DOF, cycle-mean moments, calibrations."""
    dofs = list(dict.fromkeys(r["dof"] for r in rows))
    tr = []
    for r in rows:
        key = f"{r['run']}/{r['trial']}/{r['dof']}"
        link = links.get(r["run"])
        name = f'<a href="{esc(link)}">{esc(r["run"])}</a>' if link else esc(r["run"])
        tr.append(f'<tr><td class="l">{name}</td><td class="l">{esc(r["trial"])}</td><td class="l">{esc(r["dof"])}</td>'
                  + num_cell(r["r2"], f"{key}/r2") + num_cell(r["rmse_nm"], f"{key}/rmse", 2)
                  + num_cell(r["nrmse"], f"{key}/nrmse") + num_cell(r["pearson_r"], f"{key}/pearson_r")
                  + num_cell(r["n_frames"], f"{key}/n_frames", 0) + "</tr>")
    table = ('<table class="metrics"><tr><th class="l">run</th><th class="l">trial</th><th class="l">DOF</th><th>R²</th>'
             f'<th>RMSE (N·m)</th><th>NRMSE</th><th>Pearson r</th><th>frames</th></tr>{"".join(tr)}</table>')
    st = "".join(f'<tr><td class="l">{esc(dof_label(s["dof"]))}</td><td>{s["n"]}</td>'
                 + "".join(f"<td>{fmt(s[k + '_mean'], 3)} ± {fmt(s[k + '_sd'], 3)}</td>" for k in ("r2", "rmse_nm", "nrmse", "pearson_r"))
                 + "</tr>" for s in stats)
    stable = ('<table><tr><th class="l">DOF</th><th>n</th><th>R² mean ± sd</th><th>RMSE (N·m)</th><th>NRMSE</th>'
              f'<th>Pearson r</th></tr>{st}</table>')
    inner = stable + figure(F.to_data_uri(F.cohort_r2(rows, dofs)), "cohort-r2", "R² per DOF: every run and trial (blue), mean ± sd (red)")
    per_run = []
    pct = np.linspace(0, 100, 101)
    for run in runs:
        for tname, trial in run.trials.items():
            c, _ = trial_cycles(trial, (run.events or {}).get(tname))
            if len(c) < 2:
                continue
            p = normalise_cycles(trial["time"], trial["joint_moments"], c).mean(axis=0)
            rec = trial.get("recorded_moments")
            r = normalise_cycles(trial["time"], rec, c).mean(axis=0) if rec is not None else None
            per_run.append((f"{run.name}/{tname}", {d: r[:, k] for k, d in enumerate(trial["dofs"])} if r is not None else None,
                            {d: p[:, k] for k, d in enumerate(trial["dofs"])}))
    if per_run:
        inner += figure(F.to_data_uri(F.cohort_cycles(pct, per_run, dofs)), "cohort-cycles", "cycle-mean moments of every run and trial")
    runs_list = "".join(f'<li><a href="{esc(links[r.name])}">{esc(r.name)}</a> — <code>{esc(str(r.path))}</code></li>' for r in runs)
    secs = [("summary", "cohort summary", inner), ("table", "every run, trial and DOF", table)]
    if calibration_rows:
        secs.append(calibrations_section(calibration_rows))
    secs.append(("runs", "runs", f"<ul>{runs_list}</ul>"))
    return page(f"nmsctl cohort report ({len(runs)} runs)", f"{len(rows)} scored DOF-trials", secs)
