#!/usr/bin/env bash
# System packages for the browser test of `nmsctl report` (headless Chromium) and the real
# one-node SLURM test of `nmsctl slurm` (slurmctld + slurmd + munge). Debian/Ubuntu only;
# non-interactive, quiet and safe to re-run. Without root or apt the tests that need these
# packages skip with a reason, so a failure here is reported but does not stop CI.
set -uo pipefail
PKGS=(chromium slurm-wlm munge fonts-dejavu-core)
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install-system-packages: no apt-get; the browser and SLURM tests will skip" >&2
    exit 0
fi
SUDO=""
if [ "$(id -u)" != "0" ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then SUDO="sudo -n"; else
        echo "install-system-packages: not root and no password-less sudo; the browser and SLURM tests will skip" >&2
        exit 0
    fi
fi
missing=()
for p in "${PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
    echo "install-system-packages: all present (${PKGS[*]})"
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq || echo "install-system-packages: apt-get update failed; trying the install anyway" >&2
# --no-install-recommends keeps the image small; the daemons are started by the tests, not by
# the package scripts (policy-rc.d may forbid that in containers, which is fine)
if ! $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null; then
    echo "install-system-packages: could not install ${missing[*]}; the tests that need them will skip" >&2
    exit 0
fi
echo "install-system-packages: installed ${missing[*]}"
