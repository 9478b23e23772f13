#!/usr/bin/env bash
# A Python virtual environment with the reference bindings for conformance checks:
# mujoco==3.17.0 (the library Limber links) and dm-control==1.0.50 (the newest that pairs with it).
# Idempotent: does nothing when .mujoco/venv already has both. Prints the interpreter's path.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$root/.mujoco/venv
if ! "$venv/bin/python" -c 'import mujoco, dm_control; assert mujoco.__version__ == "3.17.0"' >/dev/null 2>&1; then
  if ! command -v python3 >/dev/null 2>&1; then
    echo "python_env: python3 is missing; it is needed for the conformance checks (Debian: apt-get install python3 python3-venv)" >&2
    exit 1
  fi
  echo "python_env: creating $venv with mujoco==3.17.0 and dm-control==1.0.50" >&2
  rm -rf "$venv"
  python3 -m venv "$venv" || { echo "python_env: python3 -m venv failed (Debian: apt-get install python3-venv)" >&2; exit 1; }
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "mujoco==3.17.0" "dm-control==1.0.50" >&2
fi
echo "$venv/bin/python"
