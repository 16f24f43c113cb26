#!/usr/bin/env bash
# Set up the environment and run the main job on the bundled defaults: replay the
# Middlebury Motorcycle sample bag (bags/motorcycle: png-compressed stereo images and
# the real calibration) through DR-Stereo with the bundled weights and
# config/dr_stereo.yaml, write the output bag to output/motorcycle_out and colourised
# disparity / uncertainty / depth PNGs to output/previews/, and print the report.
# Extra arguments go to dr-stereo-replay (e.g. --json, --limit 1).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup_env.sh"
cd "$root"
rm -rf output/motorcycle_out output/previews   # the replay never overwrites a bag
exec "$root/.venv/bin/dr-stereo-replay" bags/motorcycle output/motorcycle_out \
  --params-file config/dr_stereo.yaml --preview output/previews "$@"
