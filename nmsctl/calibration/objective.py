"""The calibration objective, evaluated for many parameter sets in one call.

J(z) = Σ_trials Σ_dofs w_d · SSE_d / (var(M_d) · n_frames)
     + w_l · Σ_frames,MTUs excess(l_m/l0)² / n_frames      (normalised fibre length outside a band)
     + w_f · (failed tendon equilibria / MTU-frames)

Each term is a sum of squares, so :meth:`CalibrationProblem.residuals` returns the residual
vector whose squared norm is J; least-squares optimisers use it directly.
"""
from __future__ import annotations

import time as _time

import numba
import numpy as np

from nmsctl.calibration.parameters import ParameterSpace
from nmsctl.mtu.curves import CurveSet
from nmsctl.pipeline import TrialInputs, forward, model_parameters


class CalibrationProblem:
    """Everything needed to score parameter sets of one calibration step.

    Parameters
    ----------
    space : ParameterSpace
    trials : list of TrialInputs
        Loaded once, on the step's model (its MTUs and DOFs).
    dofs : list of str
        DOFs whose moments enter the objective.
    curves : CurveSet
    tendon, activation_model : str
    dof_weights : dict, optional
        Per-DOF weights (default 1).
    fibre_band : (float, float)
        Admissible normalised fibre lengths (default 0.5–1.5).
    fibre_weight, failure_weight : float
        Penalty weights (defaults 100 and 100).
    tolerance : float
        Elastic-tendon equilibrium tolerance.
    """

    def __init__(self, space: ParameterSpace, trials: list[TrialInputs], dofs: list[str], curves: CurveSet, *,
                 tendon="stiff", activation_model="exponential", dof_weights=None, fibre_band=(0.5, 1.5),
                 fibre_weight=100.0, failure_weight=100.0, tolerance=1e-6):
        self.space = space
        self.trials = trials
        self.dofs = list(dofs)
        self.curves = curves
        self.tendon = tendon
        self.activation_model = activation_model
        self.fibre_band = fibre_band
        self.fibre_weight = float(fibre_weight)
        self.failure_weight = float(failure_weight)
        self.tolerance = tolerance
        self.base = model_parameters(space.model, space.mtu_names)
        weights = dof_weights or {}
        self._targets = []
        for t in trials:
            cols = [t.dof_names.index(d) for d in self.dofs]
            rec = t.recorded_moments[:, cols]
            valid = ~np.isnan(rec)
            n_valid = valid.sum(axis=0)
            var = np.array([np.var(rec[valid[:, k], k]) if n_valid[k] > 1 else np.nan for k in range(len(cols))])
            scale = np.array([np.sqrt(weights.get(d, 1.0) / (var[k] * n_valid[k])) if n_valid[k] > 1 and var[k] > 0
                              else 0.0 for k, d in enumerate(self.dofs)])
            self._targets.append((cols, np.where(valid, rec, 0.0), valid, scale))
        self.n_evaluations = 0
        self.seconds = 0.0

    def simulate(self, z, trial: TrialInputs):
        """Forward model of ``trial`` for the parameter sets ``z`` (n_sets, k)."""
        params = dict(self.base)
        params.update(self.space.arrays(z))
        return forward(trial, params, self.curves, tendon=self.tendon, activation_model=self.activation_model,
                       tolerance=self.tolerance)

    def residuals(self, z) -> np.ndarray:
        """Residual vectors (n_sets, n_residuals); ``sum(r**2, axis=1)`` is the objective."""
        t0 = _time.perf_counter()
        z = np.atleast_2d(z)
        # One parameter set is too little work to share: waking the second thread for every
        # kernel costs more than it saves (measured 8 ms vs 84 ms per evaluation on a busy
        # machine), and sequential searches (annealing) evaluate one set at a time.
        threads = numba.get_num_threads()
        if z.shape[0] < 4:
            numba.set_num_threads(1)
        try:
            return self._residuals(z, t0)
        finally:
            numba.set_num_threads(threads)

    def _residuals(self, z, t0) -> np.ndarray:
        parts = []
        lo, hi = self.fibre_band
        for trial, (cols, rec, valid, scale) in zip(self.trials, self._targets):
            out = self.simulate(z, trial)
            m = out["joint_moments"][:, :, cols]  # (P, n, d)
            r = (m - rec[None]) * valid[None] * scale[None, None, :]
            parts.append(r.reshape(z.shape[0], -1))
            n = trial.time.shape[0]
            x = np.asarray(out["state"].norm_fibre_length).reshape(n, z.shape[0], -1)
            excess = np.maximum(lo - x, 0.0) + np.maximum(x - hi, 0.0)
            parts.append((np.sqrt(self.fibre_weight / n) * excess).transpose(1, 0, 2).reshape(z.shape[0], -1))
            if self.tendon == "elastic":
                failed = ~np.asarray(out["state"].converged).reshape(n, z.shape[0], -1)
                frac = failed.mean(axis=(0, 2))
                parts.append(np.sqrt(self.failure_weight * frac)[:, None])
        self.n_evaluations += z.shape[0]
        self.seconds += _time.perf_counter() - t0
        return np.concatenate(parts, axis=1)

    def objective(self, z) -> np.ndarray:
        """Objective values (n_sets,)."""
        r = self.residuals(z)
        return np.sum(r * r, axis=1)

    def moments(self, z):
        """Predicted moments per trial for one parameter set: list of (n, n_dofs)."""
        return [self.simulate(np.atleast_2d(z), t)["joint_moments"][0][:, cols]
                for t, (cols, *_rest) in zip(self.trials, self._targets)]
