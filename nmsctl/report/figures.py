"""Report figures (matplotlib, Agg), returned as inline PNG data URIs at 150 dpi.

Every function takes arrays and returns a figure; nothing here reads or writes files.
One colour per role, never a colour cycle: inverse dynamics black, model red, activation blue,
excitation grey.
"""
from __future__ import annotations

import base64
import io

import numpy as np

from nmsctl.errors import NmsctlError
from nmsctl.report.names import dof_label, sign_note

DPI = 150
C_ID, C_MODEL, C_ACT, C_EXC, C_AUX = "black", "#c0392b", "#1f5fa8", "0.55", "#2e8b57"


def pyplot():
    """Matplotlib's pyplot with the non-interactive Agg backend (an error with the install hint if absent)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - depends on the environment
        raise NmsctlError('nmsctl report needs matplotlib: pip install "nmsctl[plot]"') from None
    plt.rcParams.update({"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8,
                         "xtick.labelsize": 8, "ytick.labelsize": 8, "svg.hashsalt": "nmsctl",
                         "axes.spines.top": False, "axes.spines.right": False})
    return plt


def to_data_uri(fig) -> str:
    """PNG of ``fig`` at :data:`DPI` as a ``data:`` URI; the figure is closed.

    The PNG is reduced to a 128-colour palette (Pillow, which matplotlib requires): line plots
    lose nothing visible and the pages get about 3 times smaller.
    """
    plt = pyplot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    data = buf.getvalue()
    try:
        from PIL import Image

        im = Image.open(io.BytesIO(data)).convert("RGB")
        out = io.BytesIO()
        im.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(out, format="PNG", optimize=True, dpi=(DPI, DPI))
        data = out.getvalue()
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        pass
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _band(ax, x, stack, color, label=None, lw=1.4):
    m, s = np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)
    ax.fill_between(x, m - s, m + s, color=color, alpha=0.22, lw=0)
    ax.plot(x, m, color=color, lw=lw, label=label)


def moments_time(time, pred, rec, dofs, metrics, window, band=None, prediction_band=None):
    """Predicted vs inverse-dynamics moments over ``window`` (t0, t1), one row per DOF.

    ``band`` = (lower, upper), arrays shaped like ``pred``: the calibration bootstrap band,
    shaded around the prediction; ``prediction_band`` likewise, drawn as dashed edges.
    """
    plt = pyplot()
    n = len(dofs)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.3 * n + 0.4), squeeze=False, sharex=True)
    sel = (time >= window[0]) & (time <= window[1])
    for k, dof in enumerate(dofs):
        ax = axes[k, 0]
        if band is not None:
            ax.fill_between(time[sel], band[0][sel, k], band[1][sel, k], color=C_MODEL, alpha=0.2, lw=0,
                            label="bootstrap band")
        if prediction_band is not None and np.isfinite(prediction_band[0][sel, k]).any():
            for j, edge in enumerate(prediction_band):
                ax.plot(time[sel], edge[sel, k], color=C_MODEL, lw=0.8, ls="--",
                        label="prediction band" if j == 0 else None)
        if rec is not None:
            ax.plot(time[sel], rec[sel, k], color=C_ID, lw=1.5, label="inverse dynamics")
        ax.plot(time[sel], pred[sel, k], color=C_MODEL, lw=1.2, label="nmsctl")
        ax.set_title(f"{dof_label(dof)}{_metric_text(metrics.get(dof))}", loc="left")
        ax.set_ylabel(f"moment (N·m)\n{sign_note(dof)}")
        ax.axhline(0, color="0.85", lw=0.8, zorder=0)
    axes[0, 0].legend(loc="upper right", frameon=False, ncol=2)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def _metric_text(m):
    if not m:
        return ""
    text = f" — R² {m['r2']:.2f}, RMSE {m['rmse']:.1f} N·m, NRMSE {m['nrmse']:.3f}, r {m['pearson_r']:.2f}"
    if m.get("band_coverage") is not None:
        text += f", {100 * m['band_coverage']:.0f} % of frames in the band"
    if m.get("prediction_band_coverage") is not None:
        text += f", {100 * m['prediction_band_coverage']:.0f} % in the prediction band"
    return text


def moments_cycles(pct, pred_c, rec_c, dofs, n_cycles, source, band_c=None):
    """Mean ± sd over gait cycles of predicted and inverse-dynamics moments.

    ``band_c`` = (lower, upper) cycle stacks of the bootstrap band: their cycle means are drawn as
    dashed lines.
    """
    plt = pyplot()
    n = len(dofs)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.2), squeeze=False)
    for k, dof in enumerate(dofs):
        ax = axes[0, k]
        if band_c is not None:
            for j, edge in enumerate(band_c):
                ax.plot(pct, np.nanmean(edge[:, :, k], axis=0), color=C_MODEL, lw=0.9, ls="--",
                        label="bootstrap band (cycle mean)" if j == 0 else None)
        if rec_c is not None:
            _band(ax, pct, rec_c[:, :, k], C_ID, "inverse dynamics")
        _band(ax, pct, pred_c[:, :, k], C_MODEL, "nmsctl")
        ax.set_title(dof_label(dof), loc="left")
        ax.set_xlabel("gait cycle (%)")
        ax.set_ylabel(f"moment (N·m)\n{sign_note(dof)}")
        ax.axhline(0, color="0.85", lw=0.8, zorder=0)
    axes[0, 0].legend(loc="best", frameon=False)
    fig.suptitle(f"mean ± sd over {n_cycles} cycles", x=0.01, ha="left", fontsize=9)
    fig.tight_layout()
    return fig


def small_multiples(x, series, names, *, xlabel, ylabel, title, overlay=None, band=None, ylim=None,
                    ncols=4, overlay_label=None, series_label=None, cycles=True):
    """One small panel per MTU, the same colours in every panel.

    ``series`` (and ``overlay``) are (n_cycles, n_points, n_mtus) when ``cycles`` else (n, n_mtus).
    ``band`` = (lo, hi) shades a horizontal domain in every panel.
    """
    plt = pyplot()
    m = len(names)
    ncols = min(ncols, m)
    nrows = int(np.ceil(m / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.5 * ncols, 1.75 * nrows + 0.9), squeeze=False,
                             sharex=True, sharey=ylim is not None)
    for j, name in enumerate(names):
        ax = axes[j // ncols, j % ncols]
        if band is not None:
            ax.axhspan(band[0], band[1], color="#f3e3b5", lw=0, zorder=0)
        if overlay is not None:
            if cycles:
                _band(ax, x, overlay[:, :, j], C_EXC, overlay_label, lw=1.0)
            else:
                ax.plot(x, overlay[:, j], color=C_EXC, lw=0.9, label=overlay_label)
        if cycles:
            _band(ax, x, series[:, :, j], C_ACT, series_label)
        else:
            ax.plot(x, series[:, j], color=C_ACT, lw=1.1, label=series_label)
        ax.set_title(name, loc="left")
        if ylim is not None:
            ax.set_ylim(*ylim)
    for j in range(m, nrows * ncols):
        axes[j // ncols, j % ncols].set_visible(False)
    for q in range(ncols):  # x labels on the lowest panel of each column
        r = (m - 1 - q) // ncols
        axes[r, q].xaxis.set_tick_params(labelbottom=True)
        axes[r, q].set_xlabel(xlabel)
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    for ax in axes.ravel():
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        ax.locator_params(axis="y", nbins=4)
        ax.locator_params(axis="x", nbins=5)
    if overlay_label or series_label:
        axes[0, 0].legend(loc="upper right", frameon=False, fontsize=8)
    fig.suptitle(title, x=0.01, ha="left", fontsize=9)
    # fixed margins in inches: tight_layout costs more than drawing with dozens of panels
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=0.8 / w, right=1 - 0.1 / w, bottom=0.5 / h, top=1 - 0.62 / h,
                        wspace=0.38 if ylim is None else 0.18, hspace=0.45)
    return fig


def stiffness_coactivation(x, stiff, coact, dofs, *, cycles, xlabel):
    """Joint stiffness (top) and co-activation index (bottom) per DOF."""
    plt = pyplot()
    n = len(dofs)
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n, 4.6), squeeze=False, sharex=True)
    for k, dof in enumerate(dofs):
        for row, (arr, color, ylabel) in enumerate([
                (stiff, C_MODEL, "joint stiffness (N·m/rad)"),
                (coact, C_AUX, "co-activation index\n+1 = only + moment MTUs")]):
            ax = axes[row, k]
            if arr is None:
                ax.set_visible(False)
                continue
            if cycles:
                _band(ax, x, arr[:, :, k], color)
            else:
                ax.plot(x, arr[:, k], color=color, lw=1.1)
            ax.set_ylabel(ylabel)
            ax.axhline(0, color="0.85", lw=0.8, zorder=0)
        axes[0, k].set_title(dof_label(dof), loc="left")
        axes[1, k].set_xlabel(xlabel)
        axes[1, k].set_ylim(-1.05, 1.05)
    fig.tight_layout()
    return fig


def objective_history(history):
    """Objective against evaluations, one line per start/stage, log scale."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3))
    groups = {}
    for h in history:
        key = f"{h.get('stage', 'fit')} {h.get('start', '')}".strip()
        groups.setdefault(key, []).append((h.get("evaluations", np.nan), h.get("objective", np.nan)))
    shades = np.linspace(0.15, 0.65, max(1, len(groups)))
    n_left_out = 0
    for (key, pts), g in zip(groups.items(), shades):
        pts = np.array(pts, float)
        # a log axis takes positive finite values only, and matplotlib's tick arithmetic overflows
        # (its log tick locator above about 1e200 when the values span many decades, the linear
        # one near the largest double): such points are left out and counted on the figure
        drawable = (np.isfinite(pts).all(axis=1) & (pts[:, 1] > 0) & (pts[:, 1] < 1e200)
                    & (np.abs(pts[:, 0]) < 1e200))
        n_left_out += int(np.count_nonzero(~drawable))
        ax.plot(pts[drawable, 0], pts[drawable, 1], color=str(g), lw=1.2, marker=".", label=key)
    ax.set_yscale("log")
    if n_left_out:
        ax.text(0.99, 0.97, f"{n_left_out} value(s) not drawn (not finite, <= 0 or >= 1e200)",
                transform=ax.transAxes, ha="right", va="top", fontsize=7, color="0.4")
    ax.set_xlabel("evaluations (within each start)")
    ax.set_ylabel("objective")
    if len(groups) > 1:
        ax.legend(frameon=False, fontsize=7)
    fig.tight_layout()
    return fig


