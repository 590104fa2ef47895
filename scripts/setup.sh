#!/usr/bin/env bash
# One-shot, idempotent set-up for a fresh Debian 12 machine: system packages, venv, checks.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}

# Debian packages: LLVM 19 for Dr.Jit's LLVM backend (Debian's default LLVM 15 crashes it),
# Mesa EGL for headless pyrender/moderngl, Chromium to check the HTML report opens.
need=()
for p in libllvm19 libegl1 libegl-mesa0 libgl1-mesa-dri chromium; do
  dpkg -s "$p" >/dev/null 2>&1 || need+=("$p")
done
# Node.js runs the Khronos glTF validator (npm package gltf-validator).
command -v node >/dev/null && command -v npm >/dev/null || need+=(nodejs npm)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" != 0 ]; then
    echo "setup: missing Debian packages: ${need[*]} (run as root or: sudo apt-get install ${need[*]})" >&2
    exit 1
  fi
  echo "setup: installing ${need[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq && apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV" || { echo "setup: python3 -m venv failed (apt-get install python3-venv)" >&2; exit 1; }
fi
stamp="$VENV/.aomitsuba-installed"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  "$VENV/bin/python" -m pip install -q --upgrade pip
  "$VENV/bin/python" -m pip install -q -e ".[dev]"
  touch "$stamp"
fi
"$VENV/bin/python" -m aomitsuba.checks
"$VENV/bin/python" -c "from aomitsuba.export.validator import ensure_validator; ensure_validator()" \
  || echo "setup: warning: could not install the glTF validator (npm); its test will skip" >&2
"$VENV/bin/python" -c "from aomitsuba.export.threejs import ensure_threejs; ensure_threejs()" \
  || echo "setup: warning: could not install three.js + esbuild (npm); aomitsuba view and its tests need them" >&2
