"""The lab example of docs/lab-data.md end to end, and its figures.

    python tools/lab_example.py [--figure docs/lab-data-example.png]   # about 1 min on 2 cores

In a temporary folder, exactly the walkthrough's four commands on the shipped files
(example_data/lab_c3d: C3D trials of raw EMG, an MVC series, a trimmed gait2392 .osim; walk36's
IK and ID):

1. ``nmsctl import-osim example_data/lab_c3d/gait2392_right_leg.osim ...`` (needs OpenSim; without
   it the shipped ``models/gait2392_knee_ankle_r.xml``, the same import of the full model, is used
   and the output says so);
2. ``nmsctl calibrate setups/calibrate_lab_c3d.xml`` (trial walk_a, held-out walk_b);
3. ``nmsctl run setups/lab_c3d.xml --model <calibrated model>`` (and once uncalibrated);
4. ``nmsctl report setups/lab_c3d.xml --calibration <calibration>``;

then the same model, windows and calibration on walk36's own envelopes (``example_data/walk36/
emg.sto``), the reference the synthetic raw EMG was made from, and per channel the agreement of
the excitations made from the C3D files with those envelopes on walk_b (Pearson r, and the
least-squares gain of ours onto theirs). Prints the Markdown table of docs/lab-data.md, then one
JSON line; ``--figure`` also draws the excitations and moments of walk_b.
``tests/run/test_lab_example.py`` runs :func:`run_example` and checks the docs' figures.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

IMPORT = ["import-osim", "example_data/lab_c3d/gait2392_right_leg.osim", "--dofs", "knee_angle_r,ankle_angle_r",
          "--extra-coordinates", "hip_flexion_r", "--muscles",
          "tib_ant_r,soleus_r,med_gas_r,lat_gas_r,rect_fem_r,vas_med_r,vas_int_r,vas_lat_r,bifemlh_r,semimem_r,bifemsh_r",
          "--range", "ankle_angle_r=-45:45", "--range", "hip_flexion_r=-45:90", "--name", "gait2392_knee_ankle_r",
          "-o", "results/lab_c3d_model/gait2392_knee_ankle_r.xml"]
CHANNEL_OF = {"soleus_r": "R_Soleus.EMG1", "med_gas_r": "R_GasMed.EMG2", "lat_gas_r": "R_GasLat.EMG3",
              "tib_ant_r": "R_TibAnt.EMG4", "semimem_r": "R_SemiMem.EMG5", "bifemlh_r": "R_BicFem.EMG6",
              "vas_lat_r": "R_VasLat.EMG7", "rect_fem_r": "R_RecFem.EMG8", "vas_med_r": "R_VasMed.EMG9"}
DOFS = ("knee_angle_r", "ankle_angle_r")


def _cli(*args):
    from click.testing import CliRunner

    from nmsctl.cli.main import cli

    r = CliRunner().invoke(cli, ["-q", *[str(a) for a in args]])
    if r.exit_code != 0:
        raise RuntimeError(f"nmsctl {' '.join(map(str, args))} failed:\n{r.output}")
    return r.output


def _copy_setup(name: str, work: Path, subs: dict) -> Path:
    """A shipped setup in ``work``, its paths absolute, results and model in ``work``."""
    text = (REPO / "setups" / name).read_text()
    for old, new in subs.items():
        assert old in text, (name, old)
        text = text.replace(old, new)
    text = text.replace('file="lab_c3d_emg_map.xml"', f'file="{REPO}/setups/lab_c3d_emg_map.xml"')
    text = text.replace('"../', f'"{REPO}/').replace(">../", f">{REPO}/")
    dst = work / name
    dst.write_text(text)
    return dst


def _metrics(results: Path) -> dict:
    trials = json.loads((results / "metrics.json").read_text())["trials"]
    return {t: {d: (m["dofs"][d]["r2"], m["dofs"][d]["rmse"]) for d in DOFS} for t, m in trials.items()}


def _agreement(results: Path) -> dict:
    """Per channel, Pearson r and gain of walk_b's excitations against walk36's envelopes."""
    import h5py

    from nmsctl.io.sto import read_table

    e = read_table(REPO / "example_data" / "walk36" / "emg.sto")
    env = {lab.strip(): e.data[:, j] for j, lab in enumerate(e.labels)}
    with h5py.File(results / "results.h5", "r") as h5:
        g = h5["walk_b"]
        t, names, x = g["time"][()], [str(n) for n in g.attrs["mtu_names"]], g["excitation"][()]
    out = {}
    for mtu, ch in CHANNEL_OF.items():
        ref = np.interp(t, e.time, env[mtu])
        ours = x[:, names.index(mtu)]
        out[ch] = {"r": float(np.corrcoef(ours, ref)[0, 1]), "gain": float(ours @ ref / (ref @ ref))}
    return out


def run_example(work: Path) -> dict:
    """Run the walkthrough in ``work`` (see the module docstring); return every figure."""
    work = Path(work)
    (work / "setups").mkdir(parents=True, exist_ok=True)
    model = work / "results" / "lab_c3d_model" / "gait2392_knee_ankle_r.xml"
    res = {}
    try:
        import opensim  # noqa: F401

        args = IMPORT[:-1] + [str(model)]
        args[1] = str(REPO / args[1])
        _cli(*args)
        res["import"] = "nmsctl import-osim (OpenSim)"
    except ImportError:
        model.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(REPO / "models" / "gait2392_knee_ankle_r.xml", model)
        res["import"] = "OpenSim not installed: models/gait2392_knee_ankle_r.xml used (the same import)"
    subs_model = {"<model>../results/lab_c3d_model/gait2392_knee_ankle_r.xml</model>": f"<model>{model}</model>"}
    cal_setup = _copy_setup("calibrate_lab_c3d.xml", work / "setups", {
        **subs_model, "<resultsDirectory>../results/calibrate_lab_c3d<": f"<resultsDirectory>{work}/results/cal<"})
    run_setup = _copy_setup("lab_c3d.xml", work / "setups", {
        **subs_model, "<resultsDirectory>../results/lab_c3d<": f"<resultsDirectory>{work}/results/run<"})
    _cli("calibrate", cal_setup)
    cal = json.loads((work / "results" / "cal" / "calibration.json").read_text())
    step = cal["steps"][0]
    res["objective"] = (step["objective_start"], step["objective"], step["n_evaluations"])
    _cli("run", run_setup, "--model", cal["calibrated_model"])
    res["calibrated"] = _metrics(work / "results" / "run")
    _cli("run", run_setup, "-o", work / "results" / "uncal")
    res["uncalibrated"] = _metrics(work / "results" / "uncal")
    _cli("report", run_setup, "--calibration", work / "results" / "cal", "-o", work / "results" / "report")
    res["report"] = str(work / "results" / "report" / "run.html")
    res["agreement"] = _agreement(work / "results" / "uncal")
    run_metrics = json.loads((work / "results" / "run" / "metrics.json").read_text())["trials"]
    res["divisors_mV"] = {ch: 1e3 * f["divisor"]
                          for ch, f in run_metrics["walk_a"]["excitations"]["normalisation"]["channels"].items()}
    res["reference"] = _reference(work, model)
    return res


def _reference(work: Path, model: Path) -> dict:
    """The same model, windows and calibration on walk36's own envelopes (emg.sto)."""
    env = ('<excitations file="../example_data/walk36/emg.sto" type="envelope">'
           '<mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel>'
           '<channel weight="0.5">vas_med_r</channel></mtu>'
           '<mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu></excitations>')
    out = {}
    for kind in ("calibrate_lab_c3d.xml", "lab_c3d.xml"):
        text = (REPO / "setups" / kind).read_text()
        for trial in ("walk_a", "walk_b"):
            a = text.index(f'<excitations file="../example_data/lab_c3d/{trial}.c3d"')
            b = text.index("</excitations>", a) + len("</excitations>")
            text = text[:a] + env + text[b:]
        a, b = text.index("<emgNormalisation"), text.index("</emgNormalisation>") + len("</emgNormalisation>")
        text = text[:a] + text[b:]
        text = text.replace("<model>../results/lab_c3d_model/gait2392_knee_ankle_r.xml</model>",
                            f"<model>{model}</model>")
        text = text.replace("<resultsDirectory>../results/calibrate_lab_c3d<",
                            f"<resultsDirectory>{work}/results/ref_cal<")
        text = text.replace("<resultsDirectory>../results/lab_c3d<", f"<resultsDirectory>{work}/results/ref_run<")
        text = text.replace('"../', f'"{REPO}/').replace(">../", f">{REPO}/")
        (work / "setups" / f"ref_{kind}").write_text(text)
    _cli("calibrate", work / "setups" / "ref_calibrate_lab_c3d.xml")
    cal = json.loads((work / "results" / "ref_cal" / "calibration.json").read_text())
    _cli("run", work / "setups" / "ref_lab_c3d.xml", "--model", cal["calibrated_model"])
    out["calibrated"] = _metrics(work / "results" / "ref_run")
    _cli("run", work / "setups" / "ref_lab_c3d.xml", "-o", work / "results" / "ref_uncal")
    out["uncalibrated"] = _metrics(work / "results" / "ref_uncal")
    return out


