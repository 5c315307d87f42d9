"""Screenshots of report pages for docs/ (headless Chromium, downscaled, palette PNG).

python tools/screenshot_reports.py results/example_walk36/report/example_walk36.html docs/report-trial.png
python tools/screenshot_reports.py results/cohort_report/cohort.html docs/report-cohort.png
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--hide-scrollbars"]


def main(page, png, width=1280, height=1700, scale=0.6):
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw.png"
        subprocess.run(["/usr/bin/chromium", *FLAGS, f"--user-data-dir={tmp}/profile", f"--window-size={width},{height}",
                        "--virtual-time-budget=5000", f"--screenshot={raw}", Path(page).resolve().as_uri()],
                       check=True, capture_output=True, timeout=120)
        im = Image.open(raw).convert("RGB")
        im = im.resize((int(im.width * scale), int(im.height * scale)), Image.LANCZOS)
        im.quantize(colors=128).save(png, optimize=True)
    print(f"wrote {png} ({Path(png).stat().st_size // 1024} kB)")


if __name__ == "__main__":
    main(*sys.argv[1:3])
