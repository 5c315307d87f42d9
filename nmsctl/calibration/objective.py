"""The calibration objective, evaluated for many parameter sets in one call.

J(z) = Σ_trials Σ_dofs w_d · SSE_d / (var(M_d) · n_frames)
     + w_l · Σ_MTUs Σ_frames excess(l_m/l0)² / n_frames    (normalised fibre length outside a band)
     + w_f · (failed tendon equilibria / MTU-frames)
     + w_p · Σ_k (z_k − z0_k)² / k                         (prior: pull toward the uncalibrated values)

Optional per-frame weights ω_t (``frame_weights``; the cycle bootstrap's multiplicities) make
every frame sum, count and variance above a weighted one (SSE_d = Σ_t ω_t r_t², n_frames = Σ_t ω_t,
var the ω-weighted variance): the objective of the data set in which frame t appears ω_t times,
while each trial is still simulated once, whole (activation and tendon states run through it).

``z`` are the parameters in unit coordinates of their ranges and ``z0`` the uncalibrated model's
values, so the prior treats every parameter alike whatever its physical unit.

Each term is a sum of squares, so :meth:`CalibrationProblem.residuals` returns the residual
vector whose squared norm is J; least-squares optimisers use it directly. The fibre-length term
has one residual per MTU and trial, the root of its sum over frames: the same objective as one
residual per frame, with ~n_frames times fewer rows (the least-squares step's SVD dominated the
run time with one per MTU-frame).
"""
from __future__ import annotations

