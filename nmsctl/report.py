"""Figures and metric tables from the results of ``nmsctl run`` (one run or a cohort).

Reads only ``results.h5`` (and nothing else), so a report can be made anywhere the results
were copied to. matplotlib is an optional dependency (``pip install "nmsctl[plot]"``).
"""
from __future__ import annotations

import csv
from pathlib import Path

import h5py
import numpy as np

from nmsctl.errors import DataFileError, NmsctlError
from nmsctl.io.atomic import atomic_path, atomic_write


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - depends on the environment
        raise NmsctlError('nmsctl report needs matplotlib: pip install "nmsctl[plot]"') from None
    return plt


def read_results(results_dir) -> dict:
    """Per trial: time, DOF/MTU names, moments (predicted, recorded), activations, stiffness."""
    path = Path(results_dir) / "results.h5"
    if not path.is_file():
        raise DataFileError.at(path, None, None, "no results.h5 here; run `nmsctl run` on the setup first")
    out = {}
    with h5py.File(path, "r") as h5:
        for name, g in h5.items():
            trial = {"time": g["time"][()], "dofs": [str(d) for d in g.attrs["dof_names"]],
                     "mtus": [str(m) for m in g.attrs["mtu_names"]]}
            for key in ("joint_moments", "recorded_moments", "activation", "joint_stiffness", "moment_arms"):
                if key in g:
                    trial[key] = g[key][()]
            for key in CLOSED_LOOP_KEYS:  # closed-loop modes: recorded vs adjusted excitations
                if key in g:
                    trial[key] = g[key][()]
            out[name] = trial
    return out


def _r2_rmse(pred, rec):
    ok = ~np.isnan(rec)
    if ok.sum() < 2:
        return np.nan, np.nan
    err = pred[ok] - rec[ok]
    sst = np.sum((rec[ok] - rec[ok].mean()) ** 2)
    return 1 - np.sum(err**2) / sst if sst > 0 else np.nan, float(np.sqrt(np.mean(err**2)))


def metric_rows(results: dict, run_name: str) -> list[dict]:
    """One row per trial and DOF: R2 and RMSE of predicted vs recorded moments."""
    rows = []
    for trial, t in results.items():
        for k, dof in enumerate(t["dofs"]):
            if "recorded_moments" not in t:
                continue
            r2, rmse = _r2_rmse(t["joint_moments"][:, k], t["recorded_moments"][:, k])
            rows.append({"run": run_name, "trial": trial, "dof": dof, "r2": r2, "rmse_nm": rmse})
    return rows


def trial_figure(trial: dict, title: str, path: Path) -> None:
    """Moments (predicted vs inverse dynamics), activations and joint stiffness of one trial."""
    plt = _pyplot()
    n_dof = len(trial["dofs"])
    fig, axes = plt.subplots(3, n_dof, figsize=(5 * n_dof, 9), squeeze=False, sharex=True)
    t = trial["time"]
    for k, dof in enumerate(trial["dofs"]):
        ax = axes[0, k]
        if "recorded_moments" in trial:
            ax.plot(t, trial["recorded_moments"][:, k], color="k", lw=1.5, label="inverse dynamics")
        ax.plot(t, trial["joint_moments"][:, k], color="tab:red", lw=1.2, label="nmsctl")
        if "recorded_moments" in trial:
            r2, rmse = _r2_rmse(trial["joint_moments"][:, k], trial["recorded_moments"][:, k])
            ax.set_title(f"{dof}: R² {r2:.2f}, RMSE {rmse:.1f} N·m")
        else:
            ax.set_title(dof)
        ax.set_ylabel("moment (N·m)")
        ax.legend(loc="best", fontsize=8)
        ax = axes[1, k]
        if "activation" in trial:
            arms = trial.get("moment_arms")
            spanning = (np.flatnonzero(np.any(arms[:, :, k] != 0, axis=0)) if arms is not None
                        else range(len(trial["mtus"])))
            for j in spanning:  # the MTUs spanning this DOF
                ax.plot(t, trial["activation"][:, j], lw=0.8, label=trial["mtus"][j])
            ax.set_ylabel("activation")
            ax.legend(loc="upper right", fontsize=6, ncol=2)
        ax = axes[2, k]
        if "joint_stiffness" in trial:
            ax.plot(t, trial["joint_stiffness"][:, k], color="tab:blue")
        ax.set_ylabel("joint stiffness (N·m/rad)")
        ax.set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


CLOSED_LOOP_KEYS = ("excitation", "closed_loop_excitation", "closed_loop_role")


def excitation_figure(trial: dict, title: str, path: Path) -> None:
    """Recorded vs closed-loop excitations of the adjusted and synthesised MTUs of one trial."""
    plt = _pyplot()
    role = trial["closed_loop_role"]
    free = np.flatnonzero(role > 0)
    ncol = min(6, max(1, free.size))
    nrow = int(np.ceil(free.size / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(2.6 * ncol, 1.9 * nrow), squeeze=False, sharex=True, sharey=True)
    t = trial["time"]
    for ax, j in zip(axes.ravel(), free):
        ax.plot(t, trial["excitation"][:, j], color="k", lw=0.8, label="recorded")
        ax.plot(t, trial["closed_loop_excitation"][:, j], color="tab:red", lw=0.8,
                label="adjusted" if role[j] == 1 else "synthesised")
        ax.set_title(f"{trial['mtus'][j]} ({'adjusted' if role[j] == 1 else 'synthesised'})", fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in axes.ravel()[free.size:]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def make_report(results_dirs, out_dir) -> list[Path]:
    """Write one PNG per trial and ``metrics.csv`` (every run, trial and DOF) into ``out_dir``.

    Several results directories make a cohort report: the CSV then also holds, per DOF, the
    mean and standard deviation of R2 and RMSE over all runs and trials (``run = "cohort"``).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written, rows = [], []
    for d in results_dirs:
        d = Path(d)
        results = read_results(d)
        run_name = d.name
        rows += metric_rows(results, run_name)
        for trial, t in results.items():
            png = out_dir / f"{run_name}_{trial}.png"
            trial_figure(t, f"{run_name} / {trial}", png)
            written.append(png)
            if "closed_loop_role" in t and np.any(t["closed_loop_role"] > 0):
                png = out_dir / f"{run_name}_{trial}_excitations.png"
                excitation_figure(t, f"{run_name} / {trial}: recorded vs closed-loop excitations", png)
                written.append(png)
    if len(results_dirs) > 1:
        for dof in sorted({r["dof"] for r in rows}):
            sel = [r for r in rows if r["dof"] == dof and np.isfinite(r["r2"])]
            if sel:
                r2 = np.array([r["r2"] for r in sel])
                rmse = np.array([r["rmse_nm"] for r in sel])
                rows.append({"run": "cohort", "trial": f"mean±sd of {len(sel)}", "dof": dof,
                             "r2": f"{r2.mean():.4f}±{r2.std():.4f}", "rmse_nm": f"{rmse.mean():.3f}±{rmse.std():.3f}"})
    with atomic_write(out_dir / "metrics.csv", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["run", "trial", "dof", "r2", "rmse_nm"])
        w.writeheader()
        w.writerows(rows)
    written.append(out_dir / "metrics.csv")
    return written
