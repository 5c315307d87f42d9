"""Reading one trial's files into a :class:`RawTrial`: tables exactly as stored, nothing aligned.

This is the only place where ``nmsctl run`` and ``nmsctl calibrate`` read a trial's data files;
:func:`nmsctl.pipeline.prepare_trial` then checks and aligns them (pure code on arrays).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from nmsctl.errors import DataFileError, Issue
from nmsctl.io.sto import Table, read_table

__all__ = ["RawTrial", "read_raw_trial", "read_excitation_table"]


@dataclass
class RawTrial:
    """One trial's tables, as read.

    Attributes
    ----------
    excitations : Table
        EMG envelopes, raw EMG or CSTs (the trial's ``<excitations>``).
    kinematics : Table
        Joint angles (``<jointAngles>``) or MTU lengths (``<mtuLengths>``).
    moment_arms : dict of str to Table
        ``<momentArms>`` per model DOF (empty with joint angles).
    moments : list of (MomentsSpec, Table)
        ``<jointMoments>`` files with their column specifications.
    """

    excitations: Table
    kinematics: Table
    moment_arms: dict = field(default_factory=dict)
    moments: list = field(default_factory=list)


def read_excitation_table(path) -> Table:
    """An excitation or raw-EMG file.

    A C3D file's analog channels (``.c3d``, :mod:`nmsctl.io.c3d`), or a table
    (:func:`nmsctl.io.sto.read_table`).
    """
    if str(path).lower().endswith(".c3d"):
        from nmsctl.io.c3d import read_c3d_table

        return read_c3d_table(path)
    return read_table(path)


def _read(path, issues: list[Issue], reader=read_table):
    try:
        return reader(path)
    except DataFileError as exc:
        issues.extend(exc.issues)
        return None


def read_raw_trial(trial, dof_names) -> RawTrial:
    """Read every data file of ``trial`` (a :class:`nmsctl.model.Trial`).

    Parameters
    ----------
    trial : Trial
    dof_names : list of str
        The DOFs simulated (their moment-arm files are read).

    Raises
    ------
    DataFileError
        With the problems of every file at once (each reader's file:line messages).
    """
    issues: list[Issue] = []
    excitations = _read(trial.excitations.file, issues, read_excitation_table)
    kinematics = _read(trial.joint_angles if trial.joint_angles is not None else trial.mtu_lengths, issues)
    arms = {d: _read(trial.moment_arms[d], issues) for d in dof_names} if trial.joint_angles is None else {}
    moments = [(m, _read(m.file, issues)) for m in trial.moments]
    if issues:
        raise DataFileError(issues)
    return RawTrial(excitations=excitations, kinematics=kinematics, moment_arms=arms, moments=moments)