import time as _time
from dataclasses import replace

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
    prior_weight : float
        Weight ``w_p`` of the pull toward the uncalibrated values (0: none).
    max_evaluations : int, optional
        Hard budget: an evaluation that would exceed it raises :class:`BudgetExhausted`
        before any work, so ``n_evaluations`` never exceeds it.
    frame_weights : list of (ndarray or None), optional
        Per trial, a non-negative weight per frame (``time``) or None (every frame 1, the
        default). Weight 0 drops a frame from the objective; an integer weight repeats it.
    """

    def __init__(self, space: ParameterSpace, trials: list[TrialInputs], dofs: list[str], curves: CurveSet, *,
                 tendon="stiff", activation_model="exponential", dof_weights=None, fibre_band=(0.5, 1.5),
                 fibre_weight=100.0, failure_weight=100.0, tolerance=1e-6, prior_weight=0.0,
                 max_evaluations=None, frame_weights=None):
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
        self.prior_weight = float(prior_weight)
        self.z_prior = space.start()
        self.max_evaluations = max_evaluations
        self.base = model_parameters(space.model, space.mtu_names)
        weights = dof_weights or {}
        fw_list = list(frame_weights) if frame_weights is not None else [None] * len(trials)
        if len(fw_list) != len(trials):
            raise ValueError(f"{len(fw_list)} frame-weight arrays for {len(trials)} trials")
        self._targets = []
        #: per trial, (frame weights (n,) or None, their sum) for the penalty terms
        self._frames = []
        for t, fw in zip(trials, fw_list):
            cols = [t.dof_names.index(d) for d in self.dofs]
            rec = t.recorded_moments[:, cols]
            valid = ~np.isnan(rec)
            if fw is None:
                n_valid = valid.sum(axis=0)
                var = np.array([np.var(rec[valid[:, k], k]) if n_valid[k] > 1 else np.nan
                                for k in range(len(cols))])
                self._frames.append((None, float(t.time.shape[0])))
            else:
                fw = np.asarray(fw, dtype=float)
                if fw.shape != t.time.shape or np.any(~np.isfinite(fw)) or np.any(fw < 0):
                    raise ValueError(f"trial {t.name}: frame weights must be {t.time.shape[0]} finite values >= 0")
                wv = valid * fw[:, None]
                n_valid = wv.sum(axis=0)
                var = np.array([_weighted_var(rec[valid[:, k], k], fw[valid[:, k]]) if n_valid[k] > 0 else np.nan
                                for k in range(len(cols))])
                self._frames.append((fw, float(fw.sum())))
            scale = np.array([np.sqrt(weights.get(d, 1.0) / (var[k] * n_valid[k])) if n_valid[k] > 1 and var[k] > 0
                              else 0.0 for k, d in enumerate(self.dofs)])
            if fw is not None:
                # sqrt(ω_t) on every residual: its square is the frame's weight in SSE
                valid = valid * np.sqrt(fw)[:, None]
            self._targets.append((cols, np.where(valid != 0, rec, 0.0), valid, scale))
        self.n_evaluations = 0
        self.seconds = 0.0

    def simulate(self, z, trial: TrialInputs):
        """Forward model of ``trial`` for the parameter sets ``z`` (n_sets, k)."""
        params = dict(self.base)
        params.update(self.space.arrays(z))
        return forward(trial, params, self.curves, tendon=self.tendon, activation_model=self.activation_model,
                       tolerance=self.tolerance)

    def _charge(self, n: int):
        if self.max_evaluations is not None and self.n_evaluations + n > self.max_evaluations:
            raise BudgetExhausted(f"{n} more evaluations would exceed the budget of {self.max_evaluations}")

    def residuals(self, z) -> np.ndarray:
        """Residual vectors (n_sets, n_residuals); ``sum(r**2, axis=1)`` is the objective."""
        t0 = _time.perf_counter()
        z = np.atleast_2d(z)
        self._charge(z.shape[0])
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
        for trial, (cols, rec, valid, scale), (fw, n_w) in zip(self.trials, self._targets, self._frames):
            out = self.simulate(z, trial)
            m = out["joint_moments"][:, :, cols]  # (P, n, d)
            r = (m - rec[None]) * valid[None] * scale[None, None, :]
            parts.append(r.reshape(z.shape[0], -1))
            n = trial.time.shape[0]
            x = np.asarray(out["state"].norm_fibre_length).reshape(n, z.shape[0], -1)
            excess = np.maximum(lo - x, 0.0) + np.maximum(x - hi, 0.0)
            sq = excess * excess if fw is None else excess * excess * fw[:, None, None]
            parts.append(np.sqrt(self.fibre_weight / n_w * np.sum(sq, axis=0)))  # (P, m)
            if self.tendon == "elastic":
                failed = ~np.asarray(out["state"].converged).reshape(n, z.shape[0], -1)
                frac = (failed.mean(axis=(0, 2)) if fw is None
                        else np.einsum("t,tpm->p", fw, failed.astype(float)) / (n_w * failed.shape[2]))
                parts.append(np.sqrt(self.failure_weight * frac)[:, None])
        if self.prior_weight > 0:
            parts.append(np.sqrt(self.prior_weight / z.shape[1]) * (z - self.z_prior[None]))
        self.n_evaluations += z.shape[0]
        self.seconds += _time.perf_counter() - t0
        return np.concatenate(parts, axis=1)

    def jacobian(self, z, step=1e-3):
        """Residuals at ``z`` (k,) and their forward-difference Jacobian (n_residuals, k).

        Counts as ``k`` evaluations (one per column, as a batch of ``k`` perturbed parameter
        sets would; ``z`` itself was counted when its residuals were evaluated) but simulates only what a column changes: component ``j`` moves the MTUs it
        sets, so its column re-simulates those MTUs alone and adds their force change to the
        unperturbed moments. For per-MTU parameters this is ~n_mtus times less work than
        re-simulating the whole model per column (exact: MTUs are independent given their
        parameters). Steps go backwards at the upper bound.
        """
        t0 = _time.perf_counter()
        z = np.asarray(z, dtype=float)
        k = z.shape[0]
        self._charge(k)
        steps = np.where(z + step <= 1.0, step, -step)
        comps = self.space.components
        # every perturbed MTU of every column, as one list of "virtual" MTUs
        cols_mtu = np.concatenate([c.mtu_index for c in comps])
        owner = np.repeat(np.arange(k), [c.mtu_index.size for c in comps])
        zp = np.repeat(z[None], k, axis=0)
        zp[np.arange(k), np.arange(k)] += steps
        per_set = self.space.arrays(np.vstack([z[None], zp]))  # (k+1, n_mtus) per attribute
        params0 = dict(self.base)
        params0.update({a: v[0] for a, v in per_set.items()})
        virt = {a: np.asarray(v)[cols_mtu].copy() for a, v in params0.items()}
        for a, v in per_set.items():
            virt[a] = v[1 + owner, cols_mtu]
        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        lo, hi = self.fibre_band
        r0_parts, j_parts = [], []
        try:
            for trial, (cols, rec, valid, scale), (fw, n_w) in zip(self.trials, self._targets, self._frames):
                n = trial.time.shape[0]
                base = self.simulate(z[None], trial)
                sub = replace(trial, mtu_names=[trial.mtu_names[i] for i in cols_mtu],
                              excitation=trial.excitation[:, cols_mtu], mtu_length=trial.mtu_length[:, cols_mtu],
                              moment_arms=trial.moment_arms[:, cols_mtu][:, :, cols], dmoment_arms=None)
                pert = forward(sub, virt, self.curves, tendon=self.tendon, activation_model=self.activation_model,
                               tolerance=self.tolerance)
                f0 = np.asarray(base["state"].force)  # (n, m)
                f1 = np.asarray(pert["state"].force)  # (n, M)
                dmom = (f1 - f0[:, cols_mtu])[:, :, None] * sub.moment_arms  # (n, M, d)
                dcol = np.zeros((n, k, len(cols)))
                np.add.at(dcol, (slice(None), owner), dmom)
                m0 = base["joint_moments"][0][:, cols]
                r_m0 = (m0 - rec) * valid * scale[None, :]
                J_m = (dcol * (valid * scale[None, :])[:, None, :]).transpose(0, 2, 1).reshape(n * len(cols), k)
                x0 = np.asarray(base["state"].norm_fibre_length)
                x1 = np.asarray(pert["state"].norm_fibre_length)
                q0 = (np.maximum(lo - x0, 0.0) + np.maximum(x0 - hi, 0.0)) ** 2
                q1 = (np.maximum(lo - x1, 0.0) + np.maximum(x1 - hi, 0.0)) ** 2
                if fw is not None:
                    q0, q1 = q0 * fw[:, None], q1 * fw[:, None]
                s0 = np.sum(q0, axis=0)  # (m,)
                s1 = np.sum(q1, axis=0)  # (M,)
                e0 = np.sqrt(self.fibre_weight / n_w * s0)
                m = x0.shape[1]
                J_f = np.zeros((m, k))
                np.add.at(J_f, (cols_mtu, owner), np.sqrt(self.fibre_weight / n_w * s1) - e0[cols_mtu])
                r0_parts += [r_m0.ravel(), e0]
                j_parts += [J_m, J_f]
                if self.tendon == "elastic":
                    fail0 = ~np.asarray(base["state"].converged)
                    fail1 = ~np.asarray(pert["state"].converged)
                    if fw is None:
                        count0 = fail0.sum()
                        dcount = np.zeros(k)
                        np.add.at(dcount, owner, (fail1.astype(int) - fail0[:, cols_mtu]).sum(axis=0))
                        size = fail0.size
                    else:  # frame-weighted counts (as in the residuals)
                        count0 = float(fw @ fail0.sum(axis=1))
                        dcount = np.zeros(k)
                        np.add.at(dcount, owner, fw @ (fail1.astype(float) - fail0[:, cols_mtu]))
                        size = n_w * fail0.shape[1]
                    rf0 = np.sqrt(self.failure_weight * count0 / size)
                    rf1 = np.sqrt(self.failure_weight * np.maximum(count0 + dcount, 0) / size)
                    r0_parts.append(np.array([rf0]))
                    j_parts.append((rf1 - rf0)[None, :])
        finally:
            numba.set_num_threads(threads)
        if self.prior_weight > 0:
            w = np.sqrt(self.prior_weight / k)
            r0_parts.append(w * (z - self.z_prior))
            j_parts.append(np.zeros((k, k)))
        r0 = np.concatenate(r0_parts)
        J = np.vstack(j_parts)
        # the finite differences of everything above, divided by the step
        J[: J.shape[0] - (k if self.prior_weight > 0 else 0)] /= steps[None, :]
        if self.prior_weight > 0:
            J[-k:] = np.diag(np.full(k, np.sqrt(self.prior_weight / k)))
        self.n_evaluations += k
        self.seconds += _time.perf_counter() - t0
        return r0, J

    def objective(self, z) -> np.ndarray:
        """Objective values (n_sets,)."""
        r = self.residuals(z)
        return np.sum(r * r, axis=1)

    def moments(self, z):
        """Predicted moments per trial for one parameter set: list of (n, n_dofs)."""
        return [self.simulate(np.atleast_2d(z), t)["joint_moments"][0][:, cols]
                for t, (cols, *_rest) in zip(self.trials, self._targets)]


def _weighted_var(x, w) -> float:
    """Variance of ``x`` with frequency weights ``w`` (population form, as :func:`numpy.var`)."""
    sw = w.sum()
    if sw <= 0:
        return float("nan")
    mean = float(w @ x) / sw
    return float(w @ (x - mean) ** 2) / sw


class BudgetExhausted(RuntimeError):
    """The evaluation budget does not allow the requested evaluations."""
