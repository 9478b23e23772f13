#!/usr/bin/env bash
# Set-up for a fresh clone: fetches libmujoco 3.17.0 (the version mujoco-rs 7 asserts) from the
# PyPI wheel into .mujoco/lib, with the libmujoco.so link the linker needs, and installs EGL on
# Mesa's software rasterizer for videos (`--video`) where it can (root and apt). Idempotent: does
# nothing when both are there. .cargo/config.toml points cargo at the MuJoCo folder.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
version=3.17.0
lib=$root/.mujoco/lib

# EGL for MuJoCo's offscreen renderer. Only `--video` needs it (loaded at run time), so a machine
# without it still builds and runs everything else; say which packages are missing.
egl_packages="libegl1 libegl-mesa0 libgl1-mesa-dri"
if command -v dpkg-query >/dev/null 2>&1; then
  missing=""
  for p in $egl_packages; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
  done
  if [ -n "$missing" ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
      echo "setup: installing$missing (EGL on Mesa, for --video)" >&2
      apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null
    else
      echo "setup: warning: videos (--video) need$missing; install them as root (apt-get install$missing)" >&2
    fi
  fi
elif ! ldconfig -p 2>/dev/null | grep -q libEGL.so.1; then
  echo "setup: warning: videos (--video) need EGL with Mesa (Debian: $egl_packages)" >&2
fi

if [ -f "$lib/libmujoco.so.$version" ] && [ -L "$lib/libmujoco.so" ]; then
  exit 0
fi
if ! command -v python3 >/dev/null 2>&1; then
  echo "setup: python3 is missing; it is needed to fetch MuJoCo $version from PyPI (Debian: apt-get install python3 python3-pip)" >&2
  exit 1
fi
if ! python3 -m pip --version >/dev/null 2>&1; then
  echo "setup: pip is missing for $(command -v python3); it is needed to fetch MuJoCo $version (Debian: apt-get install python3-pip)" >&2
  exit 1
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "setup: fetching the mujoco==$version wheel from PyPI" >&2
python3 -m pip download --quiet --disable-pip-version-check --no-deps --only-binary=:all: \
  "mujoco==$version" -d "$tmp"
wheel=$(ls "$tmp"/mujoco-"$version"-*.whl)
mkdir -p "$lib"
python3 - "$wheel" "$lib" "$version" <<'PY'
import os, sys, zipfile
wheel, lib, version = sys.argv[1:]
name = f"mujoco/libmujoco.so.{version}"
with zipfile.ZipFile(wheel) as z:
    data = z.read(name)
tmp = os.path.join(lib, f".libmujoco.so.{version}.part")
with open(tmp, "wb") as f:
    f.write(data)
os.replace(tmp, os.path.join(lib, f"libmujoco.so.{version}"))
PY
ln -sfn "libmujoco.so.$version" "$lib/libmujoco.so"
echo "setup: MuJoCo $version is in $lib" >&2
