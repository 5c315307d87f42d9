"""Read the output folder of a CEINMS run (``Activations.sto``, ``MuscleForces.sto``, ...).

CEINMS writes one ``.sto`` per quantity with a ``datacolumns``/``datarows``/``endheader`` header,
time at the kinematic frames and one column per MTU (per DOF for ``Torques.sto``). These readers
put the columns in the order nmsctl uses so that results can be compared frame by frame.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from nmsctl.check import suggestion
from nmsctl.errors import DataFileError
from nmsctl.io.sto import read_table

__all__ = ["CEINMS_OUTPUTS", "read_ceinms_outputs"]

#: CEINMS output file stem → (nmsctl result name, whether the columns are MTUs (else DOFs))
CEINMS_OUTPUTS = {
    "Activations": ("activation", True),
    "MuscleForces": ("force", True),
    "NormFiberLengths": ("norm_fibre_length", True),
    "Torques": ("joint_moments", False),
}


def read_ceinms_outputs(folder, mtu_names, dof_names) -> dict[str, np.ndarray]:
    """The CEINMS outputs of one trial as arrays in nmsctl's column order.

    Parameters
    ----------
    folder : str or Path
        A CEINMS output folder of one trial.
    mtu_names, dof_names : sequence of str
        Column order wanted.

    Returns
    -------
    dict of ndarray
        ``time`` (n,), then for every file of :data:`CEINMS_OUTPUTS` present, the nmsctl name
        (``activation``, ``force``, ``norm_fibre_length`` (n, m), ``joint_moments`` (n, d)).

    Raises
    ------
    DataFileError
        If ``Torques.sto`` is missing, a wanted column is absent, or the files' times differ.
    """
    folder = Path(folder)
    if not (folder / "Torques.sto").is_file():
        raise DataFileError.at(folder / "Torques.sto", None, None,
                               "no Torques.sto: give the folder CEINMS wrote one trial's outputs into")
    out: dict[str, np.ndarray] = {}
    for stem, (name, per_mtu) in CEINMS_OUTPUTS.items():
        path = folder / f"{stem}.sto"
        if not path.is_file():
            continue
        table = read_table(path)
        wanted = mtu_names if per_mtu else dof_names
        cols = []
        for w in wanted:
            if w not in table.labels:
                raise DataFileError.at(path, table.label_line, f"column '{w}'",
                                       f"no column '{w}'{suggestion(w, table.labels)}; the CEINMS run used "
                                       f"another subject or DOF set than the nmsctl run")
            cols.append(table.data[:, table.labels.index(w)])
        if "time" in out and not np.allclose(out["time"], table.time, atol=1e-9):
            raise DataFileError.at(path, None, "time", "time column differs from Torques.sto of the same folder")
        out.setdefault("time", table.time)
        out[name] = np.column_stack(cols) if cols else np.zeros((table.time.shape[0], 0))
    return out
