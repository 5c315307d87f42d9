"""Make the lab example (example_data/lab_c3d/): two C3D trials of raw EMG and a trimmed OpenSim model.

    python tools/make_lab_example.py [--osim ../shared/data/gait-ceinms-rt/gait2392.osim]

A gait lab's files for the walkthrough of docs/lab-data.md, made from the real walk36 data of
``example_data/walk36`` (CEINMS-RT, Apache-2.0; treadmill walking at 3.6 km/h, 100 Hz):

- ``walk_a.c3d`` (6-10 s) and ``walk_b.c3d`` (10-16 s): C3D files written with ezc3d, as Vicon
  Nexus writes them (float data, ``ANALOG:UNITS`` V, labels ``<muscle>.EMG<n>``, descriptions
  ``Delsys Trigno EMG::Sensor <n>``, the first frame's number so that the time goes on from the
  first trial to the second, ``Foot Strike`` events of the right side). **The raw EMG is
  synthetic**: walk36's public EMG is its linear envelopes only, so every channel is Gaussian
  noise band-limited to 20-450 Hz (4th-order Butterworth, forward-backward), amplitude-modulated
  by the real envelope of that muscle (interpolated to 1000 Hz) times a per-channel gain
  (0.2-1.0 mV, as electrodes differ), plus 5 µV of sensor noise; the seed is fixed. The foot
  strikes are the cycle starts that nmsctl's detector finds in walk36's knee angle (walk36 has
  no force-plate data), so they are not independent of the report's own detection.
- ``mvc.c3d``: maximal voluntary contractions, made the same way: four 1-s contractions
  (plantarflexors, dorsiflexor, knee extensors, knee flexors) 0.25 s apart, in which the target
  muscles' envelope rises to 1 (0.2-s ramps, 0.6-s plateau) and the others stay at 0.1. walk36's
  envelopes are normalised by CEINMS-RT to values that peak at 0.05-0.6 in walking, i.e. to
  maximal contractions that are not public; an envelope of 1 here is that normaliser, so MVC
  normalisation gives back walk36's own scale (synthetic, like the raw EMG).
- ``gait2392_right_leg.osim``: CEINMS-RT's gait2392.osim with the 11 right-leg muscles the
  example drives, the bodies and joints of the pelvis, the right leg and the torso (the left
  leg, the other 81 muscles and the markers removed; nothing else changed).

The IK and ID files are walk36's own (``example_data/walk36/ik.sto``, ``id.sto``). Deterministic:
the same inputs give the same bytes.
"""
from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nmsctl.cycles import detect_cycles  # noqa: E402
from nmsctl.io.sto import read_table  # noqa: E402

OUT = REPO / "example_data" / "lab_c3d"
WALK36 = REPO / "example_data" / "walk36"
FS = 1000.0
POINT_RATE = 100.0
TRIALS = {"walk_a": (6.0, 10.0), "walk_b": (10.0, 16.0)}
#: walk36 channel -> (C3D label, Delsys sensor, gain in V of the envelope 1)
CHANNELS = {
    "soleus_r": ("R_Soleus.EMG1", 1, 6e-4), "med_gas_r": ("R_GasMed.EMG2", 2, 8e-4),
    "lat_gas_r": ("R_GasLat.EMG3", 3, 5e-4), "tib_ant_r": ("R_TibAnt.EMG4", 4, 1.0e-3),
    "semimem_r": ("R_SemiMem.EMG5", 5, 4e-4), "bifemlh_r": ("R_BicFem.EMG6", 6, 3e-4),
    "vas_lat_r": ("R_VasLat.EMG7", 7, 7e-4), "rect_fem_r": ("R_RecFem.EMG8", 8, 2e-4),
    "vas_med_r": ("R_VasMed.EMG9", 9, 9e-4),
}
MUSCLES = ["tib_ant_r", "soleus_r", "med_gas_r", "lat_gas_r", "rect_fem_r", "vas_med_r", "vas_int_r", "vas_lat_r",
           "bifemlh_r", "semimem_r", "bifemsh_r"]
SEED = 20261224


