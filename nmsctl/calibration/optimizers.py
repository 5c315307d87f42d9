"""Search methods on the unit cube [0, 1]^k.

- :func:`least_squares_multistart` (default): bounded Levenberg–Marquardt on the objective's
  residual vector, with the Jacobian by forward differences (re-simulating only the MTUs each
  parameter touches, :meth:`CalibrationProblem.jacobian`), from the model's own values and from
  Latin-hypercube starts; the best result wins.
- :func:`simulated_annealing`: Corana et al. (1987), as CEINMS calibrates (T, rt, NS, NT,
  epsilon, noEpsilon, maxNoEval), seeded.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import qmc

from nmsctl.calibration.objective import BudgetExhausted


@dataclass
class SearchResult:
    """Best point found, its objective, and the search history."""

    z: np.ndarray
    objective: float
    n_evaluations: int
    history: list[dict] = field(default_factory=list)
    message: str = ""


def least_squares_multistart(problem, z0, *, starts=3, seed=0, max_evaluations=20000, fd_step=1e-3,
                             screen_iterations=12, progress=None) -> SearchResult:
    """Bounded least squares from ``z0`` and ``starts - 1`` Latin-hypercube points.

    Every start first runs ``screen_iterations`` Levenberg–Marquardt iterations; the best of them is
    then continued to convergence (or to the evaluation budget). The problem has several local
    minima (measured: different starts end 2-3x apart in objective), and the screening finds the
    good basin at a fraction of the cost of converging every start.

    Parameters
    ----------
    problem : CalibrationProblem
    z0 : ndarray (k,)
        Start in unit coordinates (the model's own values).
    starts : int
        Number of starts (>= 1).
    seed : int
        Seed of the Latin hypercube.
    max_evaluations : int
        Budget of objective evaluations (Jacobian columns count); never exceeded: the search
        stops at the first evaluation that would exceed it and returns the best point seen.
    fd_step : float
        Forward-difference step in unit coordinates.
    screen_iterations : int
        Iterations given to every start before the best one is refined.
    progress : callable, optional
        ``progress(n_evaluations, best_objective)``.
    """
    k = z0.shape[0]
    points = [np.clip(np.asarray(z0, float), 0, 1)]
    if starts > 1:
        points += list(qmc.LatinHypercube(d=k, seed=seed).random(starts - 1))
    history = []
    first = problem.n_evaluations
    best = {"objective": np.inf, "z": points[0]}
    # the budget is enforced by the problem itself: an evaluation that would exceed it raises
    # before any work, so the total never exceeds max_evaluations
    saved_budget = getattr(problem, "max_evaluations", None)
    problem.max_evaluations = first + max_evaluations

    def solve(z_start, n_iter, label):
        try:
            z, val, status, msg = _bounded_levenberg_marquardt(problem, z_start, n_iter, fd_step, best,
                                                               history, label, first, progress)
        except BudgetExhausted:
            history.append({"start": label, "evaluations": problem.n_evaluations - first,
                            "objective": best["objective"], "status": "budget"})
            return None, best["objective"], None
        history.append({"start": label, "evaluations": problem.n_evaluations - first, "objective": val,
                        "status": status})
        return z, val, (status, msg)

    message = "budget reached"
    try:
        screened = []
        for s, z in enumerate(points):
            out = solve(z, screen_iterations if starts > 1 else 10**6, s)
            if out[2] is None:
                break
            screened.append(out)
        if len(screened) == len(points):
            s_best = int(np.argmin([v for _, v, _ in screened]))
            z, val, (status, message) = screened[s_best]
            if starts > 1 and status == "iterations":
                out = solve(z, 10**6, f"refine {s_best}")
                if out[2] is not None:
                    message = out[2][1]
    finally:
        problem.max_evaluations = saved_budget
    return SearchResult(z=best["z"], objective=best["objective"], n_evaluations=problem.n_evaluations - first,
                        history=history, message=message)


def _check_budget(problem, n: int) -> None:
    """Refuse ``n`` more evaluations beyond ``problem.max_evaluations`` (for problems that do not
    enforce it themselves, e.g. a plain residual function wrapped in an object).
    """
    limit = getattr(problem, "max_evaluations", None)
    if limit is not None and problem.n_evaluations + n > limit:
        raise BudgetExhausted(f"{n} more evaluations would exceed the budget of {limit}")


def _bounded_levenberg_marquardt(problem, z, max_iter, fd_step, best, history, label, first, progress,
                                 ftol=1e-8, xtol=1e-8):
    """Levenberg–Marquardt on the unit box with a projected step and an active set.

    The k×k normal equations (JᵀJ + λ D) δ = −Jᵀr are formed once per Jacobian and re-solved
    for every damping λ tried: with n_residuals ≫ k that costs a fraction of an SVD of J (which
    dominated the run time of a trust-region solver here). Parameters at a bound whose gradient
    points outwards are frozen for the step (the projected-gradient active set).
    Returns ``(z, objective, status, message)``; status "iterations" when ``max_iter`` was hit.
    """
    z = np.clip(np.asarray(z, float), 0.0, 1.0)

    def evaluate(x):
        _check_budget(problem, 1)
        r = problem.residuals(x[None])[0]
        val = float(r @ r)
        if val < best["objective"]:
            best.update(objective=val, z=x.copy())
        return r, val

    r, f = evaluate(z)
    lam = 1e-3
    for _it in range(max_iter):
        if hasattr(problem, "jacobian"):
            _, J = problem.jacobian(z, fd_step)
        else:
            steps = np.where(z + fd_step <= 1.0, fd_step, -fd_step)
            Z = np.repeat(z[None], z.size, axis=0)
            Z[np.arange(z.size), np.arange(z.size)] += steps
            _check_budget(problem, z.size)
            J = ((problem.residuals(Z) - r[None]) / steps[:, None]).T
        history.append({"start": label, "evaluations": problem.n_evaluations - first, "objective": f})
        if progress:
            progress(problem.n_evaluations - first, best["objective"])
        g = J.T @ r
        H = J.T @ J
        free = ~(((z <= 0.0) & (g > 0)) | ((z >= 1.0) & (g < 0)))
        if not free.any() or np.max(np.abs(g[free])) < 1e-12:
            return z, f, "converged", "gradient vanishes on the free parameters"
        Hf, gf = H[np.ix_(free, free)], g[free]
        d = np.maximum(np.diag(Hf), 1e-12 * max(np.max(np.diag(Hf)), 1e-300))
        while True:
            try:
                step = -np.linalg.solve(Hf + lam * np.diag(d), gf)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            z_new = z.copy()
            z_new[free] = np.clip(z[free] + step, 0.0, 1.0)
            moved = np.max(np.abs(z_new - z))
            if moved < xtol:
                return z, f, "converged", "step below xtol"
            r_new, f_new = evaluate(z_new)
            if f_new < f:
                lam = max(lam / 3.0, 1e-9)
                reduction = (f - f_new) / max(f, 1e-300)
                z, r, f = z_new, r_new, f_new
                if reduction < ftol:
                    return z, f, "converged", "relative reduction below ftol"
                break
            lam *= 4.0
            if lam > 1e10:
                return z, f, "converged", "no descent step found"
    return z, f, "iterations", f"{max_iter} iterations"


def simulated_annealing(problem, z0, *, T=20.0, rt=0.3, NS=15, NT=5, epsilon=1e-5, no_epsilon=4,
                        max_evaluations=200000, seed=0, progress=None) -> SearchResult:
    """Corana et al. (1987) simulated annealing on [0, 1]^k (minimisation).

    Parameters follow CEINMS' names: initial temperature ``T``, cooling factor ``rt``, ``NS``
    cycles between step-length adjustments, ``NT`` adjustments between temperature reductions,
    termination when the last ``no_epsilon`` temperature levels' final values agree within
    ``epsilon`` (and with the best), or after ``max_evaluations``.
    """
    rng = np.random.default_rng(seed)
    k = z0.shape[0]
    x = np.clip(np.asarray(z0, float), 0, 1)
    f = float(problem.objective(x[None])[0])
    n_eval = 1
    x_opt, f_opt = x.copy(), f
    vm = np.ones(k)  # step lengths, unit coordinates
    f_star = [np.inf] * no_epsilon
    history = [{"evaluations": n_eval, "objective": f_opt, "temperature": T}]
    done = False
    while not done:
        n_acc = np.zeros(k)
        for _ in range(NT):
            for _ in range(NS):
                for h in range(k):
                    xp = x.copy()
                    xp[h] = x[h] + (2.0 * rng.random() - 1.0) * vm[h]
                    if not 0.0 <= xp[h] <= 1.0:
                        xp[h] = rng.random()
                    fp = float(problem.objective(xp[None])[0])
                    n_eval += 1
                    if fp <= f or rng.random() < np.exp((f - fp) / T):
                        x, f = xp, fp
                        n_acc[h] += 1
                        if fp < f_opt:
                            x_opt, f_opt = xp.copy(), fp
                    if n_eval >= max_evaluations:
                        done = True
                        break
                if done:
                    break
            if done:
                break
            ratio = n_acc / NS
            grow = ratio > 0.6
            shrink = ratio < 0.4
            vm[grow] *= 1.0 + 2.0 * (ratio[grow] - 0.6) / 0.4
            vm[shrink] /= 1.0 + 2.0 * (0.4 - ratio[shrink]) / 0.4
            np.minimum(vm, 1.0, out=vm)
            n_acc[:] = 0
        history.append({"evaluations": n_eval, "objective": f_opt, "temperature": T})
        if progress:
            progress(n_eval, f_opt)
        f_star = [f] + f_star[:-1]
        if abs(f_opt - f) <= epsilon and all(abs(f - fs) <= epsilon for fs in f_star[1:]):
            break
        T *= rt
        x, f = x_opt.copy(), f_opt
    return SearchResult(z=x_opt, objective=f_opt, n_evaluations=n_eval, history=history,
                        message="evaluation budget reached" if done else "converged")
