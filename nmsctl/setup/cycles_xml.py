"""Gait-cycle starts given in a setup: ``<cycleStarts>`` times, or the events of a C3D file.

Read by the report (cycle-mean figures) and by the calibration's cycle bootstrap; both take the
setup's own trials' starts from here.
"""
from __future__ import annotations

from pathlib import Path

from nmsctl.check import parse_number
from nmsctl.errors import InputError, Issue, SetupError
from nmsctl.io.c3d import c3d_event_times
from nmsctl.setup.xml import parse_xml, resolve

__all__ = ["cycle_starts_from_setup"]


def cycle_starts_from_setup(setup_path) -> dict:
    """``{trial name: [cycle start times]}`` from the ``<cycleStarts>`` of a run setup's trials.

    The setup has already been validated by the run-setup reader (the schema allows
    ``<cycleStarts>`` inside ``<trial>``); every number is checked, all problems reported at once.
    ``<cycleStarts event="Foot Strike" context="Right"/>`` takes the times of those events of a C3D
    file (``file=``, default the trial's ``<excitations>`` file) instead of listed times.
    """
    path = Path(setup_path).resolve()
    out, issues = {}, []
    for trial in parse_xml(path).getroot().iter("trial"):
        for el in trial.iter("cycleStarts"):
            if el.get("event") is not None:  # the times of a C3D file's events
                out[trial.get("name")] = _c3d_cycle_starts(path, trial, el, issues)
                continue
            if el.get("context") is not None or el.get("file") is not None:
                issues.append(_issue(path, el.sourceline, "context= and file= go with event=\"...\" (the C3D event "
                                     "that starts a cycle, e.g. event=\"Foot Strike\" context=\"Right\")"))
                continue
            vals = [parse_number(tok, "cycle start time (s)", path=path, line=el.sourceline, element="cycleStarts",
                                 issues=issues) for tok in (el.text or "").split()]
            vals = [v for v in vals if v is not None]
            if any(b <= a for a, b in zip(vals, vals[1:])):
                issues.append(_issue(path, el.sourceline, "cycle start times must increase; sort them"))
            out[trial.get("name")] = vals
    if issues:
        raise SetupError(issues)
    return out


def _c3d_cycle_starts(path: Path, trial, el, issues) -> list:
    """``<cycleStarts event="Foot Strike" context="Right" [file="trial.c3d"]/>``: the times of those
    events in the C3D file (default: the trial's ``<excitations>`` file, when it is a C3D file).
    """
    if (el.text or "").strip():
        issues.append(_issue(path, el.sourceline, "give either times or event=\"...\", not both"))
        return []
    name = el.get("file")
    if name is None:
        exc = next((e for e in trial.iter("excitations")), None)
        name = exc.get("file") if exc is not None else None
        if name is None or not name.lower().endswith(".c3d"):
            issues.append(_issue(path, el.sourceline, f"event=\"{el.get('event')}\" needs a C3D file: the trial's "
                                 "excitations are not one; name it with file=\"trial.c3d\""))
            return []
    f = resolve(path, name)
    if not f.is_file():
        issues.append(_issue(path, el.sourceline, f"C3D file '{name}' not found (looked for {f})"))
        return []
    try:
        return c3d_event_times(f, el.get("event"), el.get("context"), where=(path, el.sourceline))
    except InputError as e:
        issues.extend(e.issues)
        return []


def _issue(path, line, message):
    return Issue(path, line, "cycleStarts", message)