def cohort_r2(rows, dofs):
    """R² of every run/trial per DOF (dots) with the mean ± sd (bar)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(dofs) + 1.5), 3.2))
    for k, dof in enumerate(dofs):
        v = np.array([r["r2"] for r in rows if r["dof"] == dof and np.isfinite(r["r2"])])
        if v.size == 0:
            continue
        jitter = np.linspace(-0.15, 0.15, v.size) if v.size > 1 else np.zeros(1)
        ax.plot(k + jitter, v, "o", color=C_ACT, ms=4)
        ax.errorbar(k + 0.3, v.mean(), yerr=v.std(ddof=1) if v.size > 1 else 0, fmt="s", color=C_MODEL, capsize=3)
    ax.set_xticks(range(len(dofs)))
    ax.set_xticklabels([dof_label(d).replace(" (", "\n(") for d in dofs], fontsize=7)
    ax.set_ylabel("R² (moments vs inverse dynamics)")
    ax.axhline(0, color="0.85", lw=0.8, zorder=0)
    fig.tight_layout()
    return fig


def cohort_cycles(pct, per_run, dofs):
    """Cycle-mean inverse-dynamics (black) and model (red) moments, one thin line per run.

    Only DOFs with cycles in at least one run are drawn, three panels per row.
    """
    plt = pyplot()
    dofs = [d for d in dofs if any(d in pred_m for _, _, pred_m in per_run)]
    n = len(dofs)
    ncols = min(3, n)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.0 * nrows + 0.4), squeeze=False)
    for j in range(n, nrows * ncols):
        axes[j // ncols, j % ncols].set_visible(False)
    for k, dof in enumerate(dofs):
        ax = axes[k // ncols, k % ncols]
        for _label, rec_m, pred_m in per_run:
            if rec_m is not None and dof in rec_m:
                ax.plot(pct, rec_m[dof], color=C_ID, lw=0.9, alpha=0.7)
            if dof in pred_m:
                ax.plot(pct, pred_m[dof], color=C_MODEL, lw=0.9, alpha=0.7)
        ax.set_title(dof_label(dof), loc="left")
        ax.set_xlabel("gait cycle (%)")
        ax.set_ylabel(f"moment (N·m)\n{sign_note(dof)}")
    axes[0, 0].plot([], [], color=C_ID, label="inverse dynamics")
    axes[0, 0].plot([], [], color=C_MODEL, label="nmsctl")
    axes[0, 0].legend(frameon=False)
    fig.suptitle("cycle means, one line per run and trial", x=0.01, ha="left", fontsize=9)
    fig.tight_layout()
    return fig


def discharge_raster(grid, time_offset=0.0):
    """Discharge times per motor unit and their instantaneous rates."""
    plt = pyplot()
    unit, sample, fs = grid["discharge_unit"], grid["discharge_sample"], grid["fs"]
    nu = int(unit.max()) + 1 if unit.size else 0
    fig, axes = plt.subplots(2, 1, figsize=(9, 1.2 + 0.25 * max(nu, 4) + 2.2), sharex=True,
                             gridspec_kw={"height_ratios": [max(nu, 4) * 0.25 + 0.5, 2.0]})
    for u in range(nu):
        t = sample[unit == u] / fs + time_offset
        axes[0].vlines(t, u + 0.6, u + 1.4, color=C_ID, lw=0.6)
        if t.size > 1:
            axes[1].plot(t[1:], 1.0 / np.diff(t), ".", ms=1.5, color=C_ACT)
    axes[0].set_ylabel("motor unit")
    axes[0].set_ylim(0.4, nu + 0.6)
    axes[1].set_ylabel("discharge rate (Hz)")
    axes[1].set_ylim(0, 60)
    axes[1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def sil_histogram(sil):
    """Histogram of the units' SIL, with the acceptance threshold."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4, 2.6))
    ax.hist(sil, bins=np.linspace(0.5, 1.0, 26), color=C_ACT)
    ax.axvline(0.9, color=C_MODEL, lw=1, ls="--", label="0.9")
    ax.set_xlabel("silhouette (SIL)")
    ax.set_ylabel("motor units")
    ax.legend(frameon=False)
    fig.tight_layout()
    return fig


