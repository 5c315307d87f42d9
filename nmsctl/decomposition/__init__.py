"""HD-EMG decomposition into motor-unit discharges by convolutive blind source separation.

The estimator is :class:`Decomposer`; the pure functions it is built from live in the
submodules (``preprocessing``, ``whitening``, ``ica``, ``spikes``, ``refine``, ``agreement``,
``duplicates``).
"""
from nmsctl.decomposition.agreement import Agreement, match_units, rate_of_agreement
from nmsctl.decomposition.estimator import DEFAULTS, Decomposer, MotorUnit

__all__ = ["Decomposer", "MotorUnit", "DEFAULTS", "rate_of_agreement", "match_units", "Agreement"]
