#!/usr/bin/env bash
# Time the README's main job on a fresh clone: clone this checkout's HEAD into DEST (default
# /tmp/acgpr-fresh), make a new venv there, run the README's install + `acgpr run` (quick preset),
# and print INSTALL_SECONDS / RUN_SECONDS / TOTAL_SECONDS. The clone is outside the checkout, so
# the P-GPR data is passed through ACGPR_PGPR_ROOT (default: shared/datasets/p-gpr beside it).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
dest="${1:-/tmp/acgpr-fresh}"
export ACGPR_PGPR_ROOT="${ACGPR_PGPR_ROOT:-$here/../shared/datasets/p-gpr}"
rm -rf "$dest" && git clone -q "$here" "$dest" && cd "$dest"
python -m venv .venv && . .venv/bin/activate
t0=$(date +%s)
pip install -q torch==2.13.0 -e ".[sb3]"
t1=$(date +%s)
echo "INSTALL_SECONDS $((t1 - t0))"
acgpr run --no-progress
t2=$(date +%s)
echo "RUN_SECONDS $((t2 - t1))"
echo "TOTAL_SECONDS $((t2 - t0))"
