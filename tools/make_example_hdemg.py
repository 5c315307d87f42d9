"""Generate ``example_data/hdemg_example.h5`` (+ ``hdemg_example_truth.csv``): synthetic HD-EMG.

64 channels (GR08MM1305 layout, 8 mm), 2048 Hz, 6 s: a trapezoidal contraction of a
40-unit Fuglevand-type pool (``nmsctl.simulate.simulate_hdemg``), 20 dB SNR, 50 Hz power-line
interference and one disconnected electrode (channel 23), all from a fixed seed, so the file
is the same on every machine. ``nmsctl decompose setups/decompose_example.xml`` decomposes it;
the truth file has the columns of ``discharges.csv``.

Run from the repository root:  python tools/make_example_hdemg.py [OUT_DIR]
"""
from __future__ import annotations

import sys
from pathlib import Path

from nmsctl.simulate import simulate_hdemg, write_simulation

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "example_data"
SEED = 2026
PARAMS = dict(duration_s=6.0, fs=2048.0, grid="GR08MM1305", n_units=40, level=0.25, ramp_s=1.0,
              snr_db=20.0, powerline_hz=50.0, powerline_uv=15.0, bad_channel=22, seed=SEED)


def main(out=None) -> list:
    out_dir = Path(out) if out is not None else OUT
    out_dir.mkdir(parents=True, exist_ok=True)
    sim = simulate_hdemg(**PARAMS)
    # fixed provenance: the file must not change when regenerated
    prov = {"generator": "tools/make_example_hdemg.py", "seed": str(SEED)}
    files = write_simulation(sim, out_dir / "hdemg_example.h5", muscle="tibialis_anterior", provenance=prov)
    print(f"wrote {', '.join(str(f) for f in files)}: {len(sim.active_units)} active units, "
          f"bad channel {sim.bad_channel + 1}")
    return files


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
