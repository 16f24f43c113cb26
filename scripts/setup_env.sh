#!/usr/bin/env bash
# Create (or refresh) the project's virtual environment in .venv with every pinned
# dependency from requirements.txt and dr_stereo_ros installed in editable mode.
# Idempotent: does nothing when requirements.txt and setup.py have not changed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${DR_STEREO_VENV:-$root/.venv}"
python="${PYTHON:-python3.11}"

if ! command -v "$python" >/dev/null 2>&1; then
  echo "error: $python not found; the ROS 2 Jazzy wheels need CPython 3.11 (set PYTHON=...)" >&2
  exit 1
fi

stamp="$venv/.dr_stereo_requirements.sha256"
want="$(cat "$root/requirements.txt" "$root/setup.py" | sha256sum | cut -d' ' -f1)"
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi

echo "== setting up $venv =="
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$root/requirements.txt"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e "$root"
echo "$want" > "$stamp"