def markdown(res: dict) -> str:
    """The figures table of docs/lab-data.md."""
    def cell(m, trial):
        return " / ".join(f"{m[trial][d][0]:.2f}" for d in DOFS) + " (" + " / ".join(
            f"{m[trial][d][1]:.1f}" for d in DOFS) + " N·m)"

    ref = res["reference"]
    rows = ["| excitations | model | walk_a, calibration (6–10 s): R² knee / ankle (RMSE) | walk_b, held out "
            "(10–16 s): R² knee / ankle (RMSE) |", "|---|---|---|---|"]
    for label, src in (("C3D raw EMG, MVC-normalised", res), ("walk36's own envelopes (reference)", ref)):
        for kind in ("uncalibrated", "calibrated"):
            rows.append(f"| {label} | {kind} | {cell(src[kind], 'walk_a')} | {cell(src[kind], 'walk_b')} |")
    return "\n".join(rows)


def agreement_markdown(res: dict) -> str:
    rows = ["| channel | MVC divisor (mV) | r | gain |", "|---|---|---|---|"]
    for ch, a in res["agreement"].items():
        rows.append(f"| {ch} | {res['divisors_mV'][ch]:.4f} | {a['r']:.3f} | {a['gain']:.2f} |")
    return "\n".join(rows)