def cst_vs_force(t_cst, cst, t_force, force, muscle):
    """A muscle's cumulative spike train against the model's force of that muscle."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 2.6))
    ax.plot(t_cst, cst / (np.nanmax(cst) or 1.0), color=C_ACT, lw=1.0, label="CST (normalised)")
    ax.plot(t_force, force / (np.nanmax(force) or 1.0), color=C_MODEL, lw=1.2, label=f"force of {muscle} (normalised)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("normalised (1 = max)")
    ax.legend(frameon=False)
    fig.tight_layout()
    return fig


def muap_grid(templates, layout, channels_used, unit):
    """One unit's MUAP template drawn at each electrode's place on the grid.

    ``layout`` is the grid as a 2-D array of channel indices (-1: no electrode), as in
    decomposition.h5; without it the channels are drawn in one row.
    """
    plt = pyplot()
    tpl = np.asarray(templates[unit], float)  # channels x samples
    grid = np.asarray(layout) if layout is not None and np.ndim(layout) == 2 else np.arange(tpl.shape[0])[None, :]
    rows, cols = grid.shape
    fig, ax = plt.subplots(figsize=(min(9.0, 0.55 * cols + 1.5), min(9.0, 0.45 * rows + 1.0)))
    scale = np.nanmax(np.abs(tpl)) or 1.0
    w = tpl.shape[1]
    x = np.arange(w) / w
    for r in range(rows):
        for q in range(cols):
            c = int(grid[r, q])
            if 0 <= c < tpl.shape[0] and np.all(np.isfinite(tpl[c])):
                ax.plot(q + 0.05 + 0.9 * x, -r + 0.45 * tpl[c] / scale, color=C_ID, lw=0.6)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"unit {unit}: MUAP template on the grid ({rows} × {cols}), same scale everywhere", loc="left")
    for sp in ax.spines.values():
        sp.set_visible(False)
    fig.tight_layout()
    return fig
