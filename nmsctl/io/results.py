"""Write run results: per-quantity .sto files, ``results.h5`` and ``metrics.json``.

The writers fill a folder that the caller gives; the command wraps them in
:func:`nmsctl.io.commit.results_transaction`, so the folder is a staging directory that replaces
the results directory as a whole only when every file is complete.
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from nmsctl.check import check_name
from nmsctl.errors import InputError
from nmsctl.io.atomic import h5_file
from nmsctl.io.sto import write_sto

#: quantity -> (file stem, unit, description). Order is the order of writing.
MTU_OUTPUTS = {
    "excitation": ("excitations", "1", "MTU excitations (mapped, clipped to [0, 1])"),
    "neural_activation": ("neural_activations", "1", "twitch response u(t) of Eq. 1"),
    "activation": ("activations", "1", "muscle activation a(t) of Eq. 2"),
    "mtu_length": ("mtu_lengths", "m", "muscle-tendon unit lengths"),
    "fibre_length": ("fibre_lengths", "m", "fibre lengths"),
    "norm_fibre_length": ("norm_fibre_lengths", "1", "fibre length / optimal fibre length"),
    "fibre_velocity": ("fibre_velocities", "m/s", "fibre velocity (positive lengthening)"),
    "norm_fibre_velocity": ("norm_fibre_velocities", "1", "fibre velocity / (optimal length x max contraction velocity)"),
    "pennation": ("pennation_angles", "rad", "pennation angles"),
    "tendon_strain": ("tendon_strains", "1", "tendon strain (l_t - l_ts) / l_ts"),
    "force": ("muscle_forces", "N", "MTU (tendon) forces"),
    "active_force": ("active_fibre_forces", "N", "active fibre force"),
    "passive_force": ("passive_fibre_forces", "N", "passive fibre force"),
    "muscle_stiffness": ("muscle_stiffness", "N/m", "fibre stiffness dF_m/dl_m (Eq. 5)"),
    "tendon_stiffness": ("tendon_stiffness", "N/m", "tendon stiffness (inf for a stiff tendon)"),
    "mtu_stiffness": ("mtu_stiffness", "N/m", "MTU stiffness, fibre and tendon in series (Eq. 4)"),
    # bootstrap bands of a calibrated model (nmsctl.calibration.uncertainty), when it has them
    "force_lower": ("muscle_forces_lower", "N", "MTU forces, lower end of the calibration bootstrap band"),
    "force_upper": ("muscle_forces_upper", "N", "MTU forces, upper end of the calibration bootstrap band"),
    # closed-loop modes (nmsctl.closedloop); present only when <mode> is not openLoop
    "closed_loop_excitation": ("closed_loop_excitations", "1", "excitations after closed-loop adjustment (tracked) "
                               "or synthesis (predicted); recorded for the other MTUs"),
    "excitation_adjustment": ("excitation_adjustments", "1", "closed-loop minus recorded excitation"),
    "open_loop_activation": ("open_loop_activations", "1", "activations of the open-loop model (recorded excitations)"),
    "objective_excitation_terms": ("objective_excitation_terms", "1", "per-frame objective: excitation weight x e^2"),
    "objective_tracking_terms": ("objective_tracking_terms", "1",
                                 "per-frame objective: tracking weight x (e - e_recorded)^2 (tracked MTUs)"),
}
DOF_OUTPUTS = {
    "joint_moments": ("joint_moments", "N*m", "joint moments sum(F r) (Eq. 3 x moment arms)"),
    "recorded_moments": ("recorded_moments", "N*m", "inverse-dynamics moments (input)"),
    "joint_stiffness": ("joint_stiffness", "N*m/rad", "joint stiffness (Eq. 6)"),
    "coactivation_index": ("coactivation_index", "1", "signed agonist-antagonist dominance, +1 positive-moment muscles"),
    "joint_angles": ("joint_angles", "rad", "joint angles (input)"),
    # bootstrap bands of a calibrated model (nmsctl.calibration.uncertainty), when it has them
    "joint_moments_lower": ("joint_moments_lower", "N*m", "joint moments, lower end of the calibration bootstrap band"),
    "joint_moments_upper": ("joint_moments_upper", "N*m", "joint moments, upper end of the calibration bootstrap band"),
    "joint_moments_prediction_lower": ("joint_moments_prediction_lower", "N*m", "joint moments, lower end of the "
                                       "prediction band (bootstrap predictions + pooled out-of-bag and in-sample residuals)"),
    "joint_moments_prediction_upper": ("joint_moments_prediction_upper", "N*m", "joint moments, upper end of the "
                                       "prediction band (bootstrap predictions + pooled out-of-bag and in-sample residuals)"),
    "joint_stiffness_lower": ("joint_stiffness_lower", "N*m/rad", "joint stiffness, lower end of the bootstrap band"),
    "joint_stiffness_upper": ("joint_stiffness_upper", "N*m/rad", "joint stiffness, upper end of the bootstrap band"),
    # closed-loop modes (nmsctl.closedloop)
    "open_loop_moments": ("open_loop_moments", "N*m", "joint moments of the open-loop model (recorded excitations)"),
    "tracking_error": ("tracking_errors", "N*m", "closed-loop joint moment minus inverse dynamics"),
    "objective_moment_terms": ("objective_moment_terms", "N^2*m^2",
                               "per-frame objective: moment weight x (moment - inverse dynamics)^2"),
    "table_error": ("closed_loop_table_errors", "N*m", "moments of the solver's force tables minus the full model's"),
}


def check_output_names(results) -> None:
    """Every trial and DOF name that becomes a folder, file or HDF5 group name must be safe.

    Raises
    ------
    InputError
        Listing every unsafe name (the setup readers normally catch them first, with file:line).
    """
    issues = []
    for res in results:
        check_name(res.name, "trial name", element="trial", issues=issues)
        for dof in res.dof_names:
            check_name(dof, f"DOF name (trial '{res.name}')", element="dof", issues=issues)
    if issues:
        raise InputError(issues)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def write_run_results(results, out_dir, provenance: dict, *, tendon: str, activation: str,
                      write_sto_files: bool = True) -> list[Path]:
    """Write all outputs of a run into ``out_dir`` (an existing, empty staging folder); return the paths.

    Layout::

        results_dir/results.h5               every array, units, names, provenance
        results_dir/metrics.json             per trial and DOF: R2, RMSE, NRMSE vs inverse dynamics
        results_dir/<trial>/<quantity>.sto   one OpenSim storage file per quantity
        results_dir/<trial>/moment_arms_<dof>.sto
    """
    check_output_names(results)
    stage = Path(out_dir)
    written = [stage / "results.h5", stage / "metrics.json"]
    summary = {"provenance": provenance, "tendon": tendon, "activation": activation, "trials": {}}
    with h5_file(stage / "results.h5", atomic=False) as h5:
        for k, v in provenance.items():
            h5.attrs[k] = v
        h5.attrs["tendon"] = tendon
        h5.attrs["activation"] = activation
        for res in results:
            g = h5.create_group(res.name)
            g.create_dataset("time", data=res.time).attrs["unit"] = "s"
            g.attrs["mtu_names"] = np.array(res.mtu_names, dtype=h5py.string_dtype())
            g.attrs["dof_names"] = np.array(res.dof_names, dtype=h5py.string_dtype())
            g.attrs["n_failed_equilibria"] = res.n_failed_equilibria
            g.attrs["warnings"] = np.array(res.warnings, dtype=h5py.string_dtype())
            for key, arr in res.arrays.items():
                ds = g.create_dataset(key, data=np.asarray(arr), compression="gzip", compression_opts=4, shuffle=True)
                meta = MTU_OUTPUTS.get(key) or DOF_OUTPUTS.get(key)
                if key in ("moment_arms", "dmoment_arms"):
                    meta = (key, "m" if key == "moment_arms" else "m/rad",
                            "moment arms -dL/dtheta (frames x MTUs x DOFs)" if key == "moment_arms"
                            else "d(moment arm)/dtheta (frames x MTUs x DOFs)")
                if meta:
                    ds.attrs["unit"], ds.attrs["description"] = meta[1], meta[2]
            summary["trials"][res.name] = {
                "n_frames": int(res.time.size), "time_range_s": [float(res.time[0]), float(res.time[-1])],
                "dofs": res.metrics, "n_failed_equilibria": res.n_failed_equilibria,
                "nonphysical": getattr(res, "nonphysical", {}), "warnings": res.warnings,
            }
            if getattr(res, "emg", None):  # file, envelope pipeline, normalisation divisors, unmapped MTUs
                summary["trials"][res.name]["excitations"] = res.emg
    with open(stage / "metrics.json", "w") as fh:
        json.dump(summary, fh, indent=2, default=_json_default, allow_nan=True)
        fh.write("\n")
    if write_sto_files:
        prov_lines = {k: v for k, v in provenance.items() if not k.startswith("input:")}
        for res in results:
            tdir = stage / res.name
            tdir.mkdir()
            for key, (stem, unit, desc) in {**MTU_OUTPUTS, **DOF_OUTPUTS}.items():
                if key not in res.arrays:
                    continue
                labels = res.mtu_names if key in MTU_OUTPUTS else res.dof_names
                written.append(tdir / f"{stem}.sto")
                write_sto(tdir / f"{stem}.sto", res.time, np.asarray(res.arrays[key], dtype=float), labels,
                          name=stem, in_degrees=False, provenance={**prov_lines, "unit": unit, "quantity": desc},
                          # inf where the stiff fallback was used; NaN for a DOF without a prediction band
                          allow_nonfinite=key in ("tendon_stiffness", "joint_moments_prediction_lower",
                                                  "joint_moments_prediction_upper"))
            for k, dof in enumerate(res.dof_names):
                written.append(tdir / f"moment_arms_{dof}.sto")
                write_sto(tdir / f"moment_arms_{dof}.sto", res.time, res.arrays["moment_arms"][:, :, k],
                          res.mtu_names, name=f"moment_arms_{dof}", in_degrees=False,
                          provenance={**prov_lines, "unit": "m", "quantity": f"moment arms about {dof}"})
    return written