def synthetic_raw(envelope_time, envelopes, t, rng):
    """Band-limited noise (20-450 Hz) modulated by each envelope, times its gain, plus 5 µV noise."""
    sos = butter(4, (20.0, 450.0), btype="bandpass", fs=FS, output="sos")
    out = np.empty((len(CHANNELS), t.size))
    for k, (name, (_, _, gain)) in enumerate(CHANNELS.items()):
        carrier = sosfiltfilt(sos, rng.standard_normal(t.size + 2000))[1000:-1000]
        carrier /= carrier.std()
        env = np.interp(t, envelope_time, np.clip(envelopes[name], 0.0, None))
        out[k] = gain * env * carrier + 5e-6 * rng.standard_normal(t.size)
    return out


#: the MVC series: (event label, walk36 channels contracting)
MVC = [("MVC plantarflexion", ("soleus_r", "med_gas_r", "lat_gas_r")), ("MVC dorsiflexion", ("tib_ant_r",)),
       ("MVC knee extension", ("vas_lat_r", "rect_fem_r", "vas_med_r")),
       ("MVC knee flexion", ("semimem_r", "bifemlh_r"))]
MVC_PAUSE_S = 0.25


def mvc_envelopes(t):
    """Envelopes of the MVC series: 1 in each contraction's muscles (0.2-s ramps), 0.1 elsewhere."""
    env = {name: np.full(t.size, 0.1) for name in CHANNELS}
    starts = []
    for k, (_, muscles) in enumerate(MVC):
        a = MVC_PAUSE_S + k * (1.0 + MVC_PAUSE_S)
        starts.append(a)
        x = np.clip(np.minimum((t - a) / 0.2, (a + 1.0 - t) / 0.2), 0.0, 1.0)
        for m in muscles:
            env[m] = np.maximum(env[m], 0.1 + 0.9 * x)
    return env, starts


def write_trial(path: Path, t0: float, t1: float, raw, strikes, events=None) -> None:
    import ezc3d

    c = ezc3d.c3d()
    first = int(round(t0 * POINT_RATE)) + 1  # frame 1 at 0 s
    n_frames = int(round((t1 - t0) * POINT_RATE))
    c["parameters"]["POINT"]["RATE"]["value"] = [POINT_RATE]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c["parameters"]["ANALOG"]["RATE"]["value"] = [FS]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = [v[0] for v in CHANNELS.values()]
    c["parameters"]["ANALOG"]["DESCRIPTIONS"]["value"] = [f"Delsys Trigno EMG::Sensor {v[1]}"
                                                         for v in CHANNELS.values()]
    c["parameters"]["ANALOG"]["UNITS"]["value"] = ["V"] * len(CHANNELS)
    c["header"]["points"]["first_frame"] = first - 1  # ezc3d counts from 0
    c.add_parameter("TRIAL", "ACTUAL_START_FIELD", [first, 0])
    c.add_parameter("TRIAL", "ACTUAL_END_FIELD", [first + n_frames - 1, 0])
    c.add_parameter("MANUFACTURER", "SOFTWARE", ["nmsctl tools/make_lab_example.py (synthetic raw EMG)"])
    events = [("Right", "Foot Strike", s) for s in strikes] if events is None else events
    c.add_parameter("EVENT", "USED", [len(events)])
    c.add_parameter("EVENT", "LABELS", [e[1] for e in events])
    c.add_parameter("EVENT", "CONTEXTS", [e[0] for e in events])
    c.add_parameter("EVENT", "TIMES", np.array([np.zeros(len(events)), [e[2] for e in events]], dtype=float))
    c["data"]["points"] = np.zeros((4, 0, n_frames))
    c["data"]["analogs"] = raw[None, :, :]
    c.write(str(path))


