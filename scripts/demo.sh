#!/usr/bin/env bash
# Set up the environment and run the main job on the bundled defaults: DR-Stereo
# (bundled weights) and OpenCV SGBM side by side on the real Middlebury Motorcycle
# pair, with metrics and colourised disparity / error / uncertainty PNGs in output/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup_env.sh"
cd "$root"
exec "$root/.venv/bin/dr-stereo-eval" --pair motorcycle --save output/motorcycle "$@"
