#!/usr/bin/env bash
# The `limber` Python package (python/, PyO3 + maturin), built and installed (editable) into the
# venv of the conformance checks (.mujoco/venv, scripts/python_env.sh), with what its tests need:
# Gymnasium with its MuJoCo envs, Ray, pytest, mcap. Idempotent: cargo rebuilds only what changed.
# Prints the interpreter's path.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
py=$("$root/scripts/python_env.sh")
venv=$(dirname "$(dirname "$py")")
if ! "$py" -c 'import gymnasium, imageio, ray, pytest, mcap, maturin' >/dev/null 2>&1; then
  echo "python_package: installing maturin, gymnasium[mujoco], ray, pytest and mcap into $venv" >&2
  "$py" -m pip install --quiet --disable-pip-version-check \
    "maturin==1.16.0" "gymnasium[mujoco]==1.4.0" "ray==2.61.0" "pytest==9.2.0" "mcap==1.6.0" >&2
fi
echo "python_package: building python/ (maturin develop --release)" >&2
(cd "$root/python" && VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" maturin develop --release --quiet) >&2
echo "$py"
