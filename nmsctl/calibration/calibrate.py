"""Run a calibration: load the trials once per step, search, apply, score before and after."""
from __future__ import annotations

import time
from dataclasses import dataclass, field


from nmsctl import metrics
from nmsctl.calibration.objective import CalibrationProblem
from nmsctl.calibration.optimizers import least_squares_multistart, simulated_annealing
from nmsctl.calibration.parameters import ParameterSpace
from nmsctl.model import Model
from nmsctl.pipeline import curve_set, load_trials
from nmsctl.setup.calibrate_xml import CalibrationSetup


@dataclass
class StepResult:
    """Outcome of one calibration step."""

    name: str
    dofs: list[str]
    objective_start: float
    objective: float
    n_evaluations: int
    seconds: float
    parameters: list[dict]
    history: list[dict]
    metrics_before: dict
    metrics_after: dict
    optimizer: str
    message: str = ""


@dataclass
class CalibrationResult:
    model: Model
    steps: list[StepResult] = field(default_factory=list)

    @property
    def objective(self) -> float:
        return self.steps[-1].objective if self.steps else float("nan")


def _scores(problem: CalibrationProblem, z) -> dict:
    out = {}
    for trial, pred in zip(problem.trials, problem.moments(z)):
        cols = [trial.dof_names.index(d) for d in problem.dofs]
        out[trial.name] = metrics.moment_metrics(trial.time, pred, trial.recorded_moments[:, cols], problem.dofs)
    return out


def build_problem(setup: CalibrationSetup, step, model: Model) -> CalibrationProblem:
    """The step's problem on ``model`` (its trials loaded on the step's MTUs and DOFs)."""
    step_model = model.subset(step.dofs)
    run = setup.run_setup()
    trials = load_trials(run, setup.trials, step_model)  # every trial's problems at once
    space = ParameterSpace(step_model, step.parameters)
    return CalibrationProblem(space, trials, step.dofs, curve_set(model), tendon=setup.tendon,
                              activation_model=setup.activation, dof_weights=step.dof_weights,
                              fibre_band=step.fibre_band, fibre_weight=step.fibre_weight,
                              failure_weight=step.failure_weight, tolerance=setup.tolerance)


def calibrate(setup: CalibrationSetup, progress=None) -> CalibrationResult:
    """Calibrate every step in order; each step starts from the previous step's model.

    Parameters
    ----------
    setup : CalibrationSetup
    progress : callable, optional
        ``progress(step_name, n_evaluations, best_objective)`` for long runs.
    """
    model = setup.model
    result = CalibrationResult(model=model)
    opts = setup.optimizer_options
    for step in setup.steps:
        t0 = time.perf_counter()
        problem = build_problem(setup, step, model)
        z0 = problem.space.start()
        j0 = float(problem.objective(z0[None])[0])
        before = _scores(problem, z0)
        report = (lambda n, best, s=step.name: progress(s, n, best)) if progress else None
        if setup.optimizer == "simulatedAnnealing":
            found = simulated_annealing(problem, z0, T=opts["T"], rt=opts["rt"], NS=opts["NS"], NT=opts["NT"],
                                        epsilon=opts["epsilon"], no_epsilon=opts["noEpsilon"],
                                        max_evaluations=opts["maxNoEval"], seed=opts["seed"], progress=report)
        else:
            # maxEvaluations bounds every evaluation of the least-squares stage, the start's included
            found = least_squares_multistart(problem, z0, starts=opts["starts"], seed=opts["seed"],
                                             max_evaluations=max(1, opts["maxEvaluations"] - 1), progress=report)
            if opts.get("polishEvaluations", 0) > 0:
                # The least-squares basins are narrow and many; a short, cold annealing run from
                # the best one finds lower ones nearby (measured on the walk36 set-up: objective
                # 0.253 -> 0.235, against 0.234 for 91,500 evaluations of annealing from the start).
                polished = simulated_annealing(problem, found.z, T=0.01 * found.objective, rt=0.5, NS=5, NT=3,
                                               epsilon=1e-6 * found.objective, no_epsilon=4,
                                               max_evaluations=opts["polishEvaluations"], seed=opts["seed"],
                                               progress=report)
                if polished.objective < found.objective:
                    polished.history = found.history + [dict(h, stage="polish") for h in polished.history]
                    polished.n_evaluations += found.n_evaluations
                    found = polished
        z = found.z if found.objective <= j0 else z0  # never return something worse than the start
        model = problem.space.apply(z, model)
        result.steps.append(StepResult(
            name=step.name, dofs=step.dofs, objective_start=j0, objective=min(found.objective, j0),
            n_evaluations=problem.n_evaluations, seconds=time.perf_counter() - t0,
            parameters=problem.space.table(z), history=found.history, metrics_before=before,
            metrics_after=_scores(problem, z), optimizer=setup.optimizer, message=str(found.message)))
    result.model = model
    return result


def summary_lines(result: CalibrationResult) -> list[str]:
    """Human-readable summary (stderr)."""
    lines = []
    for s in result.steps:
        lines.append(f"step {s.name} ({', '.join(s.dofs)}): objective {s.objective_start:.4g} -> {s.objective:.4g} "
                     f"in {s.n_evaluations} evaluations, {s.seconds:.1f} s ({s.optimizer})")
        for trial, dofs in s.metrics_after.items():
            for dof, m in dofs.items():
                b = s.metrics_before[trial][dof]
                lines.append(f"  {trial:<14s} {dof:<16s} R2 {b['r2']:6.3f} -> {m['r2']:6.3f}   "
                             f"RMSE {b['rmse']:7.2f} -> {m['rmse']:7.2f} N*m")
        at_bound = [p["parameter"] for p in s.parameters if p["at_bound"]]
        if at_bound:
            lines.append(f"  at a bound: {', '.join(at_bound[:12])}{' ...' if len(at_bound) > 12 else ''}")
    return lines
