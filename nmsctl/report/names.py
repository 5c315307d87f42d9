"""Readable DOF names and sign conventions for axis labels.

Signs follow the coordinate: a positive moment acts about the coordinate's positive direction
(OpenSim's convention, which inverse-dynamics files share). For the coordinates of OpenSim's
gait models the direction is spelt out; for any other name only that rule is stated.
"""
from __future__ import annotations

import re

# coordinate stem -> (readable name, what a positive angle / moment means)
_KNOWN = {
    "knee_angle": ("knee flexion–extension", "+ = extension"),
    "ankle_angle": ("ankle dorsi–plantarflexion", "+ = dorsiflexion"),
    "hip_flexion": ("hip flexion–extension", "+ = flexion"),
    "hip_adduction": ("hip adduction–abduction", "+ = adduction"),
    "hip_rotation": ("hip rotation", "+ = internal rotation"),
    "subtalar_angle": ("subtalar inversion–eversion", "+ = inversion"),
    "knee_fe": ("knee flexion–extension", "+ = coordinate direction"),
    "ankle_fe": ("ankle dorsi–plantarflexion", "+ = coordinate direction"),
    "hip_fe": ("hip flexion–extension", "+ = coordinate direction"),
    "hip_aa": ("hip adduction–abduction", "+ = coordinate direction"),
}
_SIDE = {"r": "right", "l": "left"}


def dof_label(dof: str) -> str:
    """``'knee_angle_r'`` -> ``'right knee flexion–extension (knee_angle_r)'``."""
    stem, side = _split(dof)
    name = _KNOWN.get(stem, (stem.replace("_", " "), ""))[0]
    return f"{_SIDE[side] + ' ' if side else ''}{name} ({dof})"


def sign_note(dof: str) -> str:
    """What a positive value means for ``dof``."""
    stem, _ = _split(dof)
    return _KNOWN.get(stem, ("", "+ = coordinate direction"))[1]


def _split(dof: str):
    m = re.match(r"^(?:([RLrl])_)?(.*?)(?:_([rl]))?$", dof)
    pre, stem, suf = m.group(1), m.group(2), m.group(3)
    side = (suf or (pre or "")).lower() or None
    return stem, side
