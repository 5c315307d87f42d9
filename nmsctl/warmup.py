"""Compile (and cache) the numerical kernels before the first real command needs them.

The first ``nmsctl calibrate`` or ``run`` on a machine spends most of its time compiling the
numba kernels (about a minute of CPU on the README's example); they are then cached per user.
:func:`warm` does that compilation ahead of time, on the embedded example (the walk36 trial and
the gait2392 knee–ankle model installed with the package), through the same code paths as the
commands, so that every kernel is compiled for exactly the argument types real runs use:

- ``forward``: the open-loop run with an elastic tendon (scalar equilibrium and output kernels,
  B-spline kinematics, the twitch filter) and a stiff tendon;
- ``calibrate``: a short least-squares calibration of that trial (its batched parameter sets use
  the vector kernels);
- ``closedloop``: a hybrid closed-loop run of a second of the trial (the per-frame solver).

The parts are independent, so ``nmsctl warmup -j 2`` compiles them in parallel processes. Nothing
is written outside a temporary directory and numba's cache (``NUMBA_CACHE_DIR`` or nmsctl's
per-user cache).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from nmsctl.examples import example_file

__all__ = ["PARTS", "main", "warm"]

#: The independent parts of the warm-up, in the order ``warm`` runs them.
PARTS = ("forward", "calibrate", "closedloop")

_MAPPING = ('<mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel>'
            '<channel weight="0.5">vas_med_r</channel></mtu><mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>')


def _trial(start: float, end: float) -> str:
    data = {name: example_file(f"example_data/walk36/{name}.sto") for name in ("emg", "ik", "id")}
    missing = [name for name, path in data.items() if path is None]
    if missing:
        raise FileNotFoundError(f"the embedded example is not installed (walk36 {', '.join(missing)}.sto)")
    return (f'<trial name="walk36"><excitations file="{data["emg"]}" type="envelope">{_MAPPING}</excitations>'
            f'<jointAngles file="{data["ik"]}"/><jointMoments file="{data["id"]}"/>'
            f'<timeRange start="{start}" end="{end}"/></trial>')


def _model() -> Path:
    model = example_file("models/gait2392_knee_ankle_r.xml")
    if model is None:
        raise FileNotFoundError("the embedded example model (gait2392_knee_ankle_r.xml) is not installed")
    return model


def _run(folder: Path, tendon: str, mode: str = "", start: float = 6.0, end: float = 8.0) -> None:
    from nmsctl.pipeline import run_setup
    from nmsctl.setup.run_xml import read_run_setup

    path = folder / f"warm_{tendon}{'_' + mode if mode else ''}.xml"
    mode_el = f'<mode type="{mode}"/>' if mode else ""
    path.write_text(f'<nmsctlRun version="1"><model>{_model()}</model><tendon>{tendon}</tendon>'
                    f'<dofs>knee_angle_r ankle_angle_r</dofs>{mode_el}'
                    f'<resultsDirectory>{folder / "results"}</resultsDirectory>{_trial(start, end)}</nmsctlRun>')
    run_setup(read_run_setup(path))


def _calibrate(folder: Path) -> None:
    from nmsctl.calibration.calibrate import calibrate
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    path = folder / "warm_calibration.xml"
    path.write_text(
        f'<nmsctlCalibration version="1"><model>{_model()}</model><tendon>elastic</tendon>'
        f'<resultsDirectory>{folder / "calibration"}</resultsDirectory>'
        f'<calibratedModel>warm_calibrated.xml</calibratedModel>'
        '<optimizer><leastSquares starts="2" seed="1" maxEvaluations="200" polishEvaluations="0"/></optimizer>'
        '<step name="warm"><dofs>knee_angle_r ankle_angle_r</dofs>'
        '<parameter name="c1" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>'
        '<parameter name="tendonSlackLength" sharing="single"><relative lo="0.95" hi="1.05"/></parameter>'
        f'</step>{_trial(6.0, 8.0)}</nmsctlCalibration>')
    calibrate(read_calibration_setup(path), identify=False)


def warm(part: str) -> None:
    """Compile the kernels of one part of the warm-up (see the module docstring).

    Parameters
    ----------
    part : {"forward", "calibrate", "closedloop"}
        Which code paths to run on the embedded example.

    Raises
    ------
    ValueError
        For an unknown part.
    FileNotFoundError
        When the embedded example is not installed with the package.
    """
    if part not in PARTS:
        raise ValueError(f"unknown warm-up part '{part}'; expected one of {', '.join(PARTS)}")
    with tempfile.TemporaryDirectory(prefix="nmsctl-warmup-") as tmp:
        folder = Path(tmp)
        if part == "forward":
            _run(folder, "elastic")
            _run(folder, "stiff")
        elif part == "calibrate":
            _calibrate(folder)
        else:
            _run(folder, "stiff", mode="hybrid", start=6.0, end=7.0)


def main(part: str) -> None:
    """One part in its own process (``nmsctl warmup``): exit 3 with one line when a write fails."""
    import sys

    try:
        warm(part)
    except OSError as exc:
        from nmsctl.io.commit import describe_os_error

        reason = describe_os_error(exc)
        if reason is None:
            raise
        print(f"{reason}" + (f" while writing {exc.filename}" if getattr(exc, "filename", None) else ""),
              file=sys.stderr)
        sys.exit(3)