def figure(res: dict, work: Path, path: Path) -> None:
    """Excitations (ours vs walk36's envelopes) and moments (calibrated vs ID) of walk_b."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from nmsctl.io.sto import read_table

    e = read_table(REPO / "example_data" / "walk36" / "emg.sto")
    env = {lab.strip(): e.data[:, j] for j, lab in enumerate(e.labels)}
    with h5py.File(Path(work) / "results" / "run" / "results.h5", "r") as h5:
        g = h5["walk_b"]
        t, names = g["time"][()], [str(n) for n in g.attrs["mtu_names"]]
        x, m, rec = g["excitation"][()], g["joint_moments"][()], g["recorded_moments"][()]
        dofs = [str(d) for d in g.attrs["dof_names"]]
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.2), constrained_layout=True)
    for ax, mtu in zip(axes[0], ("soleus_r", "tib_ant_r", "vas_lat_r"), strict=True):
        ax.plot(e.time, env[mtu], color="0.6", lw=1.2, label="walk36 envelope (emg.sto)")
        ax.plot(t, x[:, names.index(mtu)], color="C0", lw=1.0, label="from the C3D (raw, MVC-normalised)")
        ax.set_xlim(t[0], t[-1])
        ax.set_title(f"{CHANNEL_OF[mtu]} → {mtu}", fontsize=9)
        ax.set_xlabel("time (s)")
    axes[0][0].set_ylabel("excitation")
    axes[0][0].legend(fontsize=7, loc="upper right")
    for k, (ax, dof) in enumerate(zip(axes[1][:len(dofs)], dofs, strict=True)):
        ax.plot(t, rec[:, k], color="0.3", lw=1.4, label="inverse dynamics")
        ax.plot(t, m[:, k], color="C3", lw=1.0, label="nmsctl, calibrated on walk_a")
        r2 = res["calibrated"]["walk_b"][dof][0]
        ax.set_title(f"{dof} moment, held out: R² {r2:.2f}", fontsize=9)
        ax.set_xlabel("time (s)")
    axes[1][0].set_ylabel("moment (N·m)")
    axes[1][0].legend(fontsize=7)
    axes[1][2].axis("off")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figure", type=Path, default=None, help="also draw walk_b's excitations and moments (PNG)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        res = run_example(Path(d))
        if args.figure:
            figure(res, Path(d), args.figure)
    print(markdown(res))
    print()
    print(agreement_markdown(res))
    print(json.dumps({"objective": res["objective"], "import": res["import"],
                      "held_out_r2": {d: res["calibrated"]["walk_b"][d][0] for d in DOFS}}))


if __name__ == "__main__":
    main()