def trim_osim(src: Path, dst: Path) -> None:
    from lxml import etree

    tree = etree.parse(str(src), etree.XMLParser(remove_blank_text=False, resolve_entities=False, no_network=True))
    model = tree.getroot()[0]
    forces = model.find("ForceSet/objects")
    for c in list(forces):
        if c.get("name") not in MUSCLES:
            forces.remove(c)
    markers = model.find("MarkerSet/objects")
    for c in list(markers):
        markers.remove(c)
    left = {"femur_l", "tibia_l", "talus_l", "calcn_l", "toes_l"}
    bodies = model.find("BodySet/objects")
    for b in list(bodies):
        if b.get("name") in left:
            bodies.remove(b)
    joints = model.find("JointSet/objects")
    for j in list(joints):
        text = etree.tostring(j).decode()
        if any(f"/bodyset/{b}" in text for b in left):
            joints.remove(j)
    model.insert(0, etree.Comment(
        " Trimmed by nmsctl tools/make_lab_example.py from CEINMS-RT's gait2392.osim (Apache-2.0): the 11 right-leg "
        "muscles of the example, pelvis, right leg and torso; the left leg, the other muscles and the markers "
        "removed. "))
    tree.write(str(dst), xml_declaration=True, encoding="UTF-8")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--osim", type=Path, default=REPO.parent / "shared" / "data" / "gait-ceinms-rt" / "gait2392.osim")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    emg = read_table(WALK36 / "emg.sto")
    envelopes = {lab.strip(): emg.data[:, j] for j, lab in enumerate(emg.labels)}
    ik = read_table(WALK36 / "ik.sto")
    cycles = detect_cycles(ik.time, ik.data[:, ik.labels.index("knee_angle_r")])
    starts = np.unique(np.round(cycles.ravel(), 2))
    rng = np.random.default_rng(SEED)
    lines = []
    for name, (t0, t1) in TRIALS.items():
        t = t0 + np.arange(int(round((t1 - t0) * FS))) / FS
        raw = synthetic_raw(emg.time, envelopes, t, rng)
        strikes = [float(s) for s in starts if t0 <= s < t1]
        write_trial(OUT / f"{name}.c3d", t0, t1, raw, strikes)
        lines.append(f"- `{name}.c3d`: {t0:g}-{t1:g} s, {len(CHANNELS)} EMG channels at {FS:g} Hz, "
                     f"{len(strikes)} right foot strikes; SHA-256 "
                     f"{hashlib.sha256((OUT / f'{name}.c3d').read_bytes()).hexdigest()}")
    duration = MVC_PAUSE_S + len(MVC) * (1.0 + MVC_PAUSE_S)
    t = np.arange(int(round(duration * FS))) / FS
    env, starts_mvc = mvc_envelopes(t)
    raw = synthetic_raw(t, env, t, rng)
    write_trial(OUT / "mvc.c3d", 0.0, duration, raw, [],
                events=[("General", label, a) for (label, _), a in zip(MVC, starts_mvc, strict=True)])
    lines.append(f"- `mvc.c3d`: {duration:g} s, {len(MVC)} contractions; SHA-256 "
                 f"{hashlib.sha256((OUT / 'mvc.c3d').read_bytes()).hexdigest()}")
    trim_osim(args.osim, OUT / "gait2392_right_leg.osim")
    lines.append(f"- `gait2392_right_leg.osim`: from gait2392.osim (source SHA-256 "
                 f"{hashlib.sha256(args.osim.read_bytes()).hexdigest()})")
    shutil.copyfile(WALK36 / "LICENSE-Apache-2.0.txt", OUT / "LICENSE-Apache-2.0.txt")
    doc = __doc__.split("\n\n", 2)[2].split("\nThe IK and ID")[0]
    (OUT / "ATTRIBUTION.md").write_text(
        "# lab_c3d: attribution\n\nMade by `python tools/make_lab_example.py` from the walk36 excerpt "
        "(`example_data/walk36`, CEINMS-RT's LowerLimbModel repository, Apache-2.0, `LICENSE-Apache-2.0.txt`; "
        "original data: subject 06 of a locomotion study, Zenodo doi:10.5281/zenodo.6457662) and CEINMS-RT's "
        "gait2392.osim (same repository and licence).\n\n" + doc.strip() + "\n\n" + "\n".join(lines) + "\n")
    for line in lines:
        print(line)


if __name__ == "__main__":
    main()
